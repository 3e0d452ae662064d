# A project that uses an installed oitrack through find_package (the ctest
# test cmake_consumer builds it against a staged install).
cmake_minimum_required(VERSION 3.18)
project(oitrack_consumer LANGUAGES CXX)

find_package(oitrack 0.1 REQUIRED)
foreach(t oitrack::core oitrack::calibration)
  if(NOT TARGET ${t})
    message(FATAL_ERROR "find_package(oitrack) did not define ${t}")
  endif()
endforeach()

add_executable(consumer consumer.cpp)
target_link_libraries(consumer PRIVATE oitrack::core)  # no OpenCV
add_executable(consumer_calib consumer_calib.cpp)
target_link_libraries(consumer_calib PRIVATE oitrack::calibration)  # liboitrack_calibration.a and OpenCV
