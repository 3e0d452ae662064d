#pragma once
// CRC-16/CCITT-FALSE as wire-protocol.md fixes it: poly 0x1021, init 0xFFFF,
// MSB first (no reflection), xorout 0. Check value: "123456789" -> 0x29B1.
#include <array>
#include <cstddef>
#include <cstdint>

namespace oitrack {

namespace detail {
// One byte at a time through a 256-entry table: the decoder checks every
// candidate frame, and a false sync may cost a full 265-byte CRC.
constexpr std::array<std::uint16_t, 256> make_crc16_table() {
  std::array<std::uint16_t, 256> t{};
  for (unsigned i = 0; i < 256; ++i) {
    std::uint16_t c = static_cast<std::uint16_t>(i << 8);
    for (int b = 0; b < 8; ++b)
      c = static_cast<std::uint16_t>((c & 0x8000u) ? ((c << 1) ^ 0x1021u) : (c << 1));
    t[i] = c;
  }
  return t;
}
inline constexpr std::array<std::uint16_t, 256> kCrc16Table = make_crc16_table();
}  // namespace detail

/// Pass the previous return value as `crc` to continue over split data.
constexpr std::uint16_t crc16_ccitt(const std::uint8_t* data, std::size_t n, std::uint16_t crc = 0xFFFF) {
  for (std::size_t i = 0; i < n; ++i)
    crc = static_cast<std::uint16_t>((crc << 8) ^ detail::kCrc16Table[((crc >> 8) ^ data[i]) & 0xFFu]);
  return crc;
}

}  // namespace oitrack
