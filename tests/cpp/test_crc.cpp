// CRC-16/CCITT-FALSE as wire-protocol.md defines it.
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <random>
#include <vector>

#include "oitrack/io/crc16.hpp"

namespace test_crc {  // one namespace per test file: the files also build as one unity translation unit

namespace {

using oitrack::crc16_ccitt;

// Bit-at-a-time definition, independent of the table.
std::uint16_t crc_bitwise(const std::uint8_t* d, std::size_t n) {
  std::uint16_t crc = 0xFFFF;
  for (std::size_t i = 0; i < n; ++i) {
    crc ^= static_cast<std::uint16_t>(d[i] << 8);
    for (int b = 0; b < 8; ++b) crc = (crc & 0x8000) ? static_cast<std::uint16_t>((crc << 1) ^ 0x1021) : static_cast<std::uint16_t>(crc << 1);
  }
  return crc;
}

std::vector<std::uint8_t> random_bytes(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<std::uint8_t> v(n);
  for (auto& b : v) b = static_cast<std::uint8_t>(rng());
  return v;
}

TEST(Crc16, CheckValue) {
  const char* s = "123456789";
  EXPECT_EQ(crc16_ccitt(reinterpret_cast<const std::uint8_t*>(s), std::strlen(s)), 0x29B1);
}

TEST(Crc16, UsableAtCompileTime) {
  constexpr std::uint8_t s[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
  static_assert(crc16_ccitt(s, sizeof s) == 0x29B1, "check value");
  static_assert(crc16_ccitt(s, 0) == 0xFFFF, "empty input leaves the init value");
  SUCCEED();
}

TEST(Crc16, TableMatchesBitwiseDefinition) {
  for (std::size_t n : {1u, 2u, 7u, 12u, 255u, 1000u}) {
    const auto v = random_bytes(n, n);
    EXPECT_EQ(crc16_ccitt(v.data(), v.size()), crc_bitwise(v.data(), v.size())) << "n = " << n;
  }
}

TEST(Crc16, IncrementalEqualsOneShot) {
  const auto v = random_bytes(300, 42);
  const std::uint16_t whole = crc16_ccitt(v.data(), v.size());
  for (std::size_t cut = 0; cut <= v.size(); ++cut) {
    const std::uint16_t a = crc16_ccitt(v.data(), cut);
    ASSERT_EQ(crc16_ccitt(v.data() + cut, v.size() - cut, a), whole) << "cut at " << cut;
  }
  // Three pieces, byte by byte.
  std::uint16_t c = 0xFFFF;
  for (std::uint8_t b : v) c = crc16_ccitt(&b, 1, c);
  EXPECT_EQ(c, whole);
}

TEST(Crc16, DetectsEverySingleBitFlip) {
  auto v = random_bytes(265, 7);  // the longest CRC-covered span of a frame
  const std::uint16_t ref = crc16_ccitt(v.data(), v.size());
  for (std::size_t bit = 0; bit < v.size() * 8; ++bit) {
    v[bit / 8] ^= static_cast<std::uint8_t>(1u << (bit % 8));
    ASSERT_NE(crc16_ccitt(v.data(), v.size()), ref) << "bit " << bit;
    v[bit / 8] ^= static_cast<std::uint8_t>(1u << (bit % 8));
  }
}

}  // namespace
}  // namespace test_crc
