#include "pipeline/filter/depth_filter_search.hpp"

#include <algorithm>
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
    margin_[k] = det_.last_logit_margin();
    return slot.first;
  }
  // The detector's logit margin at level k (run(k) first); NaN if it has none.
  double margin(int k) const { return margin_.at(k); }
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
  std::map<int, double> margin_;
};

// The level of every ch3 pixel with valid depth: the first k with d <= t_k
// (the same comparison as depth_filter); `levels` when it never shows.
int pixel_level(float d, const LevelRunner& L, int levels) {
  int k = std::max(0, static_cast<int>(std::ceil((d - L.t(0)) / (L.t(1) - L.t(0)))));
  while (k > 0 && d <= L.t(k - 1)) --k;
  while (k < levels && d > L.t(k)) ++k;
  return k;
}

struct LevelPlan {
  std::vector<int> changing;  // levels whose filtered image differs from the level before (level 0 included)
  // Levels at which a revealed region looks like an object: first, and again
  // each time it has grown 1.5x (the bin's rim breaks into such pieces
  // before it closes, so one guess is not enough).
  std::vector<int> guesses;
};

// Union-find over pixels, revealed level by level. Each
// region keeps its size and bounding box, so that a region of object size
// can be told from the bin's rim and walls (which also pass the IR
// threshold, but are long).
struct Regions {
  std::vector<int32_t> parent, size;
  std::vector<cv::Vec4i> box;      // u0, v0, u1, v1
  std::vector<int32_t> qualified;  // the region's size when it last looked like an object (0: never)
  explicit Regions(size_t n) : parent(n, -1), size(n, 0), box(n), qualified(n, 0) {}
  int32_t root(int32_t i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  }
  int32_t reveal(int32_t i, int u, int v) {
    parent[i] = i;
    size[i] = 1;
    box[i] = {u, v, u, v};
    return i;
  }
  int32_t join(int32_t a, int32_t b) {  // returns the root of a's region
    a = root(a);
    if (parent[b] < 0) return a;  // not revealed yet
    b = root(b);
    if (a == b) return a;
    if (size[a] < size[b]) std::swap(a, b);
    parent[b] = a;
    size[a] += size[b];
    qualified[a] = std::max(qualified[a], qualified[b]);
    box[a] = {std::min(box[a][0], box[b][0]), std::min(box[a][1], box[b][1]), std::max(box[a][2], box[b][2]),
              std::max(box[a][3], box[b][3])};
    return a;
  }
};

LevelPlan plan_levels(const cv::Mat& encoded, const Frame& frame, const LevelRunner& L, int levels,
                      const FilterParams& p) {
  const cv::Mat& depth = frame.depth_mm;
  std::vector<std::vector<int32_t>> at(levels);  // pixels first revealed at each level
  for (int v = 0; v < encoded.rows; ++v)
    for (int u = 0; u < encoded.cols; ++u) {
      const float d = depth.at<float>(v, u);
      if (!(d > 0) || encoded.at<cv::Vec3b>(v, u)[2] == 0) continue;
      const int k = pixel_level(d, L, levels);
      if (k < levels) at[k].push_back(v * encoded.cols + u);
    }
  LevelPlan plan;
  for (int k = 0; k < levels; ++k)
    if (k == 0 || !at[k].empty()) plan.changing.push_back(k);
  if (!(p.guess_area_mm2 > 0)) return plan;
  Regions reg(static_cast<size_t>(encoded.rows) * encoded.cols);
  // A region qualifies again once it has grown by kRegrow: more of an object shows.
  constexpr double kRegrow = 1.5;
  const int W = encoded.cols, H = encoded.rows;
  const double f2 = frame.camera.fx * frame.camera.fy, f = std::sqrt(f2);
  for (int k = 0; k < levels; ++k) {
    const double min_px = p.guess_area_mm2 * f2 / (L.t(k) * L.t(k));
    const double max_extent_px = p.guess_extent_mm > 0 ? p.guess_extent_mm * f / L.t(k) : 1e9;
    const double min_extent_px = p.guess_min_extent_mm * f / L.t(k);
    for (const int32_t i : at[k]) {
      const int u = i % W, v = i / W;
      int32_t r = reg.reveal(i, u, v);
      // Neighbours within 2 px: ch3 of a noisy ring is speckled.
      for (int dv = -2; dv <= 2; ++dv)
        for (int du = -2; du <= 2; ++du)
          if ((du || dv) && u + du >= 0 && u + du < W && v + dv >= 0 && v + dv < H) r = reg.join(r, i + dv * W + du);
      const cv::Vec4i& b = reg.box[r];
      const int w = b[2] - b[0] + 1, h = b[3] - b[1] + 1;
      if (reg.size[r] >= std::max(min_px, kRegrow * reg.qualified[r]) && std::max(w, h) <= max_extent_px &&
          std::min(w, h) >= min_extent_px) {
        reg.qualified[r] = reg.size[r];
        if (plan.guesses.empty() || plan.guesses.back() != k) plan.guesses.push_back(k);
      }
    }
  }
  return plan;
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

  const LevelPlan plan = plan_levels(encoded, frame, L, levels, p);
  const std::vector<int>& cand = plan.changing;
  const auto found = [&](size_t i) { return !L.run(cand[i]).empty(); };
  // The first candidate with detections in (lo, hi], given found(hi) and,
  // unless lo < 0, !found(lo).
  const auto bisect = [&](long lo, long hi) {
    while (hi - lo > 1) {
      const long mid = lo + (hi - lo) / 2;
      (found(static_cast<size_t>(mid)) ? hi : lo) = mid;
    }
    return L.result(cand[static_cast<size_t>(hi)], levels);
  };
  if (!plan.guesses.empty()) {
    const long n = static_cast<long>(cand.size());
    const auto index = [&](int level) { return std::lower_bound(cand.begin(), cand.end(), level) - cand.begin(); };
    // Levels to go from candidate i (no detections) by the detector's margin
    // there; 0 when it has none or is too far below to say how far.
    const auto margin = [&](long i) { return L.margin(cand[static_cast<size_t>(i)]); };
    const bool aiming = p.aim_logits_per_level > 0;
    const auto aim = [&](long i) -> long {
      const double m = margin(i);
      if (!aiming || !(m >= -p.aim_max_logits) || m >= 0) return 0;
      return std::max(1L, std::lround(-m / p.aim_logits_per_level));
    };
    // 1. Bracket: from the first guess up, until a level finds objects.
    // After a level without, the next probe is the nearer of the level the
    // margin aims at and the next guess above. Past the last guess, a
    // margin too far below to aim jumps its reach (aim_max_logits /
    // aim_logits_per_level levels, doubling); a detector without one
    // gallops (1, 2, 4, ... levels).
    long lo = -1, hi = index(plan.guesses.front()), gallop = 1;
    long far = aiming ? std::max(1L, std::lround(p.aim_max_logits / p.aim_logits_per_level)) : 0;
    size_t next_guess = 1;
    while (!found(static_cast<size_t>(hi))) {
      lo = hi;
      if (lo == n - 1) {
        FilterResult r = L.result(-1, levels);
        r.detector_runs = L.runs;
        r.guess_t_mm = L.t(plan.guesses.front());
        return r;
      }
      long step = aim(lo);
      while (next_guess < plan.guesses.size() && index(plan.guesses[next_guess]) <= lo) ++next_guess;
      if (next_guess < plan.guesses.size()) {
        const long g = index(plan.guesses[next_guess]) - lo;
        if (!step || g <= step) {
          step = g;
          ++next_guess;
        }
      }
      if (!step && aiming && !std::isnan(margin(lo))) {
        step = far;
        far *= 2;
      }
      if (!step) {
        step = gallop;
        gallop *= 2;
      }
      hi = std::min(n - 1, lo + step);
    }
    // 2. The first probe found objects: walk down 1, 1, 2, 4, ... levels
    // (the guess is most often right or one level late).
    if (lo < 0) {
      for (long step = 1, walked = 0;; step = walked++ ? 2 * step : 1) {
        if (hi - step < 0) {
          if (found(0)) hi = 0;
          else lo = 0;
          break;
        }
        if (!found(static_cast<size_t>(hi - step))) {
          lo = hi - step;
          break;
        }
        hi -= step;
      }
    }
    // 3. The first level with detections in (lo, hi]: aimed by the margin at
    // lo where it says something, else bisected.
    while (hi - lo > 1) {
      const long a = lo >= 0 ? aim(lo) : 0;
      const long mid = a ? std::min(hi - 1, lo + a) : lo + (hi - lo) / 2;
      (found(static_cast<size_t>(mid)) ? hi : lo) = mid;
    }
    FilterResult r = L.result(cand[static_cast<size_t>(hi)], levels);
    r.detector_runs = L.runs;
    r.guess_t_mm = L.t(plan.guesses.front());
    return r;
  }
  if (found(0)) return L.result(cand[0], levels);
  long lo = 0;  // last candidate known to give no detections
  while (lo + 1 < static_cast<long>(cand.size())) {
    long hi = lo + 1;
    while (hi + 1 < static_cast<long>(cand.size()) && L.t(cand[hi]) < L.t(cand[lo]) + p.coarse_mm) ++hi;
    if (!found(static_cast<size_t>(hi))) {
      lo = hi;
      continue;
    }
    return bisect(lo, hi);
  }
  return L.result(-1, levels);
}

}  // namespace binpick
