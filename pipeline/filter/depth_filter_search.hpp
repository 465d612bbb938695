#pragma once
// Section 2.2 of the paper: the recursive depth-based filter. ch3 pixels
// deeper than t are zeroed and the detector runs; t starts at Depth_min and
// rises by 1 mm until objects are found (or Depth_max is passed). The first
// level with detections isolates the top layer of the pile.
//
// Two searches give the same detections:
//   Naive  the paper's loop: one detector run per level (the reference).
//   Fast   1. levels whose filtered image equals the previous level's (no
//             ch3 pixel has its depth in between) are skipped: the detector
//             is deterministic, so they cannot change the answer;
//          2. the remaining levels are visited coarse_mm apart until one has
//             detections;
//          3. the first such level is then found by bisection between the
//             last empty coarse level and it, and its detections returned.
//   Step 3 assumes that within one coarse step, once objects are found they
//   stay found (revealing more of the top layer does not hide it). The test
//   suite checks Fast == Naive on seeded synthetic frames.
#include <vector>

#include "pipeline/detect/detector.hpp"
#include "pipeline/encode/encode.hpp"

namespace binpick {

struct FilterParams {
  bool enabled = true;       // off (ablation): one detector run on the unfiltered image
  enum class Search { Naive, Fast } search = Search::Fast;
  double step_mm = 1.0;      // the paper's increment of t
  double coarse_mm = 8.0;    // Fast: spacing of the coarse levels
};

struct FilterResult {
  std::vector<Detection> detections;  // at the first level with any
  bool found = false;
  double t_mm = 0;                    // that level (Depth_max + step when none)
  int detector_runs = 0;
  int levels = 0;                     // levels between Depth_min and Depth_max
  cv::Mat filtered;                   // the encoded image at t (what the detector saw)
};

FilterResult filtered_detect(const cv::Mat& encoded, const Frame& frame, const EncodeParams& encode,
                             Detector& detector, const FilterParams& params);

}  // namespace binpick
