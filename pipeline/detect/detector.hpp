#pragma once
// Section 2.3 of the paper: a detector finds objects in the (depth-filtered)
// encoded image. Implementations: YoloDetector (the paper's, Darknet cfg +
// weights through OpenCV DNN), GeometricDetector (no training), and the
// bench's oracle (ground truth; not part of the pipeline).
#include <cmath>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "pipeline/types/camera.hpp"

namespace binpick {

struct Detection {
  cv::Rect box;        // pixels, inside the image
  int class_id = 0;    // index into the pipeline's model list
  float score = 0;     // [0, 1]
};

// Intersection over union of two boxes (0 when they do not overlap).
inline double box_iou(const cv::Rect2d& a, const cv::Rect2d& b) {
  const double i = (a & b).area();
  return i > 0 ? i / (a.area() + b.area() - i) : 0.0;
}

class Detector {
 public:
  virtual ~Detector() = default;
  // `encoded` is the CV_8UC3 image of pipeline/encode after the depth filter;
  // `frame` gives the raw depth and the camera for detectors that need them.
  // Must be deterministic: the depth filter search relies on it.
  virtual std::vector<Detection> detect(const cv::Mat& encoded, const Frame& frame) = 0;
  // How near the last detect() came to the threshold: logit(best candidate's
  // score before thresholding) - logit(threshold), so < 0 when nothing
  // passed. NaN for a detector without such a score. The depth filter aims
  // its next level with it; correctness never depends on it.
  virtual double last_logit_margin() const { return std::nan(""); }
  virtual std::string name() const = 0;
};

}  // namespace binpick
