#include "pipeline/filter/depth_filter_search.hpp"

#include <cmath>
#include <map>

#include "pipeline/types/error.hpp"

namespace binpick {
namespace {

// One detector run at level k, remembered so that no level runs twice.
class LevelRunner {
 public:
  LevelRunner(const cv::Mat& encoded, const Frame& frame, Detector& det, double t0, double step)
      : encoded_(encoded), frame_(frame), det_(det), t0_(t0), step_(step) {}
  double t(int k) const { return t0_ + k * step_; }
  const std::vector<Detection>& run(int k) {
    auto it = cache_.find(k);
    if (it != cache_.end()) return it->second.first;
    cv::Mat img = encoded_.clone();
    depth_filter(img, frame_.depth_mm, t(k));
    ++runs;
    auto& slot = cache_[k];
    slot.first = det_.detect(img, frame_);
    slot.second = img;
    return slot.first;
  }
  FilterResult result(int k, int levels) {
    FilterResult r;
    r.detector_runs = runs;
    r.levels = levels;
    if (k < 0) {
      r.t_mm = t(levels);
      return r;
    }
    run(k);
    r.detections = cache_[k].first;
    r.filtered = cache_[k].second;
    r.found = !r.detections.empty();
    r.t_mm = t(k);
    return r;
  }
  int runs = 0;

 private:
  const cv::Mat& encoded_;
  const Frame& frame_;
  Detector& det_;
  double t0_, step_;
  std::map<int, std::pair<std::vector<Detection>, cv::Mat>> cache_;
};

// Levels whose filtered image differs from the level before: level 0, and
// every k where some ch3 pixel's depth d first satisfies d <= t_k (the same
// comparison as depth_filter).
std::vector<int> changing_levels(const cv::Mat& encoded, const cv::Mat& depth, const LevelRunner& L, int levels) {
  std::vector<char> changes(levels, 0);
  changes[0] = 1;
  for (int v = 0; v < encoded.rows; ++v)
    for (int u = 0; u < encoded.cols; ++u) {
      const float d = depth.at<float>(v, u);
      if (!(d > 0) || encoded.at<cv::Vec3b>(v, u)[2] == 0) continue;
      int k = std::max(0, static_cast<int>(std::ceil((d - L.t(0)) / (L.t(1) - L.t(0)))));
      while (k > 0 && d <= L.t(k - 1)) --k;
      while (k < levels && d > L.t(k)) ++k;
      if (k < levels) changes[k] = 1;
    }
  std::vector<int> out;
  for (int k = 0; k < levels; ++k)
    if (changes[k]) out.push_back(k);
  return out;
}

}  // namespace

FilterResult filtered_detect(const cv::Mat& encoded, const Frame& frame, const EncodeParams& enc, Detector& det,
                             const FilterParams& p) {
  if (encoded.type() != CV_8UC3 || encoded.size() != frame.depth_mm.size())
    throw make_error("depth filter", "encoded image must be CV_8UC3 and the size of the depth image",
                     "Pass the output of encode_frame for this frame");
  if (!p.enabled) {
    FilterResult r;
    r.detections = det.detect(encoded, frame);
    r.found = !r.detections.empty();
    r.detector_runs = 1;
    r.t_mm = enc.depth_max_mm;
    r.filtered = encoded;
    return r;
  }
  if (!(p.step_mm > 0) || !(p.coarse_mm > 0))
    throw make_error("depth filter", "step_mm and coarse_mm must be > 0", "Fix the filter parameters");
  const int levels = static_cast<int>(std::floor((enc.depth_max_mm - enc.depth_min_mm) / p.step_mm + 1e-9)) + 1;
  LevelRunner L(encoded, frame, det, enc.depth_min_mm, p.step_mm);

  if (p.search == FilterParams::Search::Naive) {
    for (int k = 0; k < levels; ++k)
      if (!L.run(k).empty()) return L.result(k, levels);
    return L.result(-1, levels);
  }

  const std::vector<int> cand = changing_levels(encoded, frame.depth_mm, L, levels);
  const auto found = [&](size_t i) { return !L.run(cand[i]).empty(); };
  if (found(0)) return L.result(cand[0], levels);
  size_t lo = 0;  // last candidate known to give no detections
  while (lo + 1 < cand.size()) {
    size_t hi = lo + 1;
    while (hi + 1 < cand.size() && L.t(cand[hi]) < L.t(cand[lo]) + p.coarse_mm) ++hi;
    if (!found(hi)) {
      lo = hi;
      continue;
    }
    while (hi - lo > 1) {  // first level with detections in (lo, hi]
      const size_t mid = (lo + hi) / 2;
      (found(mid) ? hi : lo) = mid;
    }
    return L.result(cand[hi], levels);
  }
  return L.result(-1, levels);
}

}  // namespace binpick
