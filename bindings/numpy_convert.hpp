#pragma once
// Numpy conversions shared by the bindings: C++ vectors out as arrays (taken
// over without a copy, or copied), Eigen rows out as (n, k) arrays, and
// numbers and (n, k) arrays in, with one sentence naming the argument.
#include <cmath>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include "bindings.hpp"
#include "oitrack/error.hpp"
#include "oitrack/model/geometry.hpp"

namespace oitrack::py_bind {

using DArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

/// A numpy array that takes over a std::vector (no copy).
template <class T>
py::array_t<T> adopt(std::vector<T>&& v, std::vector<py::ssize_t> shape) {
  auto* holder = new std::vector<T>(std::move(v));
  py::capsule owner(holder, [](void* p) { delete static_cast<std::vector<T>*>(p); });
  std::vector<py::ssize_t> strides(shape.size());
  py::ssize_t s = sizeof(T);
  for (std::size_t k = shape.size(); k-- > 0;) {
    strides[k] = s;
    s *= shape[k];
  }
  return py::array_t<T>(shape, strides, holder->data(), owner);
}

/// A copy of v as an array of the given shape.
template <class T>
py::array_t<T> to_array(const std::vector<T>& v, std::vector<py::ssize_t> shape) {
  py::array_t<T> a(shape);
  if (!v.empty()) std::memcpy(a.mutable_data(), v.data(), v.size() * sizeof(T));
  return a;
}

template <class T>
py::array_t<T> to_array(const std::vector<T>& v) {
  return to_array(v, {static_cast<py::ssize_t>(v.size())});
}

/// (n, cols) doubles, row i filled by fill(i, double* row).
template <class F>
py::array_t<double> rows(std::size_t n, int cols, F&& fill) {
  py::array_t<double> a({static_cast<py::ssize_t>(n), static_cast<py::ssize_t>(cols)});
  auto m = a.mutable_unchecked<2>();
  for (std::size_t i = 0; i < n; ++i) fill(i, &m(static_cast<py::ssize_t>(i), 0));
  return a;
}

inline py::array_t<double> vec3_rows(const std::vector<Vec3>& v) {
  return rows(v.size(), 3, [&](std::size_t i, double* r) {
    for (int k = 0; k < 3; ++k) r[k] = v[i][k];
  });
}

/// Scalar last (x, y, z, w), as TUM files and scipy.
inline py::array_t<double> quat_rows(const std::vector<Quat>& v) {
  return rows(v.size(), 4, [&](std::size_t i, double* r) {
    for (int k = 0; k < 4; ++k) r[k] = v[i].coeffs()[k];
  });
}

/// (3,) array.
inline py::array_t<double> vec3_array(const Vec3& v) {
  py::array_t<double> a(3);
  for (int k = 0; k < 3; ++k) a.mutable_data()[k] = v[k];
  return a;
}

/// (n,) of T, element i from get(i).
template <class T, class F>
py::array_t<T> array_of(std::size_t n, F&& get) {
  py::array_t<T> a(static_cast<py::ssize_t>(n));
  T* p = a.mutable_data();
  for (std::size_t i = 0; i < n; ++i) p[i] = get(i);
  return a;
}

/// A flat list (or 1-D array) of finite numbers.
inline std::vector<double> finite_numbers(const py::handle& v, const std::string& what) {
  if (py::isinstance<py::str>(v)) throw Error(what + " must be a list of numbers.");
  std::vector<double> out;
  try {
    const DArray a = DArray::ensure(v);
    if (!a || a.ndim() != 1) throw Error(what + " must be a flat list of numbers.");
    out.assign(a.data(), a.data() + a.size());
  } catch (const py::error_already_set&) {
    throw Error(what + " must be a list of numbers.");
  }
  for (double x : out)
    if (!std::isfinite(x)) throw Error(what + " must hold finite numbers.");
  return out;
}

/// Any array-like of numbers as a C-contiguous array of doubles (ValueError otherwise).
inline DArray numbers_array(const py::handle& obj, const std::string& what) {
  DArray a = DArray::ensure(obj);
  if (!a) {
    PyErr_Clear();
    throw py::value_error(what + " must be an array of numbers.");
  }
  return a;
}

/// An (n, cols) array of doubles (any array-like), n checked when n_expect > 0.
inline DArray matrix(const py::handle& obj, int cols, std::size_t n_expect, const std::string& what) {
  DArray a;
  try {
    a = DArray::ensure(obj);
  } catch (const py::error_already_set&) {
  }
  if (!a) PyErr_Clear();
  if (!a || a.ndim() != 2 || a.shape(1) != cols)
    throw Error(what + " must be an (n, " + std::to_string(cols) + ") array.");
  if (n_expect != 0 && static_cast<std::size_t>(a.shape(0)) != n_expect)
    throw Error(what + " has " + std::to_string(a.shape(0)) + " rows, expected " + std::to_string(n_expect) + ".");
  return a;
}

inline std::vector<Vec3> vec3_list(const py::handle& obj, std::size_t n_expect, const std::string& what) {
  const DArray a = matrix(obj, 3, n_expect, what);
  std::vector<Vec3> v(static_cast<std::size_t>(a.shape(0)));
  auto m = a.unchecked<2>();
  for (py::ssize_t i = 0; i < a.shape(0); ++i) v[static_cast<std::size_t>(i)] = Vec3(m(i, 0), m(i, 1), m(i, 2));
  return v;
}

}  // namespace oitrack::py_bind
