#pragma once
// Detector evaluation on a binpick Darknet dataset (darknet has no mAP
// command): AP@IoU (all-point interpolated, per class, then the mean over
// classes with ground truth), and precision / recall of the detections
// scoring at least `threshold`. Greedy matching by score, one detection per
// ground-truth box. Labels are darknet's: "class cx cy w h", normalised.
// "Don't care" boxes (DIR/ignore/X.txt beside DIR/labels/X.txt, same form;
// see DatasetSpec::dont_care_band) are optional: a detection that matches
// no ground truth but one of them counts neither as TP nor as FP.
// The detector sees the encoded image only (Frame depth is empty), as YOLO
// does.
#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/detect/detector.hpp"

namespace binpick {

inline constexpr int kApBootstrapResamples = 1000;

struct DetectionEval {
  double ap = 0;                 // mean over classes with ground truth, "don't care" boxes ignored
  double ap_strict = 0;          // the same, every unmatched detection an FP
  // 95 % interval of `ap`: percentile bootstrap over piles (images named
  // SCENE_FRAME*.png; the frames of one pile are alike), seeded.
  double ap_lo = 0, ap_hi = 0;
  int piles = 0;
  std::vector<double> ap_per_class;
  double precision = 0, recall = 0;  // at `threshold`
  int images = 0, ground_truth = 0, detections = 0;
  int dont_care = 0, dont_care_matched = 0;  // boxes, and detections at the threshold matched to one
  double ms_per_image = 0;
};

// `list`: a file of image paths relative to `dataset` (valid.txt). Throws
// binpick::Error naming the file (and line) for a missing or empty dataset,
// an unreadable image, or a label outside [0, 1] or with an unknown class.
DetectionEval evaluate_detector(Detector& detector, const std::filesystem::path& dataset, const std::string& list,
                                int classes, double iou = 0.5, double threshold = 0.25);

}  // namespace binpick
