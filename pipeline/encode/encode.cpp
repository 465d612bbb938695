#include "pipeline/encode/encode.hpp"

#include <algorithm>
#include <cmath>

#include "pipeline/types/error.hpp"

namespace binpick {
namespace {

uchar to_u8(double x) { return static_cast<uchar>(std::lround(255.0 * std::clamp(x, 0.0, 1.0))); }

}  // namespace

cv::Mat encode_frame(const cv::Mat& depth, const cv::Mat& ir, const EncodeParams& p) {
  if (depth.type() != CV_32F || ir.type() != CV_32F || depth.size() != ir.size())
    throw make_error("encode", "depth and IR must be CV_32F images of the same size", "Pass a binpick Frame");
  if (!(p.depth_max_mm > p.depth_min_mm))
    throw make_error("encode", "depth_max_mm must be greater than depth_min_mm", "Fix the encode section");
  cv::Mat out(depth.size(), CV_8UC3);
  const double range = p.depth_max_mm - p.depth_min_mm;
  for (int v = 0; v < depth.rows; ++v)
    for (int u = 0; u < depth.cols; ++u) {
      const double d = depth.at<float>(v, u), i = ir.at<float>(v, u);
      const bool valid = d > 0;
      const uchar ch1 = valid ? to_u8((d - p.depth_min_mm) / range) : 0;  // Eq. 1
      const uchar ch2 = to_u8(i / p.ir_max);
      const bool foreground = valid && d >= p.depth_min_mm && d <= p.depth_max_mm && i >= p.ir_threshold;  // Eq. 2
      out.at<cv::Vec3b>(v, u) = {ch1, ch2, foreground ? ch2 : uchar(0)};
    }
  return out;
}

int depth_filter(cv::Mat& encoded, const cv::Mat& depth, double t_mm) {
  int changed = 0;
  for (int v = 0; v < encoded.rows; ++v)
    for (int u = 0; u < encoded.cols; ++u) {
      const float d = depth.at<float>(v, u);
      uchar& c3 = encoded.at<cv::Vec3b>(v, u)[2];
      if ((d <= 0 || d > t_mm) && c3 != 0) {
        c3 = 0;
        ++changed;
      }
    }
  return changed;
}

}  // namespace binpick
