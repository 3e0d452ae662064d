// The one place that knows every concrete estimator: the tracker, the
// bindings and oitrack-rt choose one by EstimatorKind (filter/estimator_factory.hpp).
#include <memory>
#include <string>

#include "oitrack/error.hpp"
#include "oitrack/filter/estimation_error.hpp"
#include "oitrack/filter/estimator_factory.hpp"
#include "oitrack/filter/indirect_ekf.hpp"
#include "oitrack/filter/mekf.hpp"
#include "oitrack/filter/optical_only.hpp"
#include "oitrack/filter/riekf.hpp"

namespace oitrack {

EstimatorKind parse_estimator_kind(const std::string& s) {
  if (s == "riekf") return EstimatorKind::RIEKF;
  if (s == "mekf") return EstimatorKind::MEKF;
  if (s == "indirect" || s == "indirect_ekf" || s == "iekf") return EstimatorKind::IndirectEKF;
  if (s == "optical" || s == "optical_only") return EstimatorKind::OpticalOnly;
  throw Error("unknown filter '" + s + "' (expected riekf, mekf, indirect or optical).");
}

std::unique_ptr<Estimator> make_estimator(EstimatorKind kind, const Rig& rig, const FilterConfig& cfg) {
  switch (kind) {
    case EstimatorKind::RIEKF: return std::make_unique<Riekf>(rig, cfg);
    case EstimatorKind::MEKF: return std::make_unique<Mekf>(rig, cfg);
    case EstimatorKind::IndirectEKF: return std::make_unique<IndirectEkf>(rig, cfg);
    case EstimatorKind::OpticalOnly: return std::make_unique<OpticalOnly>(rig, cfg);
  }
  throw Error("make_estimator: unknown estimator kind.");
}

Vec15 estimation_error(EstimatorKind kind, const NavState& est, const NavState& truth) {
  switch (kind) {
    case EstimatorKind::RIEKF:
    case EstimatorKind::IndirectEKF: return riekf::Model::error(est, truth);  // the indirect EKF's is the RIEKF's
    case EstimatorKind::MEKF: return mekf::Model::error(est, truth);
    case EstimatorKind::OpticalOnly: return OpticalOnly::error_between(est, truth);
  }
  throw Error("estimation_error: unknown estimator kind.");
}

}  // namespace oitrack
