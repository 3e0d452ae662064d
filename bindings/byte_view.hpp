#pragma once
// A wire-protocol stream handed over from Python: bytes, bytearray,
// memoryview or a contiguous 1-D uint8 array, read in place (no copy).
#include <cstddef>
#include <cstdint>
#include <string>

#include "bindings.hpp"

namespace oitrack::py_bind {

struct ByteView {
  py::buffer_info info;  // keeps the buffer alive and exported while in use
  const std::uint8_t* data = nullptr;
  std::size_t size = 0;
};

inline ByteView byte_view(const py::object& obj, const char* name) {
  if (!PyObject_CheckBuffer(obj.ptr()))
    throw py::value_error(std::string(name) + " must be bytes, bytearray, memoryview or a uint8 array.");
  ByteView v;
  v.info = py::reinterpret_borrow<py::buffer>(obj).request();
  const bool contiguous = v.info.ndim == 1 && (v.info.shape[0] <= 1 || v.info.strides[0] == 1);
  if (v.info.itemsize != 1 || !contiguous)
    throw py::value_error(std::string(name) + " must be a contiguous buffer of single bytes.");
  v.data = static_cast<const std::uint8_t*>(v.info.ptr);
  v.size = static_cast<std::size_t>(v.info.shape[0]);
  return v;
}

}  // namespace oitrack::py_bind
