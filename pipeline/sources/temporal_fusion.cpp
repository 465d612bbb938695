#include "pipeline/sources/temporal_fusion.hpp"

#include <algorithm>

#include "pipeline/types/error.hpp"

namespace binpick {
namespace {

// Median of the sorted v[b, e) (e > b): the mean of the two middle values when even.
float sorted_median(const float* v, int b, int e) {
  const int k = e - b;
  return k % 2 ? v[b + k / 2] : 0.5f * (v[b + k / 2 - 1] + v[b + k / 2]);
}

// The depth of the surface that most of v[0, n) (n > 0) see; see the header.
float surface_median(float* v, int n, float surface_tol_mm) {
  std::sort(v, v + n);
  const int h = n / 2 + 1;  // a majority
  int best = 0;             // the shortest window of h consecutive samples
  for (int b = 1; b + h <= n; ++b)
    if (v[b + h - 1] - v[b] < v[best + h - 1] - v[best]) best = b;
  const float m0 = sorted_median(v, best, best + h);
  int b = 0, e = n;
  while (v[b] < m0 - surface_tol_mm) ++b;
  while (e > b && v[e - 1] > m0 + surface_tol_mm) --e;
  return e - b >= h ? sorted_median(v, b, e) : sorted_median(v, 0, n);
}

}  // namespace

Frame fuse_frames(const std::vector<Frame>& frames, float surface_tol_mm) {
  if (frames.empty()) throw make_error("temporal fusion", "no frames", "Pass at least one frame");
  if (!(surface_tol_mm >= 0))
    throw make_error("temporal fusion", "surface tolerance " + std::to_string(surface_tol_mm) + " mm is negative",
                     "Pass a tolerance of 0 mm or more (3.5 mm: 3 sigma of the Kinect v2's axial noise)");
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
      out.depth_mm.at<float>(v, u) = 2 * valid >= n ? surface_median(d.data(), valid, surface_tol_mm) : 0.0f;
      if (!f0.ir.empty()) {
        std::sort(a.begin(), a.end());
        out.ir.at<float>(v, u) = sorted_median(a.data(), 0, n);
      }
    }
  return out;
}

}  // namespace binpick
