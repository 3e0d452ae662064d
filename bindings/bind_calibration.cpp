// Camera / stereo calibration (calibration/{chessboard,camera_calibration,
// point_list}.hpp). Results cross as JSON text in the rig file's own layout
// (the Python layer parses it); bad input raises ValueError naming the fault,
// unreadable files OSError.
#include <utility>

#include "bindings.hpp"
#include "columns.hpp"
#include "fields.hpp"
#include "numpy_convert.hpp"
#include "oitrack/calibration/camera_calibration.hpp"
#include "oitrack/calibration/chessboard.hpp"
#include "oitrack/calibration/point_list.hpp"

namespace oitrack::py_bind {
namespace {

using IntPair = std::pair<int, int>;
using Names = std::pair<std::string, std::string>;

Chessboard board_of(const IntPair& b, double square) { return Chessboard(b.first, b.second, square); }

cv::Size size_of(const IntPair& s, const char* what) {
  if (s.first <= 0 || s.second <= 0)
    throw Error(std::string(what) + " must be a positive WxH in pixels, got " + std::to_string(s.first) + "x" +
                std::to_string(s.second));
  return {s.first, s.second};
}

StereoOptions stereo_options(int flags, bool refine, const Names& names) {
  StereoOptions o;
  o.mono.flags = flags;
  o.refine = refine;
  o.name0 = names.first;
  o.name1 = names.second;
  return o;
}

/// The rig a stereo result updates: empty text is a new rig.
json base_rig(const std::string& text, const std::string& where) {
  if (text.empty()) return json::object();
  try {
    json j = json::parse(text);
    check_stereo_rig_base(j, where);
    return j;
  } catch (const json::parse_error& e) {
    throw RigError(where + ": the existing rig file is not valid JSON (fix it or write to a new --out): " + e.what());
  }
}

/// find_chessboard()'s result.
struct Chessboard {
  std::string image;
  bool found = false;
  std::string reason;
  int width = 0, height = 0;
  py::array_t<double> corners;
};

}  // namespace

void wrap_calibration(py::module_& m) {
  Fields<Rejection>(m, "Rejection", "An image or view a calibration left out, and why.", Policy::keys("Rejection"))
      .readonly("view", &Rejection::view, "the image path or point-list view id")
      .alias("image", &Rejection::view, "view")
      .readonly("reason", &Rejection::reason, "a sentence")
      .finish();
  m.def(
      "calibration_flags",
      [] {
        py::dict d;
        for (const auto& [name, bit] : calibration_flag_table()) d[py::str(name)] = bit;
        return d;
      },
      "OpenCV's CALIB_* flags by name (without the prefix): {name: bit}.");

  using B = Chessboard;
  Columns<B>(m, "Chessboard", "find_chessboard()'s result.")
      .col("image", &B::image, "the path")
      .col("found", &B::found, "")
      .col("reason", &B::reason, "why not found (empty when found)")
      .col("width", &B::width, "image width, px")
      .col("height", &B::height, "image height, px")
      .col("corners", &B::corners, "(n, 2) refined corners, px, OpenCV's order (empty when not found)")
      .finish();
  m.def(
      "find_chessboard",
      [](const std::string& path, const IntPair& board) {
        const BoardDetection d = find_chessboard(path, board_of(board, 1.0));
        return Chessboard{d.image, d.found, d.reason, d.size.width, d.size.height,
                          rows(d.corners.size(), 2, [&](std::size_t i, double* r) {
                            r[0] = d.corners[i].x;
                            r[1] = d.corners[i].y;
                          })};
      },
      py::arg("path"), py::arg("board"),
      "Find a chessboard of board = (cols, rows) inner corners in an image: a Chessboard. Raises OSError for an "
      "unreadable image.");

  m.def(
      "pair_images",
      [](const std::vector<std::string>& cam0, const std::vector<std::string>& cam1) {
        const ImagePairing p = pair_images(cam0, cam1);
        return py::make_tuple(p.pairs, p.rejected, p.by_number);
      },
      py::arg("cam0"), py::arg("cam1"),
      "Pair camera 0's images with camera 1's, by the number in the file names or else by sorted order: "
      "(pairs, rejected (a list of Rejection), by_number).");

  m.def(
      "calibrate_mono_images",
      [](const std::vector<std::string>& images, const IntPair& board, double square, int flags,
         const std::string& name) {
        CalibrationOptions o;
        o.flags = flags;
        o.name = name;
        return mono_report_json(calibrate_mono_images(images, board_of(board, square), o)).dump();
      },
      py::arg("images"), py::arg("board"), py::arg("square"), py::arg("flags") = 0, py::arg("name") = "camera",
      py::call_guard<py::gil_scoped_release>(),
      "Mono calibration from chessboard images (board = (cols, rows) inner corners, square in metres, flags "
      "cv::CALIB_*). Returns JSON text {camera: {name, width, height, K, dist}, calibration: {rms, per_view, "
      "rejected, flags, ...}}.");

  m.def(
      "calibrate_stereo_images",
      [](const std::vector<std::string>& cam0, const std::vector<std::string>& cam1, const IntPair& board,
         double square, int flags, bool refine, const Names& names, const std::string& base, const std::string& where) {
        const json b = base_rig(base, where);  // a broken --out fails before the work
        const StereoCalibration s =
            calibrate_stereo_images(cam0, cam1, board_of(board, square), stereo_options(flags, refine, names));
        return stereo_rig_json(s, b, where).dump();
      },
      py::arg("cam0"), py::arg("cam1"), py::arg("board"), py::arg("square"), py::arg("flags") = 0,
      py::arg("refine") = false, py::arg("names") = Names{"cam0", "cam1"}, py::arg("base_rig") = "",
      py::arg("where") = "rig", py::call_guard<py::gil_scoped_release>(),
      "Stereo calibration from chessboard image pairs, camera 0 (the reference) = cam0. Each camera alone, then "
      "stereoCalibrate with CALIB_FIX_INTRINSIC (refine=True: intrinsics refined too). Returns the rig file's JSON "
      "text: base_rig's keys with cameras / stereo / calibration replaced and missing required keys defaulted.");

  m.def(
      "calibrate_points",
      [](const std::string& csv, const std::string& target, const std::string& camera, const IntPair& size, int flags,
         const std::string& name) {
        CalibrationOptions o;
        o.flags = flags;
        o.name = name;
        const PlanarTarget t = make_planar_target(read_target(target), target);
        return mono_report_json(calibrate_points_mono(t, read_point_csv(csv), camera, size_of(size, "size"), o)).dump();
      },
      py::arg("csv"), py::arg("target"), py::arg("camera") = "", py::arg("size") = IntPair{1024, 768},
      py::arg("flags") = 0, py::arg("name") = "camera", py::call_guard<py::gil_scoped_release>(),
      "Mono calibration from a point list (CSV view,camera,point,x,y) and a planar target (file or 'x,y;x,y;...'). "
      "camera: which camera of the list ('' = its only one). Returns the same JSON as calibrate_mono_images.");

  m.def(
      "read_target",
      [](const std::string& target) {
        const std::vector<Vec3> pts = read_target(target);
        make_planar_target(pts, target);  // the same checks as a calibration's
        return vec3_rows(pts);
      },
      py::arg("target"),
      "The planar target's points (n, 3), metres, from a target file or 'x,y;x,y;...', checked as calibrate_points "
      "checks them.");

  m.def(
      "calibrate_points_stereo",
      [](const std::string& csv, const std::string& target, const std::string& cam0, const std::string& cam1,
         const IntPair& size0, const IntPair& size1, int flags, bool refine, const Names& names,
         const std::string& base, const std::string& where) {
        const json b = base_rig(base, where);
        const PlanarTarget t = make_planar_target(read_target(target), target);
        const StereoCalibration s = calibrate_points_stereo(t, read_point_csv(csv), cam0, cam1, size_of(size0, "size"),
                                                            size_of(size1, "size1"), stereo_options(flags, refine, names));
        return stereo_rig_json(s, b, where).dump();
      },
      py::arg("csv"), py::arg("target"), py::arg("cam0") = "0", py::arg("cam1") = "1",
      py::arg("size0") = IntPair{1024, 768}, py::arg("size1") = IntPair{1024, 768}, py::arg("flags") = 0,
      py::arg("refine") = false, py::arg("names") = Names{"cam0", "cam1"}, py::arg("base_rig") = "",
      py::arg("where") = "rig", py::call_guard<py::gil_scoped_release>(),
      "Stereo calibration from a point list: cameras cam0 (the reference) and cam1 of the list. Returns the rig "
      "file's JSON text as calibrate_stereo_images does.");
}

}  // namespace oitrack::py_bind
