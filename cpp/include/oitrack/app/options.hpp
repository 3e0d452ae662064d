#pragma once
// oitrack-rt's command line (tracker-cli.md fixes --rig, --input, --baud and
// --output; the rest is the project's). Both `--opt VALUE` and
// `--opt=VALUE` are accepted. parse_options() throws UsageError with one
// sentence; main() prints it on one line and exits with status 2.
#include <cmath>
#include <cstdlib>
#include <string>
#include <vector>

#include "oitrack/error.hpp"
#include "oitrack/filter/estimator.hpp"

namespace oitrack::app {

class UsageError : public Error {
 public:
  using Error::Error;
};

struct Options {
  std::string rig;
  std::string input;
  long baud = 115200;
  std::string output = "-";
  EstimatorKind filter = EstimatorKind::RIEKF;
  double predict_ms = 0.0;
  std::string igtl;       // "" = off; "PORT" or "HOST:PORT"
  std::string udp;        // "" = off; "HOST:PORT"
  double stats_s = 0.0;   // 0 = no periodic line
  bool realtime = false;
  bool queue_handoff = false;  // --handoff queue
  bool busy_poll = false;      // --busy-poll
  bool help = false;
  bool version = false;
};

inline const char* usage_text() {
  return "Usage: oitrack-rt --rig RIG.json --input SRC [options]\n"
         "\n"
         "Real-time optical-inertial tracker: reads the sensor unit's wire-protocol stream\n"
         "and writes one TUM pose line (t tx ty tz qx qy qz qw) per IMU frame.\n"
         "\n"
         "Required:\n"
         "  --rig RIG.json        rig file (oitrack-rig/1)\n"
         "  --input SRC           serial device or pseudo-terminal (raw, 8N1, no flow control),\n"
         "                        recording file (read as fast as possible), FIFO, or - for stdin\n"
         "Options:\n"
         "  --baud N              serial speed (default 115200; 460800+ for a 1 kHz IMU)\n"
         "  --output DST          pose stream: a file or - for stdout (default -); stdout is\n"
         "                        flushed after every pose, a file too unless the input is a\n"
         "                        recording file\n"
         "  --filter NAME         riekf (default), mekf, indirect or optical\n"
         "  --predict MS          extrapolate each output pose MS milliseconds ahead (constant\n"
         "                        acceleration and body rate); the line's t is then t + MS\n"
         "  --udp HOST:PORT       also send each pose as one UDP datagram (its TUM line)\n"
         "  --igtl [HOST:]PORT    OpenIGTLink server: one TRANSFORM 'ToolToReference' per pose,\n"
         "                        translation in mm (PORT 0: any free port, printed on stderr;\n"
         "                        the usual port is 18944)\n"
         "  --stats [SECONDS]     every SECONDS (default 1) a statistics line on stderr\n"
         "  --realtime            SCHED_FIFO and mlockall when permitted (warns otherwise)\n"
         "  --handoff MODE        live input: inline (default; the reader thread runs the\n"
         "                        estimator itself while it is idle) or queue (always hand\n"
         "                        each frame to the estimator thread)\n"
         "  --busy-poll           live input: the reader polls it in a loop instead of\n"
         "                        sleeping (a core at 100 %) for the lowest latency\n"
         "  --help                this text\n"
         "  --version             the version\n"
         "\n"
         "Exit status: 0 at the end of the input or on SIGINT/SIGTERM (after a summary on\n"
         "stderr), 2 for a bad rig file, an input or output that cannot be opened, or bad usage.\n";
}

inline EstimatorKind parse_filter(const std::string& s) {
  if (s == "riekf") return EstimatorKind::RIEKF;
  if (s == "mekf") return EstimatorKind::MEKF;
  if (s == "indirect") return EstimatorKind::IndirectEKF;
  if (s == "optical") return EstimatorKind::OpticalOnly;
  throw UsageError("--filter: unknown filter '" + s + "' (use riekf, mekf, indirect or optical)");
}

inline bool parse_number(const std::string& s, double* out) {
  if (s.empty()) return false;
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (end == s.c_str() || *end != '\0' || !std::isfinite(v)) return false;
  *out = v;
  return true;
}

inline Options parse_options(int argc, const char* const* argv) {
  Options o;
  std::vector<std::string> args(argv + 1, argv + argc);
  bool have_rig = false, have_input = false;
  for (std::size_t i = 0; i < args.size(); ++i) {
    std::string a = args[i];
    std::string value;
    bool inline_value = false;
    if (a.rfind("--", 0) == 0) {
      const auto eq = a.find('=');
      if (eq != std::string::npos) {
        value = a.substr(eq + 1);
        a = a.substr(0, eq);
        inline_value = true;
      }
    } else {
      throw UsageError("unexpected argument '" + a + "' (see --help)");
    }
    auto need = [&](const char* what) -> std::string {
      if (inline_value) return value;
      if (i + 1 >= args.size()) throw UsageError(a + " needs " + what);
      return args[++i];
    };
    if (a == "--help" || a == "-h") {
      o.help = true;
    } else if (a == "--version") {
      o.version = true;
    } else if (a == "--rig") {
      o.rig = need("a rig file");
      have_rig = true;
    } else if (a == "--input") {
      o.input = need("a device, file, FIFO or -");
      have_input = true;
    } else if (a == "--output") {
      o.output = need("a file or -");
      if (o.output.empty()) throw UsageError("--output: empty path (use - for standard output)");
    } else if (a == "--baud") {
      const std::string v = need("a baud rate");
      double b = 0;
      if (!parse_number(v, &b) || b <= 0 || b != std::floor(b) || b > 1e8)
        throw UsageError("--baud: '" + v + "' is not a positive integer");
      o.baud = static_cast<long>(b);
    } else if (a == "--filter") {
      o.filter = parse_filter(need("riekf, mekf, indirect or optical"));
    } else if (a == "--predict") {
      const std::string v = need("milliseconds");
      if (!parse_number(v, &o.predict_ms) || o.predict_ms < 0 || o.predict_ms > 1000)
        throw UsageError("--predict: '" + v + "' is not a number of milliseconds between 0 and 1000");
    } else if (a == "--igtl") {
      o.igtl = need("a port or HOST:PORT");
      if (o.igtl.empty()) throw UsageError("--igtl: empty port");
    } else if (a == "--udp") {
      o.udp = need("HOST:PORT");
      if (o.udp.empty()) throw UsageError("--udp: empty HOST:PORT");
    } else if (a == "--stats") {
      o.stats_s = 1.0;
      std::string v;
      if (inline_value) {
        v = value;
      } else if (i + 1 < args.size() && args[i + 1].rfind("--", 0) != 0) {
        double tmp;
        if (parse_number(args[i + 1], &tmp)) v = args[++i];
      }
      if (!v.empty() || inline_value) {
        if (!parse_number(v, &o.stats_s) || o.stats_s <= 0)
          throw UsageError("--stats: '" + v + "' is not a positive number of seconds");
      }
    } else if (a == "--handoff") {
      const std::string v = need("MODE");
      if (v == "inline")
        o.queue_handoff = false;
      else if (v == "queue")
        o.queue_handoff = true;
      else
        throw UsageError("--handoff: unknown mode '" + v + "' (use inline or queue)");
    } else if (a == "--busy-poll") {
      if (inline_value) throw UsageError("--busy-poll takes no value");
      o.busy_poll = true;
    } else if (a == "--realtime") {
      if (inline_value) throw UsageError("--realtime takes no value");
      o.realtime = true;
    } else {
      throw UsageError("unknown option '" + a + "' (see --help)");
    }
  }
  if (o.help || o.version) return o;
  if (!have_rig || o.rig.empty()) throw UsageError("missing --rig RIG.json (see --help)");
  if (!have_input || o.input.empty()) throw UsageError("missing --input SRC (see --help)");
  return o;
}

}  // namespace oitrack::app
