# (c) The Python module oitrack._core.
find_package(Python REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)
pybind11_add_module(_core MODULE
  module.cpp bind_model.cpp bind_io.cpp bind_sim.cpp bind_optical.cpp
  bind_filter.cpp bind_calibration.cpp)
target_link_libraries(_core PRIVATE oitrack::core oitrack::calibration)
install(TARGETS _core DESTINATION oitrack)
