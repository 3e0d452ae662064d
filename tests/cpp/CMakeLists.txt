# (d) The gtest suite. One file per concept under test.
find_package(GTest REQUIRED)
set(OITRACK_TEST_SOURCES
  test_geometry.cpp test_camera.cpp test_rig.cpp
  test_crc.cpp test_wire_protocol.cpp test_tum.cpp
  test_sim.cpp
  test_triangulation.cpp test_absolute_orientation.cpp test_identification.cpp test_calibration.cpp
  test_riekf.cpp test_covariance_kernels.cpp test_tracker.cpp test_baselines.cpp
  test_app.cpp)
add_executable(oitrack_tests ${OITRACK_TEST_SOURCES})
target_link_libraries(oitrack_tests PRIVATE oitrack::core oitrack::calibration GTest::gtest_main)
target_compile_definitions(oitrack_tests PRIVATE
  OITRACK_SHARED_DATA="${PROJECT_SOURCE_DIR}/../shared/data")
include(GoogleTest)
gtest_discover_tests(oitrack_tests DISCOVERY_TIMEOUT 60)
