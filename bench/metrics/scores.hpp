#pragma once
// BOP scoring (bop_toolkit_lib/score.py, BOP 2019 thresholds): greedy
// one-to-one matching of estimates to ground truth by score, recall, and the
// average recalls AR_VSD, AR_MSSD, AR_MSPD and AR = their mean. Pure
// functions over precomputed errors (pose_error.hpp).
#include <vector>

namespace binpick::metrics {

struct BopThresholds {
  double vsd_delta_mm = 15;
  std::vector<double> vsd_taus_frac;     // x diameter: 0.05, 0.10, ..., 0.50
  std::vector<double> vsd_correct;       // VSD error below which a pose is correct: 0.05..0.5
  std::vector<double> mssd_correct_frac; // x diameter: 0.05..0.5
  std::vector<double> mspd_correct_px;   // 5..50 px x (image width / 640)
  static BopThresholds bop19(int image_width);
};

// The errors of one image: estimates x ground-truth instances. Pairs of
// different objects have no error (infinity).
struct ImageErrors {
  std::vector<double> est_score;
  std::vector<int> est_obj, gt_obj;
  std::vector<bool> gt_target;                        // BOP target: visib_fract >= 0.1
  std::vector<std::vector<std::vector<double>>> vsd;  // [tau][est][gt]
  std::vector<std::vector<double>> mssd, mspd;        // [est][gt], mm and px
  std::vector<double> gt_diameter_mm;
};

// Greedy matching (bop_toolkit match_poses): estimates in decreasing score,
// each takes the unmatched target of its object with the lowest error below
// `threshold`. Only the n best-scored estimates per object count, n = its
// targets in the image (BOP 2019's n_top = -1). Returns, per estimate, the
// matched ground-truth index or -1.
std::vector<int> greedy_match(const std::vector<double>& est_score, const std::vector<int>& est_obj,
                              const std::vector<int>& gt_obj, const std::vector<bool>& gt_target,
                              const std::vector<std::vector<double>>& err, double threshold);

struct ArScores {
  double ar_vsd = 0, ar_mssd = 0, ar_mspd = 0, ar = 0;
  int targets = 0, estimates = 0;
};

// Recall at each threshold averaged over thresholds (and taus for VSD),
// pooled over all targets of all images, as bop_toolkit does per dataset.
ArScores bop_ar(const std::vector<ImageErrors>& images, const BopThresholds& th);

// What bop_ar divides: the targets, the estimates, and each error's matched
// targets summed over its thresholds (and taus). Whole numbers that add up
// over images, so the AR of a benchmark run in shards is the AR of one run.
struct ArCounts {
  long long targets = 0, estimates = 0;
  long long vsd_matched = 0, mssd_matched = 0, mspd_matched = 0;
};
ArCounts bop_ar_counts(const std::vector<ImageErrors>& images, const BopThresholds& th);
// bop_ar from the counts (th gives the number of thresholds only).
ArScores bop_ar_from_counts(const ArCounts& counts, const BopThresholds& th);

}  // namespace binpick::metrics
