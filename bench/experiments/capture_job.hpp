#pragma once
// `binpick capture`: record live Kinect v2 frames (pipeline/sources/
// freenect2_source.hpp) as a BOP scene folder that `binpick run --source
// file:DIR` replays: scene_camera.json, depth/IIIIII.png, ir/IIIIII.png
// (FileSource's layout). A recording of a real bin can then be compared
// with simulated frames of the same bin, frame for frame.
#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/sources/freenect2_source.hpp"

namespace binpick {

struct CaptureOptions {
  Freenect2Params kinect;
  int frames = 1;  // consecutive frames (a still bin: the same scene with new sensor noise)
  std::filesystem::path out;
};

struct CaptureReport {
  int frames = 0;
  std::string serial;
  double wall_s = 0;
};

// Writes `frames` into `dir` (new or empty) in FileSource's layout, each
// file atomically; on failure nothing is left. Throws binpick::Error.
void write_recording(const std::filesystem::path& dir, const std::vector<Frame>& frames);

// Checks --out, opens the device, records, writes (write_recording).
CaptureReport run_capture(const CaptureOptions& options);

}  // namespace binpick
