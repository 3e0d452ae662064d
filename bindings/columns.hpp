#pragma once
// Results made of numpy columns (a decoded stream, a replay's associations, a
// simulated scenario): a C++ struct of arrays bound as a read-only Python
// class, each column declared once, here, with its type (numpy's, in the
// generated stub):
//
//   Columns<DecodedStream>(m, "DecodedStream", "doc")
//       .col("imu_t", &DecodedStream::imu_t, "(n,) s")
//       ...
//       .finish();
//
// The same list gives `fields` (the names), keys(), res["imu_t"], "imu_t" in
// res and iteration over the names, so code that read the former dicts keeps
// working, and a short repr. For records of scalars, vectors and lists that
// are also built from Python, see fields.hpp.
#include <memory>
#include <string>
#include <vector>

#include "bindings.hpp"

namespace oitrack::py_bind {

template <class T>
class Columns {
 public:
  Columns(py::handle scope, const char* name, const char* doc)
      : cls_(scope, name, doc), names_(std::make_shared<std::vector<std::string>>()), name_(name) {}

  /// A read-only member that pybind11 converts itself (an array, a record, a list, an optional).
  template <class M>
  Columns& col(const char* name, M T::*pm, const char* doc) {
    names_->emplace_back(name);
    cls_.def_readonly(name, pm, doc);
    return *this;
  }

  py::class_<T>& cls() { return cls_; }

  py::class_<T>& finish() {
    const auto names = names_;
    auto known = [names](const std::string& key) {
      for (const std::string& n : *names)
        if (n == key) return true;
      return false;
    };
    cls_.def("keys", [names](const T&) { return *names; }, "The column names (read access by name: res[name]).");
    cls_.def("__getitem__", [known](py::object self, const std::string& key) -> py::object {
      if (!known(key)) throw py::key_error(key);
      return self.attr(py::str(key));
    });
    cls_.def("__iter__", [names](const T&) { return py::iter(py::cast(*names)); }, "The column names.");
    cls_.def("__len__", [names](const T&) { return names->size(); });
    cls_.def("__contains__", [known](const T&, const py::object& key) {
      return py::isinstance<py::str>(key) && known(key.cast<std::string>());
    });
    const std::string cname = name_;
    cls_.def("__repr__", [cname, names](py::object self) {
      std::string s = cname + "(";
      for (std::size_t i = 0; i < names->size(); ++i) {
        const py::object v = self.attr(py::str((*names)[i]));
        std::string shown;
        if (py::hasattr(v, "shape")) {
          shown = "array" + std::string(py::str(v.attr("shape")));
        } else if (py::isinstance<py::bytes>(v) || py::isinstance<py::list>(v)) {
          shown = std::string(py::str(py::type::handle_of(v).attr("__name__"))) + "(" + std::to_string(py::len(v)) +
                  ")";
        } else {
          shown = py::repr(v);
          if (shown.size() > 40) shown = shown.substr(0, 37) + "...";
        }
        s += (i ? ", " : "") + (*names)[i] + "=" + shown;
      }
      return s + ")";
    });
    cls_.attr("fields") = py::tuple(py::cast(*names_));
    return cls_;
  }

 private:
  py::class_<T> cls_;
  std::shared_ptr<std::vector<std::string>> names_;
  std::string name_;
};

}  // namespace oitrack::py_bind
