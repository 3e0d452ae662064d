// TUM trajectory files (tracker-cli.md): line format, writer, reader errors.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "draws.hpp"
#include "oitrack/io/tum.hpp"

namespace test_tum {  // one namespace per test file: the files also build as one unity translation unit

namespace {

using namespace oitrack;

std::string temp_path(const std::string& name) {
  return ::testing::TempDir() + "oitrack_tum_" + std::to_string(::getpid()) + "_" + name;
}

std::string line_of(double t, const Vec3& p, const Quat& q) {
  char buf[256];
  const int n = format_tum_line(buf, sizeof buf, t, p, q);
  EXPECT_GT(n, 0);
  return n > 0 ? std::string(buf, static_cast<std::size_t>(n)) : std::string();
}

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void spit(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
}

// Expects read_tum to throw IoError whose message names the file and line.
void expect_error_at(const std::string& text, int line, const std::string& also) {
  std::istringstream in(text);
  try {
    read_tum(in, "poses.txt");
    ADD_FAILURE() << "no error for:\n" << text;
  } catch (const IoError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("'poses.txt'"), std::string::npos) << m;
    EXPECT_NE(m.find("line " + std::to_string(line) + ":"), std::string::npos) << m;
    EXPECT_NE(m.find(also), std::string::npos) << m;
  }
}

TEST(TumFormat, LineLayout) {
  EXPECT_EQ(line_of(1.5, Vec3(1.0, -2.0, 3.25), Quat::Identity()),
            "1.500000 1.000000000 -2.000000000 3.250000000 0.000000000 0.000000000 0.000000000 1.000000000\n");
  EXPECT_EQ(line_of(4294.9672961234, Vec3(1e-10, -1e-10, 0.1234567894), Quat(0.5, 0.5, -0.5, 0.5)),
            "4294.967296 0.000000000 0.000000000 0.123456789 0.500000000 -0.500000000 0.500000000 0.500000000\n");
}

TEST(TumFormat, NormalisesAndMakesScalarNonNegative) {
  // w = -2: the same rotation as identity, written with qw = +1.
  EXPECT_EQ(line_of(0.0, Vec3::Zero(), Quat(-2.0, 0.0, 0.0, 0.0)),
            "0.000000 0.000000000 0.000000000 0.000000000 0.000000000 0.000000000 0.000000000 1.000000000\n");
  EXPECT_EQ(line_of(0.0, Vec3::Zero(), Quat(-1.0, 1.0, -1.0, 1.0)),
            "0.000000 0.000000000 0.000000000 0.000000000 -0.500000000 0.500000000 -0.500000000 0.500000000\n");
}

TEST(TumFormat, RefusesUnwritablePosesAndShortBuffers) {
  char buf[256];
  const double nan = std::nan("");
  EXPECT_EQ(format_tum_line(buf, sizeof buf, nan, Vec3::Zero(), Quat::Identity()), -1);
  EXPECT_EQ(format_tum_line(buf, sizeof buf, 0.0, Vec3(0, INFINITY, 0), Quat::Identity()), -1);
  EXPECT_EQ(format_tum_line(buf, sizeof buf, 0.0, Vec3::Zero(), Quat(0, 0, 0, 0)), -1);
  EXPECT_EQ(format_tum_line(buf, sizeof buf, 0.0, Vec3::Zero(), Quat(nan, 0, 0, 1)), -1);
  const int n = format_tum_line(buf, sizeof buf, 1.0, Vec3(1, 2, 3), Quat::Identity());
  ASSERT_GT(n, 0);
  EXPECT_EQ(buf[n], '\0');
  EXPECT_EQ(format_tum_line(buf, static_cast<std::size_t>(n) + 1, 1.0, Vec3(1, 2, 3), Quat::Identity()), n);
  EXPECT_EQ(format_tum_line(buf, static_cast<std::size_t>(n), 1.0, Vec3(1, 2, 3), Quat::Identity()), -1);
  EXPECT_EQ(format_tum_line(buf, sizeof buf, 1e200, Vec3::Zero(), Quat::Identity()), -1);
}

// put_fixed (integer digits) must print exactly what to_chars prints.
std::string fixed_fast(double v, int precision) {
  char buf[400];
  char* e = tum_detail::put_fixed(buf, buf + sizeof buf, v, precision);
  return e ? std::string(buf, e) : std::string("<none>");
}
std::string fixed_exact(double v, int precision) {
  char buf[400];
  char* e = tum_detail::put_fixed_exact(buf, buf + sizeof buf, v, precision);
  return e ? std::string(buf, e) : std::string("<none>");
}

TEST(TumFormat, FastDigitsEqualToChars) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> expo(-12.0, 15.5), mant(1.0, 10.0);
  int checked = 0;
  for (int i = 0; i < 300000; ++i) {
    const double m = mant(rng);
    double v = m * std::pow(10.0, std::floor(expo(rng)));
    if (rng() & 1) v = -v;
    const int prec = 1 + static_cast<int>(rng() % 9);
    ASSERT_EQ(fixed_fast(v, prec), fixed_exact(v, prec)) << std::hexfloat << v << " precision " << prec;
    ++checked;
  }
  // Halves at the last digit (exact ties), their neighbours, carries into the
  // integer part, signed zeros, integers, and the edges of the fast range.
  std::vector<double> edge = {0.0, -0.0, 1.0, -1.0, 0.5, 0.25, 0.125, 1.0 / 1024, 3.0 / 1024, -5.0 / 1024,
                              1.0 / 128, 9.0 / 128, 2.5e-7, 0.9999999995, 9.9999999995, 0.9999995, 1e-10,
                              -1e-10, 4e-10, 6e-10, -6e-10, 4294.967296, 4294.9672955, 123456.0000005,
                              999999999999999.9, 1e15, -1e15, 1e15 - 0.125, 9007199254740991.0, 1e300,
                              5e-324, -5e-324, 0.1, 0.2, 0.3, 2.675, 1.005, 1.015, 1.025};
  for (int k = 1; k < 2048; k += 2) edge.push_back(k / 2048.0);
  for (const double e : std::vector<double>(edge)) {
    edge.push_back(std::nextafter(e, 2e300));
    edge.push_back(std::nextafter(e, -2e300));
  }
  for (const double v : edge)
    for (int prec = 1; prec <= 9; ++prec) {
      ASSERT_EQ(fixed_fast(v, prec), fixed_exact(v, prec)) << std::hexfloat << v << " precision " << prec;
      ASSERT_EQ(fixed_fast(-v, prec), fixed_exact(-v, prec)) << std::hexfloat << -v << " precision " << prec;
      ++checked;
    }
  EXPECT_GT(checked, 300000);
  // Spot values, so that the reference itself is pinned too.
  EXPECT_EQ(fixed_fast(-1e-10, 9), "0.000000000");
  EXPECT_EQ(fixed_fast(0.9999999996, 9), "1.000000000");
  EXPECT_EQ(fixed_fast(-9.99999999996, 9), "-10.000000000");
  EXPECT_EQ(fixed_fast(1.0 / 1024, 9), "0.000976562");  // a tie: round half to even
  EXPECT_EQ(fixed_fast(3.0 / 1024, 9), "0.002929688");
  EXPECT_EQ(fixed_fast(4294.967296, 6), "4294.967296");
  // Out of room: nothing but a null result.
  char small[6];
  EXPECT_EQ(tum_detail::put_fixed(small, small + sizeof small, 1.25, 6), nullptr);
  EXPECT_EQ(tum_detail::put_fixed(small, small + sizeof small, 1.25, 4), small + 6);
}

TEST(TumIo, WriteReadRoundTrip) {
  const std::string path = temp_path("roundtrip.txt");
  std::mt19937_64 rng(1);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<TumPose> poses;
  for (int i = 0; i < 500; ++i) {
    TumPose p;
    p.t = 4294.967296 * 2 + 0.004 * i;
    p.p = fixtures::draws<3>(g, rng);
    p.q = Quat(fixtures::draws<4>(g, rng)).normalized();
    poses.push_back(p);
  }
  {
    TumWriter w(path, false, "oitrack test\nsecond comment line");
    for (const auto& p : poses) ASSERT_TRUE(w.write(p));
    EXPECT_FALSE(w.write(0.0, Vec3::Zero(), Quat(0, 0, 0, 0)));  // refused, nothing written
    EXPECT_EQ(w.poses(), poses.size());
    w.close();
  }
  const std::string text = slurp(path);
  EXPECT_EQ(text.rfind("# oitrack test\n# second comment line\n# t tx ty tz qx qy qz qw\n", 0), 0u) << text;
  const auto back = read_tum(path);
  ASSERT_EQ(back.size(), poses.size());
  for (std::size_t i = 0; i < poses.size(); ++i) {
    EXPECT_NEAR(back[i].t, poses[i].t, 5e-7);
    EXPECT_LT((back[i].p - poses[i].p).cwiseAbs().maxCoeff(), 5.1e-10);
    EXPECT_GE(back[i].q.w(), 0.0);
    EXPECT_LT(std::abs(std::abs(back[i].q.dot(poses[i].q)) - 1.0), 1e-9);
    EXPECT_NEAR(back[i].q.norm(), 1.0, 1e-15);
  }
  std::remove(path.c_str());
}

TEST(TumIo, WrapsStreamAndFlushes) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  {
    TumWriter w(f, true);
    EXPECT_TRUE(w.write(2.0, Vec3(0, 0, 1), Quat::Identity()));
    w.comment("re-initialised");
    EXPECT_TRUE(w.write(2.004, Vec3(0, 0, 1), Quat::Identity()));
    EXPECT_TRUE(w.good());
    w.close();  // a wrapped stream stays open
  }
  std::rewind(f);
  char buf[512];
  const std::size_t n = std::fread(buf, 1, sizeof buf, f);
  std::fclose(f);
  EXPECT_EQ(std::string(buf, n),
            "# t tx ty tz qx qy qz qw\n"
            "2.000000 0.000000000 0.000000000 1.000000000 0.000000000 0.000000000 0.000000000 1.000000000\n"
            "# re-initialised\n"
            "2.004000 0.000000000 0.000000000 1.000000000 0.000000000 0.000000000 0.000000000 1.000000000\n");
}

TEST(TumIo, SkipsCommentsAndBlankLines) {
  std::istringstream in(
      "# evo-style header\n"
      "\n"
      "   \t\n"
      "  # indented comment\n"
      "1.0 1 2 3 0 0 0 1\r\n"
      "\t2.5\t-1e-3 +2 3  0 0 0.7071067811865476 0.7071067811865476  \n"
      "#3 0 0 0 0 0 0 1\n");
  const auto v = read_tum(in, "x");
  ASSERT_EQ(v.size(), 2u);
  EXPECT_EQ(v[0].t, 1.0);
  EXPECT_EQ(v[0].p, Vec3(1, 2, 3));
  EXPECT_EQ(v[1].t, 2.5);
  EXPECT_EQ(v[1].p, Vec3(-1e-3, 2, 3));
  EXPECT_NEAR(v[1].q.z(), std::sqrt(0.5), 1e-15);
  EXPECT_NEAR(v[1].q.w(), std::sqrt(0.5), 1e-15);
}

TEST(TumIo, MalformedLineErrorNamesFileAndLine) {
  const std::string ok = "0 0 0 0 0 0 0 1\n";
  expect_error_at("# c\n" + ok + "1 2 3 4 5 6 7\n", 3, "found 7");
  expect_error_at(ok + "1 2 3 4 5 6 7 8 9\n", 2, "found 9");
  expect_error_at("1 2 abc 4 0 0 0 1\n", 1, "'abc' (ty) is not a number");
  expect_error_at(ok + ok + "\n1 2 3 4 0 0 0 1x\n", 4, "(qw) is not a number");
  expect_error_at("1 nan 3 4 0 0 0 1\n", 1, "tx is not finite");
  expect_error_at("1 2 3 4 0 0 inf 1\n", 1, "qz is not finite");
  expect_error_at(ok + "1 2 3 4 0 0 0 0\n", 2, "quaternion is zero");
  expect_error_at("1,2,3,4,0,0,0,1\n", 1, "not a number");
}

TEST(TumIo, FileErrorsNameThePath) {
  const std::string missing = temp_path("does_not_exist.txt");
  try {
    read_tum(missing);
    FAIL();
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find(missing), std::string::npos) << e.what();
  }
  EXPECT_THROW(TumWriter("/nonexistent-dir/x/poses.txt"), IoError);
  const std::string path = temp_path("bad.txt");
  spit(path, "0 0 0 0 0 0 0 1\n0 0 0\n");
  try {
    read_tum(path);
    FAIL();
  } catch (const IoError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(path), std::string::npos) << m;
    EXPECT_NE(m.find("line 2"), std::string::npos) << m;
  }
  std::remove(path.c_str());
}

TEST(TumIo, EmptyFileHasNoPoses) {
  std::istringstream in("# nothing yet\n");
  EXPECT_TRUE(read_tum(in, "x").empty());
}

}  // namespace
}  // namespace test_tum
