#pragma once
// Pose verification (binpick's addition after section 3.2; the paper has
// none): does the pose found for a detection explain the depth image, and
// is the object at that pose free on top? The model is drawn at the pose
// into a depth buffer (from its point cloud) and compared with the measured
// depth pixel by pixel:
//   occluded  the measurement is in front of the model's surface: something
//             lies on the object (it is not topmost) or the pose is inside
//             another object;
//   support   the measurement agrees with the model's surface;
//   behind    a patch of the model's face, in one piece, is measured behind
//             it: the pose lies over a surface that dips below it;
//   bounds    the four above, each as a share of its bound, summed: a pose
//             near several bounds at once;
// and the model's box at the pose is compared with the detector's box (a
// pose on a neighbour of the boxed ring, after reboxing, does not explain
// the detection). A pick loop picks verified objects first.
#include <cmath>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "pipeline/register/register.hpp"
#include "pipeline/types/camera.hpp"

namespace binpick {

struct VerifyParams {
  bool enabled = true;
  double min_box_iou = 0.5;         // detector box vs the model's box at the pose
  double occluder_mm = 4.0;         // a measurement this much nearer than the model occludes it
  double max_occluded_frac = 0.02;  // of the model's interior pixels with valid depth (TPs: 95 % <= 0.01)
  // The projection's edge pixels (the 1 px rim the interior leaves out)
  // measured in front of the model by at least rim_occluder_height_frac x
  // the model's height (or occluder_mm, whichever is more): a neighbour
  // lying on the object's rim (a ring 1-7 % hidden), which is about a ring's
  // height above the rim there. A free ring's rim shows some of its
  // neighbours too, through the edge jitter of a Kinect v2 frame (~1.6 px),
  // but only those higher than the bound. Held-out paper benchmarks (seeds
  // 2-4, one frame), the picked rings' rim fraction: free hex rings p95
  // 0.030 (bound 4 mm = 0.8 x 5 mm), free circular rings p95 0.052 at 4 mm
  // and 0.019 at 8 mm (0.8 x 10 mm); the circular not-topmost picks 15 of
  // 17 above 0.02 at 8 mm. Pick loop, seeds 1-4, TP with the check off ->
  // on: hex 537 -> 548 of 598 picks, circular 374 -> 372 of 397 (its
  // rejected rings leave more frames with no verified pose, whose picks are
  // mostly FP). 1: off.
  double max_rim_occluded_frac = 0.03;
  double rim_occluder_height_frac = 0.8;
  // The registration's in-plane spread (RegisterResult::in_plane_spread_deg):
  // a hex ring whose silhouette hardly fixes its angle about the axis (a
  // single Kinect v2 frame's edges jitter by ~1.6 px, about 3 mm).
  // Hex paper benchmark, 1 frame, 149 picks: TP 127 / 133 / 137 with no
  // check / 4.5 / 4 deg.  Off (infinite) for a continuous symmetry.
  double max_in_plane_spread_deg = 4.0;
  double support_mm = 4.0;          // |measured - model| within this: the pixel is explained
  double min_support_frac = 0.5;
  // The largest 8-connected patch of interior pixels where the model's flat
  // face (top or bottom) is nearest and the measurement lies more than
  // support_mm behind it, as a share of the interior: the pose covers a
  // surface below it. A ring tilted under a neighbour shows its high side
  // and the neighbour's face at about one height; the plane fit takes both
  // for its top face, the pose comes out flat (axis ~8 deg off), and the
  // ring's own face dips behind it on the neighbour's side. Edge jitter
  // shows what lies beyond a free ring's narrow face too, but in scattered
  // pixels (and along its side walls, left out). Held-out seeds 9-12, the
  // picked verified poses with the check off: hex TP p95 0.08, 6 of 528
  // above 0.12, not topmost 18 of 25; circular TP 1 of 367 above.
  // Pick loop, TP off -> on: hex seeds 9-12 543 -> 558 of 598 picks (not
  // topmost 28 -> 14), fresh seeds 25-32 1069 -> 1088 of 1194; circular
  // seeds 9-12 381 both ways, 25-28 374 -> 373 of 398. 1: off.
  double max_behind_patch_frac = 0.12;
  // When no pose of the first level verifies, the filter goes on: t rises
  // by each of these (mm past the level found) in turn, and the new
  // detections there are posed and verified, until one passes. Paper
  // circular benchmark: up to 10 mm, 87 / 99 TP and 7 picks among
  // unverified poses; up to 30 mm, 93 / 99 and 4 (hex unchanged).
  std::vector<double> deeper_mm = {3, 6, 10, 15, 20, 30};
  // The filter's level can cut a ring that leans from below it onto the top
  // layer: only its upper part shows, and the detector misses it. relook:
  // after the levels above, the detector also runs once on the unfiltered
  // image, and its new detections that reach above the level (at least
  // relook_min_px pixels nearer than it) are posed and verified too.
  // Held-out piles (seeds 9-16 judged it, 18-21 confirmed), TP with it off
  // -> on: circular 749 -> 758 of ~790 picks and 374 -> 378 of ~398; hex
  // 1052 -> 1027 of ~1190 (more rings of the layer below get posed, and some
  // pass). So experiments turn it on per object (`pipeline: relook`).
  bool relook = false;
  int relook_min_px = 10;
  // Two verified poses whose models overlap in the image: the one the other
  // lies on (at least under_min_px pixels where the other's model is nearer
  // by under_mm) is not free, and fails verification ("under"). Poses whose
  // origins are within a quarter diameter are taken as one ring. Held-out
  // seeds 9-16, TP off -> on: hex 1052 -> 1053, circular 749 -> 750 (two
  // verified rings, one on the other, are rare without relook). 0: off.
  int under_min_px = 3;
  double under_mm = 1.0;
  // A pose near several of the bounds above at once: the occluded, rim,
  // support and behind measures, each as a share of its bound (support:
  // its shortfall from 1), summed (VerifyResult::bounds_used, 4 at most
  // for a pose that passes each). A ring under a neighbour's edge often
  // passes each check narrowly, as a free ring seldom does. Held-out seeds
  // 5-21 (100 piles), the verified picks of the committed pipeline: hex TP
  // median 1.10, p95 1.98, not topmost median 2.01; above 2.2, hex 50 of
  // 2699 TP (1.9 %) and 31 of 78 not topmost, circular 39 of 1869 TP and
  // 11 of 31. A ring that fails is picked later, once its neighbour is
  // gone. Pick loop, one frame, TP off -> on: hex fresh seeds 60-75 2187
  // -> 2201 of 2387 (not topmost 76 -> 62), seeds 5-21 2761 -> 2770 of
  // 2983; circular 60-65 580 -> 583 of 597, 5-21 1921 / 1989 -> 1915 / 1986
  // (bench/experiments/NOTES.md, "The bounds check"). INFINITY: off.
  double max_bounds_used = 2.2;
};

struct VerifyResult {
  bool checked = false;  // false: verification off or no pose
  bool pass = true;
  std::string reason;    // "box", "occluded", "rim", "support", "behind", "angle", "bounds", "under" (the first that failed); empty when passed
  double box_iou = 0;
  double occluded_frac = 0, support_frac = 0;
  double rim_occluded_frac = 0;  // of the projection's edge pixels (not interior) with valid depth
  double behind_patch_frac = 0;  // of the interior pixels with valid depth (max_behind_patch_frac)
  double bounds_used = 0;  // the occluded, rim, support and behind measures, each as a share of its bound, summed
  int model_px = 0;      // interior pixels of the model's projection with valid measured depth
};

// The model's depth (mm, camera Z; 0 where it does not project) at T_cam_obj
// inside `box`, from its point cloud (nearest point per pixel). flat_face,
// when given: CV_8U, 255 where that point lies on a flat face (its normal
// within 25 deg of the axis), not on a side wall.
cv::Mat model_depth(const ModelCloud& model, const CameraModel& cam, const Isometry3& T_cam_obj, const cv::Rect& box,
                    cv::Mat* flat_face = nullptr);

// VerifyResult::bounds_used of r's measures under p's bounds (a bound of 0,
// or a support floor of 1, adds nothing).
double bounds_used(const VerifyResult& r, const VerifyParams& p);

VerifyResult verify_pose(const cv::Mat& depth_mm, const CameraModel& cam, const ModelCloud& model,
                         const Isometry3& T_cam_obj, const cv::Rect& detection_box, const cv::Rect& model_box,
                         const VerifyParams& p, double in_plane_spread_deg = NAN);

}  // namespace binpick
