cmake_minimum_required(VERSION 3.18)
project(oitrack VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()

option(OITRACK_BUILD_TESTS "Build the gtest suite" ON)
option(OITRACK_BUILD_BENCH "Build the Google Benchmark executable" ON)
# OFF: the test and benchmark executables are left out of the default build
# (`make demo` needs neither); `cmake --build B --target oitrack_tests` and
# `--target oitrack_bench` build them (the Makefile does so).
option(OITRACK_TESTS_IN_ALL "Build the tests and benchmarks with the default target" ON)
option(OITRACK_BUILD_PYTHON "Build the pybind11 module" OFF)
if(SKBUILD)
  set(OITRACK_BUILD_PYTHON ON)
endif()

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.2 REQUIRED)
find_package(Threads REQUIRED)
include(cmake/FindOpenCVDebian.cmake)

# (a) The library: model, filter, optical, io, sim. Header-heavy: what is
# small, or a template, stays inline in cpp/include; every larger function
# (the tracker, the estimator factory, the identification, triangulation,
# the rig file, the scenarios and the calibrations) is compiled once here
# (cpp/src), so a program that includes its header does not instantiate its
# Eigen decompositions again (docs/benchmarks.md, "Build time"). The RIEKF's
# and the MEKF's filters are explicit instantiations in riekf.cpp / mekf.cpp
# (extern templates in their headers).
set(OITRACK_CORE_SOURCES_A
  cpp/src/filter/make_estimator.cpp
  cpp/src/filter/riekf.cpp
  cpp/src/filter/mekf.cpp
  cpp/src/filter/replay.cpp
  cpp/src/calibration/sensor_unit.cpp
  cpp/src/calibration/gravity.cpp
  cpp/src/optical/tool_design.cpp
  cpp/src/filter/tracker_stats.cpp
  cpp/src/filter/scalar_batch.cpp
  cpp/src/filter/optical_only.cpp
  cpp/src/filter/indirect_ekf.cpp
  cpp/src/model/rig.cpp
  cpp/src/sim/trajectory.cpp
  cpp/src/sim/sampled_trajectory.cpp)
set(OITRACK_CORE_SOURCES_B
  cpp/src/optical/identification.cpp
  cpp/src/optical/pose_profile.cpp
  cpp/src/filter/tracker.cpp
  cpp/src/filter/hypothesis_bank.cpp
  cpp/src/filter/association.cpp
  cpp/src/filter/batch_nis.cpp
  cpp/src/optical/triangulation.cpp
  cpp/src/optical/absolute_orientation.cpp
  cpp/src/sim/scenario.cpp
  cpp/src/sim/broad.cpp)
add_library(oitrack_core STATIC ${OITRACK_CORE_SOURCES_A} ${OITRACK_CORE_SOURCES_B})
# Two unity translation units, one per core: every file parses Eigen and
# instantiates the same decompositions and products in its front end, so
# compiling them in two groups pays that twice instead of once per file
# (-DOITRACK_LIB_UNITY=OFF: one object per file, for incremental work).
option(OITRACK_LIB_UNITY "Build the library as two unity translation units" ON)
if(OITRACK_LIB_UNITY)
  set_target_properties(oitrack_core PROPERTIES UNITY_BUILD ON UNITY_BUILD_MODE GROUP)
  set_source_files_properties(${OITRACK_CORE_SOURCES_A} PROPERTIES UNITY_GROUP core_a)
  set_source_files_properties(${OITRACK_CORE_SOURCES_B} PROPERTIES UNITY_GROUP core_b)
  # GCC 12's -Wmaybe-uninitialized false positive inside Eigen's
  # fixed-capacity reductions once the files are inlined together (as in the
  # tests' unity programs).
  target_compile_options(oitrack_core PRIVATE $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>)
endif()
add_library(oitrack::core ALIAS oitrack_core)
target_include_directories(oitrack_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/cpp/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(oitrack_core PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json Threads::Threads)
target_compile_features(oitrack_core PUBLIC cxx_std_17)
target_compile_options(oitrack_core PUBLIC $<BUILD_INTERFACE:$<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra>>)
set_target_properties(oitrack_core PROPERTIES EXPORT_NAME core OUTPUT_NAME oitrack)

# Camera and stereo calibration need OpenCV's calib3d; kept apart so the
# estimator never pulls it in.
add_library(oitrack_calibration STATIC cpp/src/calibration/camera_calibration.cpp cpp/src/calibration/point_list.cpp)
add_library(oitrack::calibration ALIAS oitrack_calibration)
target_link_libraries(oitrack_calibration PUBLIC oitrack::core oitrack::opencv)
set_target_properties(oitrack_calibration PROPERTIES EXPORT_NAME calibration OUTPUT_NAME oitrack_calibration
                      UNITY_BUILD ${OITRACK_LIB_UNITY})

# Installation for other CMake projects: the headers, the two libraries and
# find_package(oitrack) with oitrack::core (liboitrack.a: Eigen, nlohmann_json,
# threads) and oitrack::calibration (liboitrack_calibration.a, adds OpenCV).
# Component oitrack_dev; a wheel build (scikit-build) leaves it out unless
# asked for by component.
set(_oitrack_dev_excl)
if(SKBUILD)
  set(_oitrack_dev_excl EXCLUDE_FROM_ALL)
endif()
set(OITRACK_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/oitrack)
install(DIRECTORY cpp/include/oitrack DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
        COMPONENT oitrack_dev ${_oitrack_dev_excl})
install(TARGETS oitrack_core oitrack_calibration oitrack_opencv EXPORT oitrackTargets
        COMPONENT oitrack_dev ${_oitrack_dev_excl})
install(EXPORT oitrackTargets NAMESPACE oitrack:: DESTINATION ${OITRACK_CMAKE_DIR}
        COMPONENT oitrack_dev ${_oitrack_dev_excl})
configure_package_config_file(cmake/oitrackConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/oitrackConfig.cmake
                              INSTALL_DESTINATION ${OITRACK_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/oitrackConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/oitrackConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/oitrackConfigVersion.cmake
        DESTINATION ${OITRACK_CMAKE_DIR} COMPONENT oitrack_dev ${_oitrack_dev_excl})

add_subdirectory(cpp)

if(OITRACK_BUILD_PYTHON)
  add_subdirectory(bindings)
endif()

set(_oitrack_excl)
if(NOT OITRACK_TESTS_IN_ALL)
  set(_oitrack_excl EXCLUDE_FROM_ALL)
endif()

if(OITRACK_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp ${_oitrack_excl})
  get_property(_oitrack_test_targets DIRECTORY tests/cpp PROPERTY BUILDSYSTEM_TARGETS)
  add_custom_target(oitrack_tests)
  add_dependencies(oitrack_tests ${_oitrack_test_targets})
  # A separate project built against a staged install of this one.
  add_test(NAME cmake_consumer COMMAND ${CMAKE_COMMAND}
    -DBUILD_DIR=${CMAKE_BINARY_DIR} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}/tests/cmake_consumer
    -DWORK_DIR=${CMAKE_BINARY_DIR}/cmake_consumer -DCXX=${CMAKE_CXX_COMPILER} -DGENERATOR=${CMAKE_GENERATOR}
    -DMAKE_PROGRAM=${CMAKE_MAKE_PROGRAM} -P ${PROJECT_SOURCE_DIR}/tests/cmake_consumer/run_consumer_test.cmake)
endif()

if(OITRACK_BUILD_BENCH)
  add_subdirectory(bench ${_oitrack_excl})
endif()
