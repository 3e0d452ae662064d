#include "bindings.hpp"
#include "oitrack/model/rig.hpp"

namespace oitrack::py_bind {

void register_errors(py::module_& m) {
  // Bad input is a ValueError with the sentence; I/O problems are OSError.
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const IoError& e) {
      PyErr_SetString(PyExc_OSError, e.what());
    } catch (const Error& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    }
  });
  (void)m;
}

void wrap_model(py::module_& m) {
  m.def(
      "rig_validate",
      [](const std::string& text, const std::string& where) { return Rig::from_string(text, where).to_json().dump(); },
      py::arg("text"), py::arg("where") = "rig",
      "Parse and validate a rig file's JSON text (rig-file.md); returns the normalised JSON. Raises ValueError naming the key.");
  m.def(
      "camera_project",
      [](const std::string& rig_text, int camera, const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>& X) {
        const Rig rig = Rig::from_string(rig_text);
        if (camera < 0 || camera >= rig.n_cameras()) throw Error("camera index out of range");
        Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor> out(X.rows(), 2);
        for (Eigen::Index i = 0; i < X.rows(); ++i) {
          Vec2 px;
          const Vec3 Xc = rig.extrinsics[static_cast<std::size_t>(camera)].apply(X.row(i).transpose());
          if (rig.cameras[static_cast<std::size_t>(camera)].project(Xc, &px))
            out.row(i) = px.transpose();
          else
            out.row(i).setConstant(std::numeric_limits<double>::quiet_NaN());
        }
        return out;
      },
      py::arg("rig_json"), py::arg("camera"), py::arg("points"),
      "Project (n,3) points given in camera 0's frame into camera `camera` (pixels, NaN behind it).");
}

}  // namespace oitrack::py_bind
