// Uses the installed liboitrack_calibration.a and OpenCV through
// oitrack::calibration: a camera's matrix in OpenCV's form.
#include <cstdio>

#include "oitrack/calibration/camera_calibration.hpp"

int main() {
  const oitrack::Camera cam(1330.0, 1330.0, 511.5, 383.5, 1024, 768);
  const cv::Mat K = oitrack::camera_matrix_cv(cam);
  std::printf("%g %g\n", K.at<double>(0, 0), K.at<double>(0, 2));
  return 0;
}
