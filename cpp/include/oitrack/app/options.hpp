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
#include "oitrack/filter/tracker_options.hpp"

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
  std::string status;     // "" = off; --status DST: one "t STATUS" line per pose line
  EstimatorKind filter = EstimatorKind::RIEKF;
  double predict_ms = 0.0;
  std::string igtl;       // "" = off; "PORT" or "HOST:PORT"
  std::string igtl_device = "ToolToReference";  // --igtl-device NAME
  bool igtl_valid_only = false;                 // --igtl-valid-only
  std::string udp;        // "" = off; "HOST:PORT"
  double stats_s = 0.0;   // 0 = no periodic line
  double coast_limit_s = 0.5;  // --coast-limit → TrackerOptions::coast_limit_s
  double ok_sigma_mm = 3.0, ok_sigma_deg = 1.0;  // --ok-sigma MM,DEG → TrackerOptions::ok_sigma_p / ok_sigma_deg
  bool calib_time_offset = true;    // --no-calib-time-offset → TrackerOptions::calib_time_offset
  bool calib_imu_position = true;    // --no-calib-imu-position → TrackerOptions::calib_imu_position
  bool scale_test = true;            // --no-scale-test → TrackerOptions::scale_test_z = 0
  double noise_tolerance = TrackerOptions{}.noise_tolerance;  // --noise-tolerance X
  bool pose_in_marker_frame = true;  // --pose-frame imu|markers → TrackerOptions::pose_in_marker_frame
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
         "  --status DST          pose status: one line 't STATUS' per pose line, same order and\n"
         "                        same t; STATUS is OK, COASTING or INVALID. A file, a FIFO or -\n"
         "                        (stdout, when --output is a file); flushed like --output\n"
         "  --filter NAME         riekf (default), mekf, indirect or optical\n"
         "  --coast-limit S       seconds of IMU-only tracking after the last accepted camera\n"
         "                        frame before poses become INVALID (default 0.5; 0 < S <= 3600)\n"
         "  --ok-sigma MM,DEG     the pose's largest position σ (mm) and attitude σ (degrees) for\n"
         "                        it to be OK (default 3,1; each > 0 and at most 1000)\n"
         "  --no-calib-time-offset  do not estimate the camera time offset online (it is on:\n"
         "                        the summary gives its value; `oitrack calibrate online` writes it)\n"
         "  --no-calib-imu-position  do not estimate the IMU's position relative to the markers\n"
         "                        online (it is on: observable while the tool turns)\n"
         "  --no-scale-test       do not make poses INVALID (miscalibrated) when the blobs show the\n"
         "                        tool scaled against the rig (a camera moved since the stereo\n"
         "                        calibration, or the markers not where the rig says); the summary\n"
         "                        still gives the scale\n"
         "  --noise-tolerance X   the blobs may be up to X times noisier than the rig's\n"
         "                        camera.pixel_noise: the filter runs with the noise the\n"
         "                        innovations show, up to that (default 1.5; 1: the rig's\n"
         "                        figure as it is; 1 <= X <= 10)\n"
         "  --pose-frame F        markers (default): the pose of the body frame as the rig's\n"
         "                        markers define it; imu: of the IMU's own frame as the online\n"
         "                        calibration locates it (INVALID until the tool has turned)\n"
         "  --predict MS          extrapolate each output pose MS milliseconds ahead (constant\n"
         "                        acceleration and body rate); the line's t is then t + MS\n"
         "  --udp HOST:PORT       also send each pose as one UDP datagram: its TUM line's 8\n"
         "                        fields, a space and the STATUS word\n"
         "  --igtl [HOST:]PORT    OpenIGTLink server: one TRANSFORM per pose, translation in mm,\n"
         "                        header version 2 with metadata TransformStatus (OK for OK and\n"
         "                        COASTING, INVALID) and OitrackStatus (the exact status)\n"
         "                        (PORT 0: any free port, printed on stderr; usually 18944)\n"
         "  --igtl-device NAME    the TRANSFORM's device name (default ToolToReference)\n"
         "  --igtl-valid-only     send only poses whose TransformStatus is OK\n"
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
         "Exit status (a summary goes to stderr whenever the tracker ran):\n"
         "  0  the input ended (end of file, the writer of a FIFO or pipe closed it, or the\n"
         "     device hung up), SIGINT/SIGTERM (even while a consumer has stopped reading:\n"
         "     what could not be written is counted as not written), or the reader of the\n"
         "     pose or status stream went away (closed pipe or FIFO)\n"
         "  1  an output failed: writing the pose stream or the --status stream gave an\n"
         "     error other than a closed reader (disk full, file size limit, I/O error); the\n"
         "     file then ends with the last whole line, the summary says how many were\n"
         "     written and the error is on stderr\n"
         "  2  bad usage or option value, a bad rig file, or an input or output that cannot\n"
         "     be opened (nothing is written)\n";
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

/// A number of seconds in (0, max_s]: the one check and message of every
/// seconds-valued option.
inline double parse_seconds(const std::string& opt, const std::string& v, double max_s) {
  double s = 0.0;
  if (!parse_number(v, &s) || !(s > 0.0) || s > max_s)
    throw UsageError(opt + ": '" + v + "' is not a number of seconds greater than 0 and at most " +
                     std::to_string(static_cast<long long>(max_s)));
  return s;
}

/// OpenIGTLink device names are at most 20 bytes; printable ASCII keeps them
/// readable in every client.
inline void check_igtl_device(const std::string& v) {
  bool ok = !v.empty() && v.size() <= 20;
  for (char c : v) ok = ok && c >= 0x21 && c <= 0x7e;
  if (!ok) throw UsageError("--igtl-device: '" + v + "' is not 1 to 20 printable ASCII characters without spaces");
}

inline Options parse_options(int argc, const char* const* argv) {
  Options o;
  std::vector<std::string> args(argv + 1, argv + argc);
  bool have_rig = false, have_input = false, have_igtl_device = false;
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
    } else if (a == "--status") {
      o.status = need("a file, a FIFO or -");
      if (o.status.empty()) throw UsageError("--status: empty path");
    } else if (a == "--coast-limit") {
      o.coast_limit_s = parse_seconds("--coast-limit", need("seconds"), 3600.0);
    } else if (a == "--ok-sigma") {
      const std::string v = need("MM,DEG");
      const std::size_t comma = v.find(',');
      double mm = 0.0, deg = 0.0;
      if (comma == std::string::npos || !parse_number(v.substr(0, comma), &mm) ||
          !parse_number(v.substr(comma + 1), &deg) || !(mm > 0.0) || !(deg > 0.0) || mm > 1000.0 || deg > 1000.0)
        throw UsageError("--ok-sigma: '" + v + "' is not MM,DEG with two numbers greater than 0 and at most 1000");
      o.ok_sigma_mm = mm;
      o.ok_sigma_deg = deg;
    } else if (a == "--igtl-device") {
      o.igtl_device = need("a device name");
      check_igtl_device(o.igtl_device);
      have_igtl_device = true;
    } else if (a == "--no-calib-time-offset" || a == "--no-calib-imu-position" || a == "--calib-imu-position") {
      // --calib-imu-position: the default since the marker-frame pose; kept for old command lines.
      if (inline_value) throw UsageError(a + " takes no value");
      if (a == "--no-calib-time-offset") o.calib_time_offset = false;
      else o.calib_imu_position = a == "--calib-imu-position";
    } else if (a == "--no-scale-test") {
      if (inline_value) throw UsageError("--no-scale-test takes no value");
      o.scale_test = false;
    } else if (a == "--noise-tolerance") {
      const std::string v = need("a factor");
      double x = 0.0;
      if (!parse_number(v, &x) || !(x >= 1.0) || x > TrackerOptions::kMaxNoiseTolerance)
        throw UsageError("--noise-tolerance: '" + v + "' is not a number from 1 to 10");
      o.noise_tolerance = x;
    } else if (a == "--pose-frame") {
      const std::string v = need("imu or markers");
      if (v != "imu" && v != "markers") throw UsageError("--pose-frame: '" + v + "' is not imu or markers");
      o.pose_in_marker_frame = v == "markers";
    } else if (a == "--igtl-valid-only") {
      if (inline_value) throw UsageError("--igtl-valid-only takes no value");
      o.igtl_valid_only = true;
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
      if (!v.empty() || inline_value) o.stats_s = parse_seconds("--stats", v, 3600.0);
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
  if (o.igtl.empty() && o.igtl_valid_only) throw UsageError("--igtl-valid-only needs --igtl");
  if (o.igtl.empty() && have_igtl_device) throw UsageError("--igtl-device needs --igtl");
  if (!o.status.empty() && o.status == o.output)
    throw UsageError("--status: '" + o.status + "' is also the --output; give the status its own file");
  return o;
}

}  // namespace oitrack::app
