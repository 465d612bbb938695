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
#include "pipeline/detect/yolo_detector.hpp"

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

// The NMS overlap that gives a YOLO model folder its best AP on a
// split. Rings in a pile overlap in the image, so at darknet's 0.45 a ring
// can lose its box to a neighbour's (circular model, 240-pile valid split:
// AP 0.932 at 0.45, 0.974 at 0.65). Each overlap of `grid` in turn, with
// `base`'s other settings; ties go to the lower overlap.
struct NmsChoice {
  float best = kDefaultNmsIou;
  std::vector<std::pair<float, DetectionEval>> evals;  // in grid order
};
inline const std::vector<float> kNmsGrid = {0.30f, 0.35f, 0.40f, 0.45f, 0.50f, 0.55f,
                                            0.60f, 0.65f, 0.70f, 0.75f, 0.80f};
NmsChoice choose_nms_iou(const std::filesystem::path& model_dir, YoloParams base, const std::filesystem::path& dataset,
                         const std::string& list, int classes, const std::vector<float>& grid = kNmsGrid);

}  // namespace binpick
