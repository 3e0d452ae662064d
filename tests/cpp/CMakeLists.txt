# (d) The gtest suite. One file per concept under test, one executable per
# file, so a change rebuilds and a developer runs only what it touches
# (`ninja -C build test_rig && build/tests/cpp/test_rig`).
find_package(GTest REQUIRED)
set(OITRACK_TESTS
  test_geometry test_camera test_rig test_rig_fuzz
  test_crc test_wire_protocol test_tum
  test_sim
  test_triangulation test_absolute_orientation test_identification test_calibration
  test_riekf test_covariance_kernels test_tracker test_online_calibration test_baselines
  test_app)
include(GoogleTest)
foreach(name IN LISTS OITRACK_TESTS)
  add_executable(${name} ${name}.cpp)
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
foreach(name IN LISTS OITRACK_TESTS)
  target_compile_options(${name} PRIVATE $<$<CONFIG:Release>:${OITRACK_TEST_OPT_FLAGS}>)
endforeach()

# One precompiled header for all the test files (gtest, Eigen, nlohmann_json:
# parsed once, not in each of them). They share compile flags, so the first
# test's PCH serves them all.
option(OITRACK_TEST_PCH "Precompile the headers every test includes" ON)
if(OITRACK_TEST_PCH)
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
