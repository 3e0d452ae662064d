#pragma once
// TUM trajectory files (tracker-cli.md): one pose per line,
//   t tx ty tz qx qy qz qw
// Hamilton quaternion, scalar last, rotation body -> camera 0; '#' starts a
// comment line. evo and most trajectory tools read this.
//
// Numbers are written with integer arithmetic (falling back to std::to_chars
// for the rare value it cannot round exactly) and read with std::from_chars:
// locale-independent (a host program may have set LC_NUMERIC to a comma
// locale) and allocation-free.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <charconv>
#include <cerrno>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <istream>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "oitrack/error.hpp"
#include "oitrack/model/geometry.hpp"

namespace oitrack {

struct TumPose {
  double t = 0.0;
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
};

namespace tum_detail {
// Appends v in fixed notation through std::to_chars (correctly rounded);
// nullptr when out of room.
inline char* put_fixed_exact(char* p, char* end, double v, int precision) {
  if (p == nullptr) return nullptr;
  const auto r = std::to_chars(p, end, v, std::chars_format::fixed, precision);
  if (r.ec != std::errc()) return nullptr;
  // A tiny negative value would print as "-0.000…"; readers and diffs prefer
  // one spelling of zero.
  if (*p == '-') {
    bool zero = true;
    for (const char* c = p + 1; c < r.ptr; ++c) zero = zero && (*c == '0' || *c == '.');
    if (zero) {
      std::memmove(p, p + 1, static_cast<std::size_t>(r.ptr - p - 1));
      return r.ptr - 1;
    }
  }
  return r.ptr;
}

// The same characters as put_fixed_exact, with integer arithmetic: libstdc++'s
// fixed-precision to_chars (exact big-number digit generation) took a fifth of
// oitrack-rt's replay time for eight numbers a line. For 1 ≤ precision ≤ 9 and
// |v| < 1e15: v = i + f exactly (i = ⌊|v|⌋; f = |v| − i is exact), and
// s = fl(f·10^precision) is within half an ulp (< 6e-8, since s < 2^30) of the
// exact product, so rounding s gives the correctly rounded digits unless the
// product lies within 1e-6 of a half: those rare values (and ties) go to
// to_chars.
inline char* put_fixed(char* p, char* end, double v, int precision) {
  static constexpr double kScale[10] = {1.0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9};
  if (p == nullptr) return nullptr;
  const double a = std::fabs(v);
  if (precision < 1 || precision > 9 || !(a < 1e15)) return put_fixed_exact(p, end, v, precision);
  const double ip = std::floor(a);
  const double s = (a - ip) * kScale[precision];
  double r = std::floor(s);
  const double d = s - r;  // exact: s and r share their exponent range
  if (std::fabs(d - 0.5) < 1e-6) return put_fixed_exact(p, end, v, precision);
  if (d > 0.5) r += 1.0;
  auto whole = static_cast<std::uint64_t>(ip);
  auto frac = static_cast<std::uint64_t>(r);
  if (r >= kScale[precision]) {  // 0.9999999996 → 1.000000000
    ++whole;
    frac = 0;
  }
  char digits[16];  // the integer part, least significant first (< 1e15 + 1: ≤ 16 digits)
  int nd = 0;
  do {
    digits[nd++] = static_cast<char>('0' + whole % 10);
    whole /= 10;
  } while (whole != 0);
  const bool neg = std::signbit(v) && (nd > 1 || digits[0] != '0' || frac != 0);
  const std::ptrdiff_t len = (neg ? 1 : 0) + nd + 1 + precision;
  if (end - p < len) return nullptr;
  if (neg) *p++ = '-';
  while (nd > 0) *p++ = digits[--nd];
  *p++ = '.';
  for (int k = precision - 1; k >= 0; --k) {
    p[k] = static_cast<char>('0' + frac % 10);
    frac /= 10;
  }
  return p + precision;
}
inline char* put_char(char* p, char* end, char c) {
  if (p == nullptr || p >= end) return nullptr;
  *p = c;
  return p + 1;
}
}  // namespace tum_detail

/// Formats one pose line including '\n' and a terminating NUL. Returns the
/// line length (without the NUL), or -1 when it does not fit in cap or the
/// pose is not writable (a non-finite value, a zero quaternion): a line that
/// a reader would reject is never produced. q is normalised and signed so
/// that qw >= 0.
inline int format_tum_line(char* buf, std::size_t cap, double t, const Vec3& p, const Quat& q) {
  if (buf == nullptr || cap == 0) return -1;
  const double n = q.norm();
  if (!(n > 0.0) || !std::isfinite(n) || !std::isfinite(t) || !p.allFinite()) return -1;
  const Eigen::Vector4d c = positive_w(Quat(Eigen::Vector4d(q.coeffs() / n))).coeffs();  // x y z w, w >= 0
  char* const end = buf + cap - 1;  // room for the NUL
  char* w = tum_detail::put_fixed(buf, end, t, 6);
  for (int i = 0; i < 3; ++i) w = tum_detail::put_fixed(tum_detail::put_char(w, end, ' '), end, p[i], 9);
  for (int i = 0; i < 4; ++i) w = tum_detail::put_fixed(tum_detail::put_char(w, end, ' '), end, c[i], 9);
  w = tum_detail::put_char(w, end, '\n');
  if (w == nullptr) return -1;
  *w = '\0';
  return static_cast<int>(w - buf);
}

/// Writes a TUM file: a '#' header, then one line per pose. Writing a pose
/// never throws or allocates; a failed write shows in good() and in close().
class TumWriter {
 public:
  static constexpr std::size_t kLineCap = 256;

  /// path "-" is standard output (not closed by the writer). `comment`
  /// (may span lines) goes into the header, each line prefixed with "# ".
  explicit TumWriter(const std::string& path, bool flush_each_pose = false, std::string_view comment = {})
      : path_(path), flush_(flush_each_pose) {
    if (path == "-") {
      f_ = stdout;
    } else {
      f_ = std::fopen(path.c_str(), "w");
      if (f_ == nullptr)
        throw IoError("Cannot open the TUM file '" + path + "' for writing: " + std::strerror(errno) + ".");
      owned_ = true;
    }
    header(comment);
  }

  /// Wraps an open stream; the caller keeps ownership.
  explicit TumWriter(std::FILE* f, bool flush_each_pose = false, std::string_view comment = {})
      : path_("<stream>"), f_(f), flush_(flush_each_pose) {
    if (f_ == nullptr) throw IoError("TumWriter: the FILE* is null.");
    header(comment);
  }

  TumWriter(const TumWriter&) = delete;
  TumWriter& operator=(const TumWriter&) = delete;

  ~TumWriter() {
    if (f_ != nullptr) {
      std::fflush(f_);
      if (owned_) std::fclose(f_);
    }
  }

  /// Returns false (and writes nothing) for a pose format_tum_line rejects,
  /// or when the stream failed.
  bool write(double t, const Vec3& p, const Quat& q) {
    if (f_ == nullptr) return false;
    char line[kLineCap];
    const int n = format_tum_line(line, sizeof line, t, p, q);
    if (n < 0) return false;
    if (std::fwrite(line, 1, static_cast<std::size_t>(n), f_) != static_cast<std::size_t>(n)) {
      failed_ = true;
      return false;
    }
    if (flush_ && std::fflush(f_) != 0) failed_ = true;
    ++poses_;
    return !failed_;
  }
  bool write(const TumPose& pose) { return write(pose.t, pose.p, pose.q); }

  /// Comment lines anywhere in the file (e.g. a note at re-initialisation).
  void comment(std::string_view text) {
    if (f_ == nullptr) return;
    std::size_t start = 0;
    while (start <= text.size()) {
      const std::size_t nl = text.find('\n', start);
      const std::string_view line = text.substr(start, nl == std::string_view::npos ? text.size() - start : nl - start);
      if (std::fputs("# ", f_) < 0 || std::fwrite(line.data(), 1, line.size(), f_) != line.size() ||
          std::fputc('\n', f_) == EOF)
        failed_ = true;
      if (nl == std::string_view::npos) break;
      start = nl + 1;
    }
    if (flush_ && std::fflush(f_) != 0) failed_ = true;
  }

  void flush() {
    if (f_ != nullptr && std::fflush(f_) != 0) failed_ = true;
  }

  /// Flushes and closes; throws IoError if anything written was lost.
  void close() {
    if (f_ == nullptr) return;
    if (std::fflush(f_) != 0) failed_ = true;
    if (owned_ && std::fclose(f_) != 0) failed_ = true;
    f_ = nullptr;
    if (failed_) throw IoError("Writing the TUM file '" + path_ + "' failed (disk full or stream closed?).");
  }

  bool good() const { return !failed_; }
  std::size_t poses() const { return poses_; }
  const std::string& path() const { return path_; }

 private:
  void header(std::string_view comment) {
    if (!comment.empty()) this->comment(comment);
    if (std::fputs("# t tx ty tz qx qy qz qw\n", f_) < 0) failed_ = true;
    if (flush_) flush();
  }

  std::string path_;
  std::FILE* f_ = nullptr;
  bool owned_ = false;
  bool flush_ = false;
  bool failed_ = false;
  std::size_t poses_ = 0;
};

/// Parses TUM lines from a stream; `name` is used in error messages.
/// Skips blank lines and lines whose first non-blank character is '#'.
/// Throws IoError "TUM file 'name', line L: …" on a malformed line. Returned
/// quaternions are normalised (signs as in the file).
inline std::vector<TumPose> read_tum(std::istream& in, const std::string& name) {
  static const char* const kFields[8] = {"t", "tx", "ty", "tz", "qx", "qy", "qz", "qw"};
  std::vector<TumPose> out;
  std::string line;
  std::size_t lineno = 0;
  auto fail = [&](const std::string& what) {
    throw IoError("TUM file '" + name + "', line " + std::to_string(lineno) + ": " + what);
  };
  while (std::getline(in, line)) {
    ++lineno;
    double v[8];
    int count = 0;
    const char* p = line.data();
    const char* const end = p + line.size();
    auto blank = [](char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; };
    while (p < end && blank(*p)) ++p;
    if (p == end || *p == '#') continue;
    while (p < end) {
      const char* tok = p;
      while (p < end && !blank(*p)) ++p;
      if (count < 8) {
        // from_chars rejects a leading '+', which some writers emit.
        const char* s = (*tok == '+' && p - tok > 1 && tok[1] != '-') ? tok + 1 : tok;
        const auto r = std::from_chars(s, p, v[count]);
        if (r.ec != std::errc() || r.ptr != p)
          fail("'" + std::string(tok, p) + "' (" + kFields[count] + ") is not a number.");
        if (!std::isfinite(v[count])) fail(std::string("the value of ") + kFields[count] + " is not finite.");
      }
      ++count;
      while (p < end && blank(*p)) ++p;
    }
    if (count != 8)
      fail("expected 8 numbers (t tx ty tz qx qy qz qw), found " + std::to_string(count) + ".");
    TumPose pose;
    pose.t = v[0];
    pose.p = Eigen::Vector3d(v[1], v[2], v[3]);
    pose.q = Eigen::Quaterniond(v[7], v[4], v[5], v[6]);
    const double n = pose.q.norm();
    if (!(n > 0.0) || !std::isfinite(n)) fail("the quaternion is zero.");
    pose.q.coeffs() /= n;
    out.push_back(pose);
  }
  if (in.bad()) throw IoError("Reading the TUM file '" + name + "' failed.");
  return out;
}

inline std::vector<TumPose> read_tum(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw IoError("Cannot open the TUM file '" + path + "' for reading: " + std::strerror(errno) + ".");
  return read_tum(in, path);
}

}  // namespace oitrack
