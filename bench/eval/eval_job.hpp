#pragma once
// `binpick eval`: BOP scores of a BOP results CSV against a BOP dataset, as
// bop_toolkit's eval_bop19 computes them (bench/metrics): AR_VSD, AR_MSSD,
// AR_MSPD, AR over the targets with visib_fract >= 0.1, plus the errors of
// each estimate against its best-matching ground truth.
//   OUT/scores.json   the ARs, targets, estimates, per-scene counts
//   OUT/errors.csv    per estimate: scene_id,im_id,obj_id,score,gt_index,te_mm,re_deg,adds_mm,mssd_mm,mspd_px
// Models come from DATASET/models (obj_NNNNNN.ply + models_info.json with
// diameters and symmetries). Written at the end; bad input writes nothing.
#include <filesystem>

#include "bench/metrics/scores.hpp"

namespace binpick {

struct EvalOptions {
  std::filesystem::path dataset;    // BOP dataset root (models/, train_pbr/ or a split folder)
  std::filesystem::path estimates;  // scene_id,im_id,obj_id,score,R,t,time
  std::filesystem::path out;
};

// Throws binpick::Error naming the file (and line) for bad input.
metrics::ArScores run_eval(const EvalOptions& options);

}  // namespace binpick
