#pragma once
// The estimation error δe = [e_p, e_v, e_q, e_a, e_ω] in the error definition
// that an estimator's covariance describes (riekf.hpp, mekf.hpp,
// optical_only.hpp), for analysis against a ground truth: NEES, the report's
// error plots (python/oitrack/analysis/metrics.py). Defined once, by the
// estimators themselves (filter/make_estimator.cpp).
#include "oitrack/filter/estimator.hpp"
#include "oitrack/filter/state.hpp"

namespace oitrack {

Vec15 estimation_error(EstimatorKind kind, const NavState& est, const NavState& truth);

}  // namespace oitrack
