// oitrack._core: one wrap_* function per area, gathered here.
#include "bindings.hpp"

PYBIND11_MODULE(_core, m) {
  m.doc() = "oitrack native core (C++/Eigen): model, filter, optical, calibration, io, sim";
  m.attr("__version__") = "0.1.0";
  oitrack::py_bind::register_errors(m);
  oitrack::py_bind::wrap_model(m);
  oitrack::py_bind::wrap_io(m);
  oitrack::py_bind::wrap_sim(m);
  oitrack::py_bind::wrap_optical(m);
  oitrack::py_bind::wrap_filter(m);
  oitrack::py_bind::wrap_calibration(m);
}
