#pragma once
// The oracle (bench only, never in pipeline/): detections from ground truth,
// to measure pose error without detector error. It reports the topmost
// objects whose visible mask is at least `reveal_fraction` uncovered in the
// filtered ch3, so the depth filter stops at the level where the top layer
// appears, as with a real detector. Box = the visible mask's bounding box,
// score 1, class = the object's model index.
#include "pipeline/detect/detector.hpp"
#include "sim/scene/ground_truth.hpp"

namespace binpick {

class OracleDetector : public Detector {
 public:
  explicit OracleDetector(double reveal_fraction = 0.5, double min_visib_fract = 0.1)
      : reveal_(reveal_fraction), min_visib_(min_visib_fract) {}
  void set_ground_truth(const scene::FrameGroundTruth* gt) { gt_ = gt; }
  std::vector<Detection> detect(const cv::Mat& encoded, const Frame& frame) override;
  std::string name() const override { return "oracle"; }

 private:
  const scene::FrameGroundTruth* gt_ = nullptr;
  double reveal_, min_visib_;
};

}  // namespace binpick
