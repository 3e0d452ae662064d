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
option(OITRACK_BUILD_PYTHON "Build the pybind11 module" OFF)
if(SKBUILD)
  set(OITRACK_BUILD_PYTHON ON)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.2 REQUIRED)
find_package(Threads REQUIRED)
include(cmake/FindOpenCVDebian.cmake)

# (a) The header-heavy library: model, filter, optical, io, sim.
add_library(oitrack_core INTERFACE)
add_library(oitrack::core ALIAS oitrack_core)
target_include_directories(oitrack_core INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/cpp/include>)
target_link_libraries(oitrack_core INTERFACE Eigen3::Eigen nlohmann_json::nlohmann_json Threads::Threads)
target_compile_options(oitrack_core INTERFACE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra>)

# Calibration and the OpenCV cross-checks need OpenCV's calib3d; kept apart so
# the estimator never pulls it in.
add_library(oitrack_calibration INTERFACE)
add_library(oitrack::calibration ALIAS oitrack_calibration)
target_link_libraries(oitrack_calibration INTERFACE oitrack::core oitrack::opencv)

add_subdirectory(cpp)

if(OITRACK_BUILD_PYTHON)
  add_subdirectory(bindings)
endif()

if(OITRACK_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
endif()

if(OITRACK_BUILD_BENCH)
  add_subdirectory(bench)
endif()
