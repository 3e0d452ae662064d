#pragma once
// Errors that reach a user carry a sentence naming the problem; bindings map
// them to Python ValueError / OSError.
#include <stdexcept>
#include <string>

namespace oitrack {

/// Bad input (a file, an argument, a degenerate configuration). Never thrown
/// from the per-sample hot path.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A rig file that breaks rig-file.md; `what()` names the key and the fault.
class RigError : public Error {
 public:
  using Error::Error;
};

/// A file or device that cannot be opened, read or written.
class IoError : public Error {
 public:
  using Error::Error;
};

#define OITRACK_CHECK(cond, msg)                           \
  do {                                                     \
    if (!(cond)) throw ::oitrack::Error(std::string(msg)); \
  } while (0)

}  // namespace oitrack
