# Debian 12 ships OpenCVConfig.cmake only in the full libopencv-dev; the slim
# libopencv-calib3d-dev / libopencv-imgcodecs-dev packages carry headers and
# libraries alone. Find the few modules we need directly.
find_package(OpenCV QUIET COMPONENTS core imgproc calib3d imgcodecs)
set(OITRACK_OPENCV_CONFIG ${OpenCV_FOUND})  # the package config then finds it the same way
if(OpenCV_FOUND)
  add_library(oitrack_opencv INTERFACE)
  target_include_directories(oitrack_opencv INTERFACE ${OpenCV_INCLUDE_DIRS})
  target_link_libraries(oitrack_opencv INTERFACE ${OpenCV_LIBS})
else()
  find_path(OITRACK_OPENCV_INCLUDE opencv2/calib3d.hpp PATH_SUFFIXES opencv4 REQUIRED)
  set(_libs)
  foreach(m core imgproc calib3d imgcodecs features2d flann)
    find_library(OITRACK_OPENCV_${m} opencv_${m} REQUIRED)
    list(APPEND _libs ${OITRACK_OPENCV_${m}})
  endforeach()
  add_library(oitrack_opencv INTERFACE)
  target_include_directories(oitrack_opencv INTERFACE ${OITRACK_OPENCV_INCLUDE})
  target_link_libraries(oitrack_opencv INTERFACE ${_libs})
endif()
add_library(oitrack::opencv ALIAS oitrack_opencv)
set_target_properties(oitrack_opencv PROPERTIES EXPORT_NAME opencv)
