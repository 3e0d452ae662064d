#pragma once
// The one place that names every concrete estimator: parse a kind, build one
// (cpp/src/filter/make_estimator.cpp).
#include <memory>
#include <string>

#include "oitrack/filter/estimator.hpp"
#include "oitrack/model/rig.hpp"

namespace oitrack {

/// "riekf", "mekf", "indirect" (or "indirect_ekf", "iekf"), "optical" (or
/// "optical_only"); anything else is an Error that names the choices.
EstimatorKind parse_estimator_kind(const std::string& s);
/// A new estimator of that kind (filter/make_estimator.cpp: the one place that
/// knows every concrete estimator).
std::unique_ptr<Estimator> make_estimator(EstimatorKind kind, const Rig& rig, const FilterConfig& cfg);

}  // namespace oitrack
