#include "pipeline/sources/temporal_fusion.hpp"

#include <algorithm>

#include "pipeline/types/error.hpp"

namespace binpick {
namespace {

// Median of v[0, n) (n > 0): the mean of the two middle values when n is even.
float median(float* v, int n) {
  std::sort(v, v + n);
  return n % 2 ? v[n / 2] : 0.5f * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

Frame fuse_frames(const std::vector<Frame>& frames) {
  if (frames.empty()) throw make_error("temporal fusion", "no frames", "Pass at least one frame");
  const Frame& f0 = frames[0];
  for (size_t i = 0; i < frames.size(); ++i) {
    const Frame& f = frames[i];
    const bool ir_ok = f.ir.empty() == f0.ir.empty() && (f.ir.empty() || (f.ir.type() == CV_32F && f.ir.size() == f0.ir.size()));
    if (f.depth_mm.type() != CV_32F || f.depth_mm.size() != f0.depth_mm.size() || !ir_ok)
      throw make_error("temporal fusion, frame " + std::to_string(i),
                       "depth / IR differ in size or type from frame 0 (need CV_32F, " +
                           std::to_string(f0.depth_mm.cols) + " x " + std::to_string(f0.depth_mm.rows) + ")",
                       "Fuse frames of one camera");
  }
  if (frames.size() == 1) return f0;
  Frame out = f0;
  out.depth_mm = cv::Mat(f0.depth_mm.size(), CV_32F);
  if (!f0.ir.empty()) out.ir = cv::Mat(f0.ir.size(), CV_32F);
  const int n = static_cast<int>(frames.size());
  std::vector<float> d(n), a(n);
  for (int v = 0; v < f0.depth_mm.rows; ++v)
    for (int u = 0; u < f0.depth_mm.cols; ++u) {
      int valid = 0;
      for (int i = 0; i < n; ++i) {
        const float x = frames[i].depth_mm.at<float>(v, u);
        if (x > 0) d[valid++] = x;
        if (!f0.ir.empty()) a[i] = frames[i].ir.at<float>(v, u);
      }
      out.depth_mm.at<float>(v, u) = 2 * valid >= n ? median(d.data(), valid) : 0.0f;
      if (!f0.ir.empty()) out.ir.at<float>(v, u) = median(a.data(), n);
    }
  return out;
}

}  // namespace binpick
