#pragma once
// The fixed sizes every per-sample structure is built with (no heap).
#include <cstddef>

namespace oitrack {

constexpr int kMaxCameras = 8;
constexpr int kMaxMarkers = 16;
// Blobs of one exposure, all cameras together: what one CAMERA frame can
// carry (a 255-byte payload of 5-byte records; io/frame.hpp checks it).
constexpr std::size_t kMaxBlobs = 51;

}  // namespace oitrack
