#pragma once
// `binpick eval`: BOP scores of a BOP results CSV against a BOP dataset, as
// bop_toolkit's eval_bop19 computes them (bench/metrics): AR_VSD, AR_MSSD,
// AR_MSPD, AR, plus the errors of each estimate against its best-matching
// ground truth.
//   OUT/scores.json   the ARs, targets, estimates, the same per object
//                     (per_object), the spread of the estimates' own errors
//                     (estimate_errors), and the estimator's average time
//                     per image (the time column)
//   OUT/errors.csv    per scored estimate: scene_id,im_id,obj_id,score,gt_index,te_mm,re_deg,adds_mm,mssd_mm,mspd_px
// Which ground truth is a target:
//   - with a BOP targets file (--targets, e.g. a BOP dataset's
//     test_targets_bop19.json: scene_id, im_id, obj_id, inst_count), as
//     bop_toolkit: the images it lists are scored, whether or not they have
//     estimates; in each, the inst_count most visible instances of each listed
//     object; estimates of other images are not scored;
//   - without one, the images that have
//     estimates, and in them every instance with visib_fract >= 0.1.
// Models come from --models, else DATASET/models_eval (BOP's models for
// evaluation) where it exists, else DATASET/models (obj_NNNNNN.ply +
// models_info.json with diameters and symmetries). Scenes come from
// DATASET/SPLIT/SSSSSS (--split; without it, the one split folder that holds
// the scene, or DATASET/SSSSSS, or DATASET itself as the scene). Written at
// the end; bad input writes nothing.
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "bench/metrics/scores.hpp"

namespace binpick {

struct EvalOptions {
  std::filesystem::path dataset;    // BOP dataset root (models/, train_pbr/ or a split folder)
  std::filesystem::path estimates;  // scene_id,im_id,obj_id,score,R,t,time
  std::filesystem::path out;
  std::string split;                // e.g. test, train_pbr; empty: the one split that holds each scene
  std::filesystem::path targets;    // BOP targets JSON; empty: the images with estimates
  std::filesystem::path models;     // empty: DATASET/models_eval, else DATASET/models
  // Where VSD's renders sample a pixel. bop_toolkit's OpenGL renderers
  // (vispy, the default of its eval_calc_errors.py) draw pixel i at x = i +
  // 0.5 of K's coordinates, so binpick renders there too and its AR equals
  // bop_toolkit's. true: at x = i, OpenCV's convention, in which binpick's
  // simulator renders its depth images (exact for binpick's own sets; AR_VSD
  // moved by 0.001-0.003 on them).
  bool vsd_integer_pixel_centres = false;
  // VSD's misalignment tolerance delta (mm). 0: bop_toolkit's choice, which
  // reads the dataset from the results file's BOP name
  // (METHOD_DATASET-SPLIT.csv): 5 mm for itodd, else 15 mm.
  double vsd_delta_mm = 0;
  // Regression gate (--min-ar): `binpick eval` exits 4, the scores written,
  // when AR is under it. Checked (0-1) before anything is read.
  std::optional<double> min_ar;
};

// The delta that EvalOptions::vsd_delta_mm = 0 picks for a results file.
double bop_toolkit_vsd_delta_mm(const std::filesystem::path& estimates);

// The errors of the estimates, each against its best-matching ground truth
// (least MSSD, same object): medians and 90th percentiles (nearest rank),
// and how many have MSSD <= 0.1 x diameter, the pose bound of binpick
// bench's TP (bench.mssd_max_frac). AR is a recall over every target; this
// says how good the poses an estimator did give are, as on a recording of
// a still bin scored frame by frame.
struct EstimateErrors {
  int matched = 0;                // estimates with a ground truth of their object nearby
  int within_tenth_diameter = 0;  // of them, MSSD <= 0.1 x diameter
  // NaN when no estimate matched
  double te_median_mm = 0, te_p90_mm = 0, re_median_deg = 0, re_p90_deg = 0, mssd_median_mm = 0, mssd_p90_mm = 0;
};

struct EvalResult {
  metrics::ArScores ar;
  EstimateErrors errors;
  // The mean over the estimates file's images of the time column (s), as
  // bop_toolkit's bop19_average_time_per_image; -1 where a row has no time
  // or a negative one. Rows of one image must agree within 1 ms.
  double average_time_per_image_s = -1;
  double vsd_delta_mm = 15;  // the one used
  // Per obj_id of the dataset's models: the same scores over that object's
  // targets and estimates alone (bop_toolkit's obj_recalls, averaged over
  // the thresholds as AR is); 0 for an object without targets, as there.
  std::map<int, metrics::ArScores> per_object;
  // What the user should know but that does not stop the scoring: a
  // declared symmetry that does not map its mesh onto itself (within 1 %
  // of the diameter). Also in scores.json ("warnings"), when there are any.
  std::vector<std::string> warnings;
};

// Throws binpick::Error naming the file (and line) for bad input.
EvalResult run_eval(const EvalOptions& options);

}  // namespace binpick
