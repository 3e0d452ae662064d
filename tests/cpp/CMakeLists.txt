# (d) The gtest suite: one file per concept under test.
#
# By default the files build as three unity translation units (CMake's
# UNITY_BUILD): every file that includes the tracker instantiates the same
# Eigen decompositions and filters in its front end, whether or not it calls
# them, so compiling them together does that once per group instead of once
# per file (docs/benchmarks.md, "Build time"). Each file keeps its helpers in
# a namespace named for it, so the files also build on their own:
# -DOITRACK_TEST_UNITY=OFF gives one executable per file, for a developer who
# rebuilds and runs only what a change touches
# (`ninja -C build test_rig && build/tests/cpp/test_rig`).
find_package(GTest REQUIRED)
set(OITRACK_TESTS_CORE
  test_geometry test_camera test_rig test_rig_fuzz
  test_crc test_wire_protocol test_tum
  test_sim
  test_triangulation test_absolute_orientation test_calibration test_rest_detector test_identification)
# The estimators' tests: the longest group (the estimator templates are
# instantiated here), so the identification's tests go with the core group
# to balance the two compile jobs.
set(OITRACK_TESTS_FILTER
  test_estimator_conformance test_riekf test_covariance_kernels test_tracker test_online_calibration
  test_baselines)
# test_app replaces the global operator new (its allocation counter), so it
# stays a program of its own.
set(OITRACK_TESTS_APP test_app)
option(OITRACK_TEST_UNITY "Build the C++ tests as three unity programs (tests_core, tests_filter, test_app)" ON)
include(GoogleTest)
set(OITRACK_TESTS)
if(OITRACK_TEST_UNITY)
  foreach(group IN ITEMS core filter)
    string(TOUPPER ${group} _G)
    set(_files)
    foreach(name IN LISTS OITRACK_TESTS_${_G})
      list(APPEND _files ${name}.cpp)
    endforeach()
    add_executable(tests_${group} ${_files})
    set_target_properties(tests_${group} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 0)
    list(APPEND OITRACK_TESTS tests_${group})
  endforeach()
  add_executable(test_app test_app.cpp)
  list(APPEND OITRACK_TESTS test_app)
else()
  foreach(name IN LISTS OITRACK_TESTS_CORE OITRACK_TESTS_FILTER OITRACK_TESTS_APP)
    add_executable(${name} ${name}.cpp)
    list(APPEND OITRACK_TESTS ${name})
  endforeach()
endif()
foreach(name IN LISTS OITRACK_TESTS)
  target_link_libraries(${name} PRIVATE oitrack::core oitrack::calibration GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    OITRACK_SHARED_DATA="${PROJECT_SOURCE_DIR}/../shared/data")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endforeach()

# The test files are built with -O2 in Release builds (the library code they
# test is the same; -O3 costs about 25 % more compile time: test_rig 21.7 s
# at -O3, 17.1 s at -O2, 12.5 s at -O1). oitrack-rt and the module keep the
# build type's flags.
set(OITRACK_TEST_OPT_FLAGS "-O2" CACHE STRING "Optimisation flags of the test files in Release builds")
# GCC 12 reports -Wmaybe-uninitialized inside Eigen's fixed-capacity
# reductions once the test files are inlined together: a known false
# positive, kept out of the test output.
foreach(name IN LISTS OITRACK_TESTS)
  target_compile_options(${name} PRIVATE $<$<CONFIG:Release>:${OITRACK_TEST_OPT_FLAGS}>
                         $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>)
endforeach()

# One precompiled header for the one-per-file test programs (gtest, Eigen,
# nlohmann_json: parsed once, not in each of them). They share compile flags,
# so the first test's PCH serves them all. Not for the unity programs: each
# parses those headers once anyway, and REUSE_FROM would make them wait for
# the owner to link.
option(OITRACK_TEST_PCH "Precompile the headers every test includes" ON)
if(OITRACK_TEST_PCH AND NOT OITRACK_TEST_UNITY)
  list(GET OITRACK_TESTS 0 _oitrack_pch_owner)
  target_precompile_headers(${_oitrack_pch_owner} PRIVATE
    <gtest/gtest.h> <Eigen/Dense> <Eigen/Geometry> <nlohmann/json.hpp>
    <algorithm> <cmath> <random> <string> <vector>)
  foreach(name IN LISTS OITRACK_TESTS)
    if(NOT name STREQUAL _oitrack_pch_owner)
      target_precompile_headers(${name} REUSE_FROM ${_oitrack_pch_owner})
    endif()
  endforeach()
endif()
