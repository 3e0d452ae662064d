#pragma once
// The two line streams of oitrack-rt as PoseSinks (LineSink), each over a
// PoseWriter (pose_output.hpp: whole lines, no stdio, no heap):
//   --output: the pose's TUM line (tracker-cli.md)
//   --status: "t STATUS", t byte for byte as on the pose line
#include <cstddef>
#include <cstring>
#include <string_view>

#include "oitrack/app/pose_output.hpp"
#include "oitrack/app/pose_sink.hpp"

namespace oitrack::app {

/// Formats the --status line for a TUM line: its first field (t, byte for
/// byte), a space, the status word, '\n'. Returns the length, 0 if it does
/// not fit.
inline std::size_t format_status_line(char* out, std::size_t cap, const char* tum_line, std::size_t n,
                                      PoseStatus st) {
  const void* sp = std::memchr(tum_line, ' ', n);
  const std::size_t tn = sp != nullptr ? static_cast<std::size_t>(static_cast<const char*>(sp) - tum_line) : 0;
  const char* w = to_string(st);
  const std::size_t wn = std::strlen(w);
  if (tn == 0 || tn + 1 + wn + 1 > cap) return 0;
  std::memcpy(out, tum_line, tn);
  out[tn] = ' ';
  std::memcpy(out + tn + 1, w, wn);
  out[tn + 1 + wn] = '\n';
  return tn + wn + 2;
}

/// A line stream over a PoseWriter: the pose's TUM line (Lines::Tum) or its
/// --status line (Lines::Status).
class LineSink final : public PoseSink {
 public:
  enum class Lines { Tum, Status };
  LineSink(PoseWriter& w, Lines lines) : w_(w), lines_(lines) {}

  bool write(const PoseRecord& pose) override {
    char buf[160];
    const std::string_view l = tum_line_of(pose, buf, sizeof buf);
    if (l.empty()) return false;
    if (lines_ == Lines::Tum) return w_.write_line(l.data(), l.size());
    char sl[48];
    return w_.write_line(sl, format_status_line(sl, sizeof sl, l.data(), l.size(), pose.status));
  }
  bool ready() const override { return w_.ready(); }
  void flush() override { w_.flush(); }
  int error() const override { return w_.failed(); }
  bool abandoned() const override { return w_.abandoned(); }
  PoseWriter& writer() const { return w_; }

 private:
  PoseWriter& w_;
  const Lines lines_;
};

}  // namespace oitrack::app
