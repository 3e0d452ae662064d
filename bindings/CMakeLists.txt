# (c) The Python module oitrack._core.
find_package(Python REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)
# The module is glue: the estimator, the replay loop and the simulator run in
# liboitrack.a (-O3). So no link-time optimisation (pybind11's default; its
# link was a serial step of about a minute at the end of a fresh build) and
# -O1 in Release builds, which halves the module's compile time
# (docs/benchmarks.md, "Build time"). -DCMAKE_INTERPROCEDURAL_OPTIMIZATION=ON
# and -DOITRACK_MODULE_OPT_FLAGS=-O3 turn them back.
if(NOT DEFINED CMAKE_INTERPROCEDURAL_OPTIMIZATION)
  set(CMAKE_INTERPROCEDURAL_OPTIMIZATION OFF)
endif()
set(OITRACK_MODULE_OPT_FLAGS "-O1" CACHE STRING "Optimisation flags of the module's files in Release builds")
# The heavy pair first: ninja starts jobs in this order, and the long one
# should not wait behind the short one for a core.
pybind11_add_module(_core MODULE
  bind_filter.cpp bind_optical.cpp
  module.cpp bind_model.cpp bind_io.cpp bind_sim.cpp bind_calibration.cpp)
target_link_libraries(_core PRIVATE oitrack::core oitrack::calibration)
target_compile_options(_core PRIVATE $<$<CONFIG:Release>:${OITRACK_MODULE_OPT_FLAGS}>)
# Two unity translation units, compiled in parallel: the files that include
# the identification and the tracker together (their Eigen decompositions are
# instantiated once, not once per file), and the rest.
option(OITRACK_MODULE_UNITY "Build the module's files as two unity translation units" ON)
if(OITRACK_MODULE_UNITY)
  set_target_properties(_core PROPERTIES UNITY_BUILD ON UNITY_BUILD_MODE GROUP)
  set_source_files_properties(bind_filter.cpp bind_optical.cpp PROPERTIES UNITY_GROUP estimation)
  set_source_files_properties(module.cpp bind_model.cpp bind_io.cpp bind_sim.cpp bind_calibration.cpp
                              PROPERTIES UNITY_GROUP rest)
endif()
install(TARGETS _core DESTINATION oitrack)
