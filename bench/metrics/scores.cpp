#include "bench/metrics/scores.hpp"

#include <algorithm>
#include <limits>
#include <map>
#include <numeric>

namespace binpick::metrics {

BopThresholds BopThresholds::bop19(int image_width) {
  BopThresholds t;
  const double r = image_width / 640.0;
  for (int k = 1; k <= 10; ++k) {
    t.vsd_taus_frac.push_back(0.05 * k);
    t.vsd_correct.push_back(0.05 * k);
    t.mssd_correct_frac.push_back(0.05 * k);
    t.mspd_correct_px.push_back(5.0 * k * r);
  }
  return t;
}

std::vector<int> greedy_match(const std::vector<double>& est_score, const std::vector<int>& est_obj,
                              const std::vector<int>& gt_obj, const std::vector<bool>& gt_target,
                              const std::vector<std::vector<double>>& err, double threshold) {
  const size_t ne = est_score.size(), ng = gt_obj.size();
  std::vector<size_t> order(ne);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return est_score[a] > est_score[b]; });
  std::map<int, int> n_top;  // targets per object
  for (size_t g = 0; g < ng; ++g) n_top[gt_obj[g]] += gt_target[g];
  std::map<int, int> used;
  std::vector<int> match(ne, -1);
  std::vector<bool> taken(ng, false);
  for (const size_t e : order) {
    if (used[est_obj[e]]++ >= n_top[est_obj[e]]) continue;
    int best = -1;
    double best_err = threshold;
    for (size_t g = 0; g < ng; ++g) {
      if (!gt_target[g] || taken[g] || gt_obj[g] != est_obj[e]) continue;
      if (err[e][g] < best_err) best_err = err[e][g], best = static_cast<int>(g);
    }
    if (best >= 0) taken[best] = true, match[e] = best;
  }
  return match;
}

namespace {
// Matched targets over all images for one error and one threshold. For a
// threshold relative to the diameter, `scale_by_diameter` divides the error.
int matched(const ImageErrors& im, const std::vector<std::vector<double>>& err, double th, bool scale_by_diameter) {
  std::vector<std::vector<double>> e = err;
  if (scale_by_diameter)
    for (auto& row : e)
      for (size_t g = 0; g < row.size(); ++g) row[g] /= im.gt_diameter_mm[g];
  const auto m = greedy_match(im.est_score, im.est_obj, im.gt_obj, im.gt_target, e, th);
  return static_cast<int>(std::count_if(m.begin(), m.end(), [](int g) { return g >= 0; }));
}
}  // namespace

ArCounts bop_ar_counts(const std::vector<ImageErrors>& images, const BopThresholds& th) {
  ArCounts c;
  for (const auto& im : images) {
    c.targets += std::count(im.gt_target.begin(), im.gt_target.end(), true);
    c.estimates += static_cast<long long>(im.est_score.size());
  }
  for (size_t k = 0; k < th.vsd_taus_frac.size(); ++k)
    for (const double t : th.vsd_correct)
      for (const auto& im : images)
        if (!im.vsd.empty()) c.vsd_matched += matched(im, im.vsd[k], t, false);
  for (const double t : th.mssd_correct_frac)
    for (const auto& im : images) c.mssd_matched += matched(im, im.mssd, t, true);
  for (const double t : th.mspd_correct_px)
    for (const auto& im : images) c.mspd_matched += matched(im, im.mspd, t, false);
  return c;
}

ArScores bop_ar_from_counts(const ArCounts& c, const BopThresholds& th) {
  ArScores s;
  s.targets = static_cast<int>(c.targets);
  s.estimates = static_cast<int>(c.estimates);
  if (c.targets == 0) return s;
  const double n = static_cast<double>(c.targets);
  s.ar_vsd = static_cast<double>(c.vsd_matched) / (n * th.vsd_taus_frac.size() * th.vsd_correct.size());
  s.ar_mssd = static_cast<double>(c.mssd_matched) / (n * th.mssd_correct_frac.size());
  s.ar_mspd = static_cast<double>(c.mspd_matched) / (n * th.mspd_correct_px.size());
  s.ar = (s.ar_vsd + s.ar_mssd + s.ar_mspd) / 3;
  return s;
}

ArScores bop_ar(const std::vector<ImageErrors>& images, const BopThresholds& th) {
  return bop_ar_from_counts(bop_ar_counts(images, th), th);
}

}  // namespace binpick::metrics
