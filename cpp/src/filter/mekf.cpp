// The MEKF (filter/mekf.hpp) compiled once, as riekf.cpp does the RIEKF.
#include "oitrack/filter/marker_filter_impl.hpp"
#include "oitrack/filter/mekf.hpp"

namespace oitrack {

namespace kalman {
template class MarkerFilter<mekf::Model>;
}  // namespace kalman

Mekf::Mekf(const Rig& rig, const FilterConfig& cfg) : MarkerFilter(rig, cfg) {}
Mekf::~Mekf() = default;

}  // namespace oitrack
