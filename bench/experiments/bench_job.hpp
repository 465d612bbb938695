#pragma once
// `binpick bench`: the paper's experiment (section 4.1) on simulated piles,
// scored against exact ground truth.
//
// Per config (one object type) and test (a new pile, seed mix(seed, test)):
//   1. render a frame;  2. run the pipeline;  3. pick one detection at
//   random (seeded) and score it;  4. remove the ground-truth object it
//   corresponds to and re-settle;  5. repeat until nothing is detected, the
//   bin is empty, or max_picks.
// With capture_frames N > 1 (binpick's extension), step 1 renders N frames
// of the unchanged bin with their own noise and the pipeline sees them fused
// per pixel (fuse_frames, pipeline/sources/temporal_fusion.hpp). With
// average_frames K > 1 (binpick's extension too), the pipeline also runs on
// K - 1 more frames of the unchanged bin, and the picked pose is the mean of
// its own and of the poses found for the same object in them (average_pose).
//
// TP, as the paper defines it: the model projected at the estimated pose
// matches the object's image (IoU of the projected visible silhouette with
// the true visible mask >= bench.mask_iou_min) with a symmetry-aware pose
// error within bench.mssd_max_frac x diameter (MSSD), AND the object is
// topmost. Which object the pick corresponds to:
//   the pose rule  the object with visible pixels in the box that the
//                  estimated pose matches by both thresholds (the nearest by
//                  MSSD): what a gripper sent to that pose takes. The plane
//                  stage keeps the nearest surface in the box, so a box on a
//                  covered ring often yields the pose of the ring lying on
//                  it. TP if that object is topmost, else not_topmost.
//   the box rule   otherwise: of the objects with at least half their
//                  visible mask inside the box, the one whose visible box
//                  it overlaps best (IoU); FP with the first reason that
//                  applies:
//   no_object    no object has half its visible mask inside the box
//   two_objects  a second object shows in the box with at least a quarter
//                of the pixels of the first, and the box is not the first's
//                (box IoU < 0.5)
//   not_topmost  the object is covered by another
//   no_pose      plane fit or registration failed
//   wrong_pose   mask IoU or MSSD out of bounds
// On every pick the corresponding object is removed, as in the paper (a
// person took it out by hand).
//
// Shards (--shard i/N) and their --merge give the same output as one run
// (bench_run.hpp).
// Output in OUT/ (per config NAME/ when several):
//   report.md        the command, Tables 2-3 in the paper's form beside the
//                    paper's numbers, recall, objects left, errors, BOP AR,
//                    times, 95 % bootstrap intervals, plots, overlays
//   per_pick.csv     one row per pick
//   summary.json     the numbers of report.md
//   precision.png, errors.png, overlays/*.png
// Written at the end, atomically per file; a failed run leaves nothing.
#include <cmath>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "bench/config/experiment.hpp"
#include "bench/experiments/pose_average.hpp"
#include "bench/metrics/pose_error.hpp"
#include "pipeline/pipeline.hpp"
#include "sim/scene/ground_truth.hpp"

namespace binpick {

// One scored pick (a row of per_pick.csv). Errors are NaN without a pose.
struct PickScore {
  int test = 0, pick = 0, detections = 0;
  double t_filter_mm = 0;
  int gt_id = -1;  // the object the pick corresponds to (removed from the pile), -1: none
  // What the box rule alone gives (see above): its object and its result
  // ("TP" or the FP reason); differs from gt_id / reason when the pose
  // landed on another object in the box.
  int box_gt_id = -1;
  std::string box_reason;
  bool topmost = false, pose_ok = false;
  double visib_fract = 0, box_iou = 0, mask_iou = 0;
  double te_mm = NAN, re_deg = NAN, axis_deg = NAN, adds_mm = NAN, mssd_mm = NAN, mspd_px = NAN;
  bool tp = false;
  std::string reason;  // FP reason (see above), empty for TP
  double frame_ms = 0;
  // The pipeline's verification of the picked pose (pipeline/verify).
  bool verified = false;
  std::string verify_reason;
  double occluded_frac = NAN, rim_occluded_frac = NAN, support_frac = NAN, behind_patch_frac = NAN, det_model_box_iou = NAN;
  double bounds_used = NAN, in_plane_spread_deg = NAN;
  // Ground truth of the object's surroundings, for the FP reasons' "why"
  // (level_contact_px below); -1 when the pick corresponds to no object.
  int level_contact_px = -1;
};

// Pixels of other objects' visible masks that lie within radius_px (a
// square window) of a pixel of object `id`'s visible mask whose exact depth
// is within level_mm of theirs: a neighbour's surface touching this
// object's outline in the image at its own height. There the depth shows
// no edge between the two faces (bench/experiments/NOTES.md, "Level neighbours"). From the
// noise-free ids (gt.instance_ids) and depth (SensorFrame::depth_exact_mm).
int level_contact_px(const scene::FrameGroundTruth& gt, const cv::Mat& depth_exact_mm, int id, int radius_px = 2,
                     double level_mm = 3.0);

// Scores one picked estimate against the frame's ground truth, as the pick loop does.
PickScore score_pick(const ObjectEstimate& estimate, const scene::FrameGroundTruth& gt, const Frame& frame,
                     const std::vector<ObjectModel>& models, const BenchSpec& bench);

// The estimates a pick is drawn from (at random): the verified ones when
// there are any (pipeline/verify); else those whose pose explains the
// detector's box with nothing in front of its interior (failed only the
// rim, support, behind, angle, bounds or "under" check); else all. Paper benchmark, seeds 1-4, one
// frame, TP without -> with the middle tier: circular 372 -> 382 of 397
// (picks where nothing verified: 9 / 23 -> 15 / 19 TP), hex 548 -> 547 of
// 598. Estimates whose `skip` is true are in no tier (BenchSpec::skip_failed_spots).
std::vector<size_t> pick_pool(const std::vector<ObjectEstimate>& objects, const std::vector<bool>& skip = {});

// Where a pick took nothing out of the bin (BenchSpec::skip_failed_spots):
// its pose's position in the camera frame, and half its model's diameter.
struct FailedSpot {
  Eigen::Vector3d p_cam = Eigen::Vector3d::Zero();
  double radius_mm = 0;
};
// Per estimate: whether a pose lies within a failed spot's radius of it.
std::vector<bool> at_failed_spots(const std::vector<ObjectEstimate>& objects, const std::vector<FailedSpot>& spots);

struct BenchOptions {
  std::vector<std::filesystem::path> configs;
  std::filesystem::path out;
  std::string detector;  // empty: each config's bench.detector
  int tests = 0;         // 0: each config's bench.tests
  // Piles of another seed than each config's (>= 0): held-out piles, for
  // parameters chosen on the configs' own piles.
  int64_t seed = -1;
  int capture_frames = 0;  // frames fused per pick; 0: each config's bench.capture_frames
  int average_frames = 1;  // frames whose poses of the picked object are averaged (1: the paper's one frame)
  double noise_scale = 1;  // x every noise effect of the sensor
  // A sensor profile instead of each config's (--sensor), e.g.
  // assets/sensors/kinect_v2_bilateral.yaml: the same piles under another sensor.
  std::filesystem::path sensor;
  PipelineParams pipeline;  // ablation switches; encode comes from the config
  int overlays = 4;         // TP and FP overlay PNGs each
  std::string command;      // written at the top of report.md
  bool progress = true;
  // Ablations and sweeps: "" or a comma list of variant names (see
  // bench_variants()), or "all". Writes OUT/sweep.md and OUT/sweep.png.
  std::string sweep;
  // Shard i of N (--shard i/N): only the piles t with t % N == i, written
  // to OUT/shard.json for --merge (bench_run.hpp) instead of a report.
  bool shard = false;
  int shard_index = 0, shard_count = 1;
  std::string rerun_command;  // with shard_count > 1: the command without --shard, --out and --resume
  // --resume, with --shard: a retried task of a cluster job. See bench_shard_done.
  bool resume = false;
  // --merge: the shard folders of one command; nothing else is needed
  // (configs and options come from the shards). Writes OUT as one run of
  // that command would.
  std::vector<std::filesystem::path> merge;
  // Regression gates (--min-precision, --min-recall in %, --min-ar 0-1);
  // unset: none. Checked against each config's totals once the report is
  // written (bench_gate_failures); refused with --shard, whose piles are a
  // part, and with --sweep, whose variants fall short by design.
  std::optional<double> min_precision, min_recall, min_ar;
  // Piles run side by side (--jobs), each through a pipeline of its own; 0:
  // one per core. Every output but the wall-clock times is the same
  // whatever it is. 1 (the default) keeps the times those of one pile on
  // the machine, as the paper's per-stage times are.
  int jobs = 1;
};

// One setting changed from the command's own (its --detector, noise scale,
// pipeline options and --capture-frames, or the configs' where it gives
// none), so `--sweep default` is the command without --sweep.
struct BenchVariant {
  std::string name;       // e.g. "no_filter"
  std::string detector;   // "" = the command's
  double noise_scale = 1;  // x the command's --noise-scale
  std::function<void(PipelineParams&)> change = [](PipelineParams&) {};
  int capture_frames = 0;  // frames fused per pick; 0 = the command's
  std::optional<bool> follow_floor;  // encode: follow_floor on / off; unset = each config's
  bool in_all = true;                // one of `--sweep all` (the paper's ablations)
};
// default, depth_only, ir_only, no_filter, no_plane, no_verify, geometric,
// oracle, noise_0, noise_0.5, noise_2, noise_4, capture_5 (these are `all`);
// follow_floor, fixed_area (the config's working area: follow_floor off).
std::vector<BenchVariant> bench_variants();

struct BenchTotals {
  std::string config;
  int picks = 0, tp = 0, fp = 0;
  double precision = 0, precision_lo = 0, precision_hi = 0;  // 95 % bootstrap
  double recall_topmost = 0;
  int left_in_bin = 0, objects = 0;
  double ar = 0;
};

// Throws binpick::Error for bad options or input; nothing is written then.
std::vector<BenchTotals> run_bench(const BenchOptions& options);

// One line per config whose precision, recall of topmost objects or BOP AR
// is under the options' gate (min_precision, min_recall, min_ar); empty
// when all pass.
std::vector<std::string> bench_gate_failures(const std::vector<BenchTotals>& totals, const BenchOptions& options);

// With --shard and --resume: true when OUT already holds this shard's
// shard.json (the task is done: run_bench need not run). Otherwise it
// removes what a write cut short left in OUT, so run_bench can run there.
// Throws binpick::Error when OUT holds another command's or shard's file,
// or without --shard.
bool bench_shard_done(const BenchOptions& options);

}  // namespace binpick
