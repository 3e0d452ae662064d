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
