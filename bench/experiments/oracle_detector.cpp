#include "bench/experiments/oracle_detector.hpp"

#include "pipeline/types/error.hpp"

namespace binpick {

std::vector<Detection> OracleDetector::detect(const cv::Mat& encoded, const Frame&) {
  if (!gt_) throw make_error("oracle detector", "no ground truth for this frame", "Call set_ground_truth first");
  std::vector<Detection> out;
  for (const auto& o : gt_->objects) {
    if (!o.topmost || o.px_count_visib == 0 || o.visib_fract < min_visib_) continue;
    int shown = 0;
    const cv::Rect b = o.bbox_visib;
    for (int v = b.y; v < b.y + b.height; ++v)
      for (int u = b.x; u < b.x + b.width; ++u)
        if (o.mask_visib.at<uchar>(v, u) && encoded.at<cv::Vec3b>(v, u)[2]) ++shown;
    if (shown >= reveal_ * o.px_count_visib) out.push_back({b, o.model_index, 1.0f});
  }
  return out;
}

}  // namespace binpick
