/* The latency baseline for oitrack-rt: the least a host program must do on
 * the same path. It opens the device raw (8N1, no flow control, VMIN 1) like
 * oitrack-rt, blocks in read(2), finds wire-protocol frames (sync, length,
 * CRC-16/CCITT-FALSE) and writes one line per frame with write(2):
 *
 *   t_seconds type\n      (t = t_us / 1e6, no unwrapping)
 *
 * Build: cc -O2 -o minimal_reader minimal_reader.c
 * Usage: minimal_reader DEVICE
 */
#include <fcntl.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <termios.h>
#include <unistd.h>

static uint16_t crc16(const uint8_t* p, size_t n) {
  uint16_t c = 0xFFFF;
  for (size_t i = 0; i < n; ++i) {
    c ^= (uint16_t)(p[i] << 8);
    for (int b = 0; b < 8; ++b) c = (uint16_t)((c & 0x8000) ? ((c << 1) ^ 0x1021) : (c << 1));
  }
  return c;
}

int main(int argc, char** argv) {
  if (argc != 2) {
    fprintf(stderr, "usage: %s DEVICE\n", argv[0]);
    return 2;
  }
  const int fd = open(argv[1], O_RDONLY | O_NOCTTY);
  if (fd < 0) {
    perror(argv[1]);
    return 2;
  }
  struct termios t;
  if (tcgetattr(fd, &t) == 0) {
    cfmakeraw(&t);
    t.c_cflag |= CLOCAL | CREAD;
    t.c_cc[VMIN] = 1;
    t.c_cc[VTIME] = 0;
    tcsetattr(fd, TCSANOW, &t);
  }
  static uint8_t buf[1 << 16];
  size_t have = 0;
  for (;;) {
    const ssize_t k = read(fd, buf + have, sizeof buf - have);
    if (k <= 0) break;
    have += (size_t)k;
    size_t pos = 0;
    while (have - pos >= 12) {
      if (buf[pos] != 0xA5 || buf[pos + 1] != 0x5A) {
        ++pos;
        continue;
      }
      const size_t total = 12 + (size_t)buf[pos + 3];
      if (have - pos < total) break;
      const uint16_t want = (uint16_t)(buf[pos + total - 2] | (buf[pos + total - 1] << 8));
      if (crc16(buf + pos + 2, total - 4) != want) {
        ++pos;
        continue;
      }
      const uint32_t t_us = (uint32_t)buf[pos + 6] | ((uint32_t)buf[pos + 7] << 8) | ((uint32_t)buf[pos + 8] << 16) |
                            ((uint32_t)buf[pos + 9] << 24);
      char line[64];
      const int n = snprintf(line, sizeof line, "%u.%06u %u\n", t_us / 1000000u, t_us % 1000000u, buf[pos + 2]);
      if (write(STDOUT_FILENO, line, (size_t)n) != n) return 1;
      pos += total;
    }
    memmove(buf, buf + pos, have - pos);
    have -= pos;
  }
  return 0;
}
