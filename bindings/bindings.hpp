#pragma once
#include <pybind11/pybind11.h>
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

namespace oitrack::py_bind {
namespace py = pybind11;
void register_errors(py::module_& m);
void wrap_model(py::module_& m);
void wrap_io(py::module_& m);
void wrap_sim(py::module_& m);
void wrap_optical(py::module_& m);
void wrap_filter(py::module_& m);
void wrap_calibration(py::module_& m);
}  // namespace oitrack::py_bind
