#pragma once
// Live Kinect v2 frames through libfreenect2 (DESIGN.md: Freenect2Source).
// libfreenect2 is not packaged in Debian (TOOLCHAIN.md), so the device part
// is built only when CMake finds it (-Dfreenect2_DIR=.../lib/cmake/freenect2);
// without it, opening a device is a clear error. The conversion of
// libfreenect2's buffers into a binpick Frame is plain code, always built
// and tested. No libfreenect2 type appears in this header.
#include <memory>
#include <string>

#include "pipeline/types/camera.hpp"

namespace binpick {

struct Freenect2Params {
  std::string serial;             // empty: the first Kinect v2 found
  std::string pipeline = "cpu";   // libfreenect2's depth decoding: cpu | opengl | opencl | cuda (as it was built)
  int timeout_ms = 3000;          // the longest wait for one frame
  // libfreenect2 gives mirrored images (left and right swapped, as the
  // Kinect SDK does). binpick's frames are a pinhole camera's view, as the
  // simulator renders them, so they are flipped back.
  bool unmirror = true;
};

// libfreenect2's Freenect2Device::IrCameraParams, field for field.
struct Freenect2IrParams {
  float fx = 0, fy = 0, cx = 0, cy = 0, k1 = 0, k2 = 0, k3 = 0, p1 = 0, p2 = 0;
};

// The camera of libfreenect2's depth and IR images (width x height), as
// binpick's CameraModel. With `unmirror` it is the camera of the flipped
// images: u' = width - 1 - u, so cx' = width - 1 - cx, and the tangential
// term p2 changes sign (x' = -x in the Brown model). libfreenect2's values
// are taken in OpenCV's convention (pixel centres at integers), as the
// simulator's defaults are.
CameraModel camera_from_freenect2(const Freenect2IrParams& p, int width, int height, bool unmirror);

// A Frame from libfreenect2's Depth (float mm; <= 0, NaN and inf are
// invalid, here 0) and Ir (float in [0, 65535]) buffers, row-major,
// width x height each; flipped left to right with `unmirror`. `camera`
// must be camera_from_freenect2's for the same `unmirror`. Throws
// binpick::Error for a null buffer or a size that is not the camera's.
Frame frame_from_freenect2(const float* depth, const float* ir, int width, int height, const CameraModel& camera,
                           bool unmirror);

// Whether this binpick was built with libfreenect2.
bool freenect2_available();

// One Kinect v2, streaming depth and IR at 30 Hz.
class Freenect2Source {
 public:
  // Throws binpick::Error when binpick was built without libfreenect2, when
  // no Kinect v2 (or none with `serial`) is connected, or when it does not
  // start; the message says what to do.
  explicit Freenect2Source(const Freenect2Params& params);
  ~Freenect2Source();
  Freenect2Source(const Freenect2Source&) = delete;
  Freenect2Source& operator=(const Freenect2Source&) = delete;

  // The next depth + IR frame; throws binpick::Error when none comes within
  // timeout_ms.
  Frame next();
  const CameraModel& camera() const;
  const std::string& serial() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace binpick
