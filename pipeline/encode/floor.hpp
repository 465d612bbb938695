#pragma once
// binpick (not in the paper): the working area follows the bin floor as the
// frame shows it. Eq. 1's range [Depth_min, Depth_max] and the filter's
// levels come from the config's camera; a camera mounted 20 mm higher than
// measured sees every ring 20 mm deeper, past the last level, and shows the
// detector a depth channel it was not trained on. The floor is the deepest
// surface of the bin, and enough of it shows between and through the parts:
// the shift of the working area is how much deeper (or shallower) the frame
// sees it than the config's camera would.
#include <cstdint>
#include <vector>

#include "pipeline/encode/encode.hpp"
#include "pipeline/types/camera.hpp"
#include "pipeline/types/pose.hpp"

namespace binpick {

struct FloorParams {
  bool follow = false;      // off: the working area is the config's (the paper's)
  Isometry3 T_cam_bin = Isometry3::Identity();  // the config's camera; bin frame: floor top z = 0, centred
  double half_x_mm = 0, half_y_mm = 0;          // the floor's inner half sizes
  double edge_mm = 15;       // pixels whose floor point is this near a wall are not read (the wall's foot)
  double max_shift_mm = 40;  // shifts read past this are not the floor
  // Shifts under this are the sensor's own error on the floor, not the
  // camera's: the simulated Kinect (one-bounce multipath on) reads the
  // paper's bin floor 0.2-0.4 mm deep under a full pile and 1.1 mm deep
  // once it is nearly empty, which would otherwise move the config's own
  // cell's working area by 1 mm now and then.
  double min_shift_mm = 2;
  double min_share = 0.02;   // the floor must show in this share of its pixels
  // > 0: Eq. 2's threshold stays at least this x the floor's median IR.
  // The bin is the background, and a tote brighter than the config's
  // (or a nearer camera) shows its floor in ch3 otherwise, where a
  // detector may box it; but parts as dark as that floor then vanish from
  // ch3 too (README, "The working area that follows the floor"). 0 (the
  // default): the config's threshold.
  double ir_over_floor = 0;
};

struct FloorShift {
  bool measured = false;  // false: too little floor showed; the working area stays the config's
  double shift_mm = 0;    // added to Depth_min and Depth_max
  int floor_pixels = 0;   // pixels read as floor
  int pixels = 0;         // pixels of the config's floor with valid depth within max_shift_mm
  double floor_ir = 0;    // the median IR of the floor's pixels (0: no IR given)
  double ir_threshold_min = 0;  // ir_over_floor x floor_ir: Eq. 2's threshold is at least this (0: off)
};

// A pixel whose ray from the config's camera meets the floor (edge_mm inside
// its walls): its undistorted normalized coordinates, and its depth minus
// the floor's there (r), when that is within max_shift_mm.
struct FloorPixel {
  float x, y, r;
  int32_t at;  // v * width + u
};
std::vector<FloorPixel> floor_pixels(const cv::Mat& depth_mm, const CameraModel& camera, const FloorParams& p);

// `ir` (CV_32F, or empty) gives the floor's brightness.
FloorShift measure_floor_shift(const cv::Mat& depth_mm, const cv::Mat& ir, const CameraModel& camera,
                               const FloorParams& p);

// The working area shifted by s.shift_mm, and Eq. 2's threshold raised to
// s.ir_threshold_min where it is lower.
EncodeParams shifted(const EncodeParams& e, const FloorShift& s);

}  // namespace binpick
