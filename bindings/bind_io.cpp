#include "bindings.hpp"

namespace oitrack::py_bind {
void wrap_io(py::module_& m) { (void)m; }
}  // namespace oitrack::py_bind
