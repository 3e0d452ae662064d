// The RIEKF (filter/riekf.hpp) compiled once: the explicit instantiation of
// its marker filter, which riekf.hpp declares extern, and the class's key
// functions (so its vtable is emitted here only).
#include "oitrack/filter/marker_filter_impl.hpp"
#include "oitrack/filter/riekf.hpp"

namespace oitrack {

namespace kalman {
template class MarkerFilter<riekf::Model>;
}  // namespace kalman

Riekf::Riekf(const Rig& rig, const FilterConfig& cfg) : MarkerFilter(rig, cfg) {}
Riekf::~Riekf() = default;

}  // namespace oitrack
