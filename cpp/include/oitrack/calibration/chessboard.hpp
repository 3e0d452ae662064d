#pragma once
// Chessboard corner detection for camera calibration (OpenCV): the paper's
// cameras were calibrated with Bouguet's toolbox [17]; here the same Zhang
// model is fitted by OpenCV's calib3d. A board is described by its *inner*
// corners, columns × rows (OpenCV's patternSize), and the side of a square
// in metres (which sets the unit of every translation calibration returns).
//
// Corners are found with cv::findChessboardCorners and refined with
// cv::cornerSubPix (window 5×5, criteria EPS+COUNT 30, 0.1), as OpenCV's
// own calibration test does; images where no board is found are reported,
// not silently dropped.
#include <algorithm>
#include <cmath>
#include <fstream>
#include <string>
#include <vector>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "oitrack/error.hpp"

namespace oitrack {

/// A planar chessboard: `cols` × `rows` inner corners, squares of `square`
/// metres. Board frame: x along a row, y down the columns, z = 0 on the board.
struct Chessboard {
  int cols = 9;
  int rows = 6;
  double square = 1.0;

  Chessboard() = default;
  Chessboard(int c, int r, double s) : cols(c), rows(r), square(s) { validate(); }

  cv::Size pattern() const { return {cols, rows}; }
  int n_corners() const { return cols * rows; }

  /// A board that looks the same turned by 180° (cols + rows even, e.g. 8×6)
  /// has no defined first corner: OpenCV may number it from either end.
  bool symmetric() const { return (cols + rows) % 2 == 0; }

  void validate() const {
    if (cols < 3 || rows < 3)
      throw Error("chessboard " + std::to_string(cols) + "x" + std::to_string(rows) +
                  ": needs at least 3 inner corners each way (give inner corners, e.g. 9x6 for a 10x7-square board)");
    if (!(square > 0.0) || !std::isfinite(square))
      throw Error("chessboard square size must be a positive length in metres, got " + std::to_string(square));
  }

  /// Corner k (OpenCV's order: row-major, k = col + cols·row) in the board frame.
  std::vector<cv::Point3f> object_points() const {
    std::vector<cv::Point3f> p;
    p.reserve(static_cast<std::size_t>(n_corners()));
    for (int r = 0; r < rows; ++r)
      for (int c = 0; c < cols; ++c)
        p.emplace_back(static_cast<float>(c * square), static_cast<float>(r * square), 0.0f);
    return p;
  }

  std::string str() const { return std::to_string(cols) + "x" + std::to_string(rows); }
};

/// The outcome for one image.
struct BoardDetection {
  std::string image;                // path, or a label for in-memory images
  cv::Size size;                    // image size in pixels
  bool found = false;
  std::string reason;               // why not found (empty when found)
  std::vector<cv::Point2f> corners; // refined corners, OpenCV's order (empty when not found)
};

namespace detail {
inline bool file_exists(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return static_cast<bool>(f);
}
}  // namespace detail

/// Reads an image as 8-bit greyscale. Throws IoError naming the file when it
/// does not exist or cannot be decoded.
inline cv::Mat read_grey_image(const std::string& path) {
  if (!detail::file_exists(path)) throw IoError(path + ": cannot open the image (no such file or not readable)");
  cv::Mat img;
  try {
    img = cv::imread(path, cv::IMREAD_GRAYSCALE);
  } catch (const cv::Exception& e) {
    throw IoError(path + ": cannot decode the image (" + e.what() + ")");
  }
  if (img.empty())
    throw IoError(path + ": cannot decode the image (not an image OpenCV reads, or corrupt): fix or remove it");
  return img;
}

/// Finds the board in an 8-bit greyscale (or colour) image. Never throws for
/// a board that is not there: `found` is false and `reason` says so.
inline BoardDetection find_chessboard(const cv::Mat& image, const Chessboard& board, const std::string& label = "image") {
  board.validate();
  BoardDetection d;
  d.image = label;
  d.size = image.size();
  if (image.empty()) {
    d.reason = "empty image";
    return d;
  }
  cv::Mat grey;
  if (image.channels() == 1)
    grey = image;
  else
    cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  if (grey.depth() != CV_8U) grey.convertTo(grey, CV_8U);
  std::vector<cv::Point2f> corners;
  const bool found = cv::findChessboardCorners(grey, board.pattern(), corners,
                                               cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
  if (!found || static_cast<int>(corners.size()) != board.n_corners()) {
    d.reason = "chessboard " + board.str() + " (inner corners) not found";
    return d;
  }
  const cv::TermCriteria term(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.1);
  cv::cornerSubPix(grey, corners, cv::Size(5, 5), cv::Size(-1, -1), term);
  d.found = true;
  d.corners = std::move(corners);
  return d;
}

/// Reads the image (IoError if unreadable) and finds the board in it.
inline BoardDetection find_chessboard(const std::string& path, const Chessboard& board) {
  return find_chessboard(read_grey_image(path), board, path);
}

/// Numbers the corners of a symmetric board (see Chessboard::symmetric) so
/// that corner 0 is the one nearer the image's top-left: then two cameras
/// looking the same way number it alike. A no-op for asymmetric boards,
/// whose numbering OpenCV fixes by the colours of the corner squares.
inline void canonical_corner_order(const Chessboard& board, std::vector<cv::Point2f>* corners) {
  if (!board.symmetric() || corners->empty()) return;
  const cv::Point2f a = corners->front(), b = corners->back();
  if (a.x + a.y > b.x + b.y) std::reverse(corners->begin(), corners->end());
}

/// Finds the board in each image, in order. Every image must be readable
/// (IoError otherwise) and all must have one size (Error naming the first
/// odd one): a camera has one resolution.
inline std::vector<BoardDetection> find_chessboards(const std::vector<std::string>& paths, const Chessboard& board) {
  board.validate();
  std::vector<BoardDetection> out;
  out.reserve(paths.size());
  for (const std::string& p : paths) {
    const cv::Mat img = read_grey_image(p);
    if (!out.empty() && img.size() != out.front().size)
      throw Error(p + ": image is " + std::to_string(img.cols) + "x" + std::to_string(img.rows) + " but " +
                  out.front().image + " is " + std::to_string(out.front().size.width) + "x" +
                  std::to_string(out.front().size.height) +
                  ": all images of one camera must have the same size (select one camera's images only)");
    out.push_back(find_chessboard(img, board, p));
  }
  return out;
}

}  // namespace oitrack
