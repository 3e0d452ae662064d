// Uses the installed headers: a rotation by 300 degrees (w < 0 from exp)
// printed as a TUM line (w >= 0), and the rig file's JSON parser included;
// and the installed liboitrack.a (the tracker's estimator choice).
#include <cstdio>

#include "oitrack/filter/tracker.hpp"
#include "oitrack/io/tum.hpp"
#include "oitrack/model/geometry.hpp"
#include "oitrack/model/rig.hpp"

int main() {
  if (oitrack::parse_estimator_kind("mekf") != oitrack::EstimatorKind::MEKF) return 2;
  const oitrack::Quat q = oitrack::rotvec_to_quat(oitrack::Vec3(0, 0, 1) * (300.0 * M_PI / 180.0));
  char line[oitrack::TumWriter::kLineCap];
  if (oitrack::format_tum_line(line, sizeof line, 1.5, oitrack::Vec3(0.1, 0.2, 0.3), q) < 0) return 1;
  std::fputs(line, stdout);
  return 0;
}
