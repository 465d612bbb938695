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
//          2. guesses: the levels at which a connected region of revealed
//             ch3 pixels (neighbours within 2 px: noisy ch3 is speckled)
//             first looks like an object: it covers guess_area_mm2 and fits
//             between guess_min_extent_mm and guess_extent_mm (the bin's
//             rim is thin or long; fill_filter_guess sets these from the
//             models). A region qualifies again each time it grows 1.5x;
//          3. the first guess is probed. A level without detections raises
//             the lower bound; the next probe is the nearer of the next
//             guess above and the level that the detector's margin there
//             aims at (Detector::last_logit_margin: a YOLO net's objectness
//             rises level by level near its threshold). Past the last
//             guess: a jump of the margin's reach (doubling), or without a
//             margin a gallop (1, 2, 4, ... levels). A first guess that
//             already finds objects walks down (1, 1, 2, 4, ... levels).
//             The bracket is then closed by aimed probes where the margin
//             speaks, by bisection otherwise.
//          Without a guess (guess_area_mm2 <= 0) it visits levels coarse_mm
//          apart from the first one, then bisects.
//   Steps 2-3 assume that once objects are found they stay found within the
//   bracket (revealing more of the top layer does not hide it): true for the
//   oracle detector, whose reveal count only grows with t. The test suite
//   checks Fast == Naive on seeded synthetic frames; the benchmark counts
//   how often a trained or geometric detector agrees.
#include <vector>

#include "pipeline/detect/detector.hpp"
#include "pipeline/encode/encode.hpp"

namespace binpick {

struct FilterParams {
  bool enabled = true;       // off (ablation): one detector run on the unfiltered image
  enum class Search { Naive, Fast } search = Search::Fast;
  double step_mm = 1.0;      // the paper's increment of t
  double coarse_mm = 8.0;    // Fast without a guess: spacing of the coarse levels
  // Fast: the revealed area (mm^2, on a plane facing the camera at the
  // level's depth) of the first guess. < 0: the Pipeline sets 0.7 of the
  // smallest model's top face (fill_filter_guess); 0: no guess (coarse levels).
  double guess_area_mm2 = -1;
  // ... in a region no wider or taller than this (mm at the level's depth;
  // the bin's rim and walls are longer). < 0: the Pipeline sets 1.25 x the
  // largest model's footprint diagonal; 0: no limit.
  double guess_extent_mm = -1;
  // ... and at least this wide and tall (the rim is thin). < 0: the Pipeline
  // sets half the smallest model's footprint width.
  double guess_min_extent_mm = -1;
  // Fast: after a level without detections, probe round(-margin /
  // aim_logits_per_level) levels on (at least 1), where the detector's
  // logit margin is within aim_max_logits of its threshold. The shipped
  // YOLO models' objectness rises by about 0.6 logits per level near it
  // (40 + 40 seeded frames: circular 5.25 -> 4.35 runs per frame, hex 2.93
  // -> 2.58, the same levels; results/perf/pipeline.md). 0: ignore the
  // margin (a detector without one is searched the same way).
  double aim_logits_per_level = 0.6;
  double aim_max_logits = 3.5;
};

struct FilterResult {
  std::vector<Detection> detections;  // at the first level with any
  bool found = false;
  double t_mm = 0;                    // that level (Depth_max + step when none)
  int detector_runs = 0;
  int levels = 0;                     // levels between Depth_min and Depth_max
  double guess_t_mm = 0;              // Fast: the first guess (0 = none)
  cv::Mat filtered;                   // the encoded image at t (what the detector saw)
};

FilterResult filtered_detect(const cv::Mat& encoded, const Frame& frame, const EncodeParams& encode,
                             Detector& detector, const FilterParams& params);

}  // namespace binpick
