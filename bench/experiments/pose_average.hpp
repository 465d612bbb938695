#pragma once
// binpick's extension after section 3 (the paper poses each ring from one
// frame): a pose averaged over frames of the still bin. `binpick bench
// --average-frames` and `binpick run --average` both use it.
#include <vector>

#include "bench/metrics/pose_error.hpp"
#include "pipeline/pipeline.hpp"

namespace binpick {

// `a`'s pose averaged with the poses the pipeline found for the same object
// in other frames of the unchanged bin: from each result, the estimate of
// a's class with a pose whose origin lies within max_shift_mm of a's, turned
// by the object's symmetry that brings it nearest to a's rotation, if that
// leaves it within max_turn_deg of a's: a pose turned further is another
// answer, not the same one with noise (a part that no symmetry turns over,
// posed face up in one frame and face down in another, would average to a
// quarter turn off; the rings' picks are as they were, results/average5).
// The mean is taken in a's frame (rotation vectors and shifts from a's pose), so a
// frame that finds the same pose leaves it exactly as it was. `used`: the
// poses averaged, a's included. A Kinect v2 frame's edge jitter is drawn
// anew in every frame, and most of a hex ring's angle error with it (the
// same pick's pose in other frames: 12 % of right poses differ by more
// than 10 deg, and 44 % of wrong ones; bench/experiments/NOTES.md,
// "Poses averaged over frames").
ObjectEstimate average_pose(const ObjectEstimate& a, const std::vector<PipelineResult>& others,
                           const std::vector<metrics::SymTransform>& syms, double max_shift_mm = 4, int* used = nullptr,
                           double max_turn_deg = 45);

}  // namespace binpick
