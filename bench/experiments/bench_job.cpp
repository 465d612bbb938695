#include "bench/experiments/bench_job.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "bench/dataset/dataset_job.hpp"
#include "bench/experiments/bench_run.hpp"
#include "bench/experiments/oracle_detector.hpp"
#include "bench/experiments/run_job.hpp"
#include "bench/metrics/pose_error.hpp"
#include "bench/metrics/scores.hpp"
#include "bench/report/plot.hpp"
#include "pipeline/sources/temporal_fusion.hpp"
#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"
#include "pipeline/types/rng.hpp"

namespace binpick {
namespace fs = std::filesystem;

std::vector<size_t> pick_pool(const std::vector<ObjectEstimate>& objects, const std::vector<bool>& skip) {
  const auto open = [&](size_t j) { return j >= skip.size() || !skip[j]; };
  std::vector<size_t> pool;
  for (size_t j = 0; j < objects.size(); ++j)
    if (open(j) && objects[j].verify.checked && objects[j].verify.pass) pool.push_back(j);
  if (pool.empty())
    for (size_t j = 0; j < objects.size(); ++j) {
      const VerifyResult& v = objects[j].verify;
      if (open(j) && v.checked && v.reason != "box" && v.reason != "occluded") pool.push_back(j);
    }
  if (pool.empty())
    for (size_t j = 0; j < objects.size(); ++j)
      if (open(j)) pool.push_back(j);
  return pool;
}

std::vector<bool> at_failed_spots(const std::vector<ObjectEstimate>& objects, const std::vector<FailedSpot>& spots) {
  std::vector<bool> at(objects.size(), false);
  for (size_t j = 0; j < objects.size(); ++j)
    for (const FailedSpot& s : spots)
      at[j] = at[j] || (objects[j].reg.T_cam_obj.translation() - s.p_cam).norm() <= s.radius_mm;
  return at;
}

int level_contact_px(const scene::FrameGroundTruth& gt, const cv::Mat& depth_exact_mm, int id, int radius_px,
                     double level_mm) {
  const cv::Mat& ids = gt.instance_ids;
  if (ids.empty() || ids.size() != depth_exact_mm.size())
    throw make_error("level_contact_px", "ids and exact depth differ in size or are empty",
                     "Pass the RenderedFrame's gt.instance_ids and sensor.depth_exact_mm");
  const auto it = std::find_if(gt.objects.begin(), gt.objects.end(), [&](const auto& o) { return o.id == id; });
  if (it == gt.objects.end() || it->px_count_visib == 0) return 0;
  const cv::Rect image(0, 0, ids.cols, ids.rows);
  const cv::Rect& b = it->bbox_visib;
  const cv::Rect around = cv::Rect(b.x - radius_px, b.y - radius_px, b.width + 2 * radius_px, b.height + 2 * radius_px) & image;
  int n = 0;
  for (int v = around.y; v < around.y + around.height; ++v)
    for (int u = around.x; u < around.x + around.width; ++u) {
      const int other = ids.at<int>(v, u);
      if (other < 0 || other == id) continue;  // the bin, no hit, or the object itself
      const float z = depth_exact_mm.at<float>(v, u);
      bool level = false;
      for (int dv = -radius_px; dv <= radius_px && !level; ++dv)
        for (int du = -radius_px; du <= radius_px && !level; ++du) {
          const cv::Point q(u + du, v + dv);
          level = image.contains(q) && ids.at<int>(q) == id && std::abs(depth_exact_mm.at<float>(q) - z) <= level_mm;
        }
      n += level;
    }
  return n;
}

using json = nlohmann::ordered_json;

namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
// A level neighbour along the outline, for the report: about one hex side's
// length (14 px at 0.7 m) times the 2 px band. Held-out seeds 9-12, hex:
// wrong poses 18 of 216 picks at or above it, 5 of 382 below.
constexpr int kLevelContactPx = 20;

using Pick = PickScore;

metrics::DepthImage to_depth_image(const cv::Mat& depth_mm) {
  metrics::DepthImage d{depth_mm.cols, depth_mm.rows, std::vector<float>(depth_mm.total())};
  for (int v = 0; v < depth_mm.rows; ++v)
    for (int u = 0; u < depth_mm.cols; ++u) d.z[size_t(v) * depth_mm.cols + u] = depth_mm.at<float>(v, u);
  d.u0 = d.v0 = 0, d.u1 = d.width - 1, d.v1 = d.height - 1;
  return d;
}

// IoU of the model's projected silhouette at T_cam_obj, where it is not
// hidden behind the observed depth (15 mm, BOP's delta), with the true visible mask.
double projected_mask_iou(const ObjectModel& m, const Isometry3& T_cam_obj, const Frame& f, const cv::Mat& mask_visib) {
  const metrics::DepthImage est = metrics::render_depth(
      m.mesh, T_cam_obj.linear(), T_cam_obj.translation(),
      [&f](const Eigen::Vector3d& p) { return f.camera.project(p); }, f.camera.width, f.camera.height);
  int inter = 0, uni = 0;
  const cv::Rect b = cv::boundingRect(mask_visib);
  const int u0 = std::min(b.x, est.u0), v0 = std::min(b.y, est.v0);
  const int u1 = std::max(b.x + b.width - 1, est.u1), v1 = std::max(b.y + b.height - 1, est.v1);
  for (int v = std::max(0, v0); v <= std::min(f.camera.height - 1, v1); ++v)
    for (int u = std::max(0, u0); u <= std::min(f.camera.width - 1, u1); ++u) {
      const float z = est.at(u, v), zo = f.depth_mm.at<float>(v, u);
      const bool e = z > 0 && (zo <= 0 || z <= zo + 15);
      const bool g = mask_visib.at<uchar>(v, u) != 0;
      inter += e && g;
      uni += e || g;
    }
  return uni ? double(inter) / uni : 0;
}

// The errors of one frame's estimates against its BOP targets.
metrics::ImageErrors image_errors(const PipelineResult& r, const scene::FrameGroundTruth& gt, const Frame& f,
                                  const std::vector<ObjectModel>& models,
                                  const std::vector<std::vector<metrics::SymTransform>>& syms,
                                  const metrics::BopThresholds& th) {
  metrics::ImageErrors im;
  const Eigen::Matrix3d K = f.camera.K();
  const metrics::DepthImage test = to_depth_image(f.depth_mm);
  // Renders through the real (distorted) camera, so that they line up with
  // the test depth; MSPD uses K, as bop_toolkit.
  const metrics::Projector cam = [&f](const Eigen::Vector3d& p) { return f.camera.project(p); };
  std::vector<metrics::DepthImage> gt_render;
  for (const auto& g : gt.objects) {
    im.gt_obj.push_back(g.model_index + 1);
    im.gt_target.push_back(g.visib_fract >= 0.1);
    im.gt_diameter_mm.push_back(models[g.model_index].diameter_mm);
    gt_render.push_back(g.visib_fract >= 0.1 ? metrics::render_depth(models[g.model_index].mesh, g.T_cam_obj.linear(),
                                                                      g.T_cam_obj.translation(), cam, f.camera.width,
                                                                      f.camera.height)
                                             : metrics::DepthImage{});
  }
  const size_t ng = gt.objects.size(), nt = th.vsd_taus_frac.size();
  im.vsd.assign(nt, {});
  for (const ObjectEstimate& e : r.objects) {
    if (!e.ok) continue;
    const int c = e.detection.class_id;
    const ObjectModel& m = models[c];
    const Eigen::Matrix3d R = e.reg.T_cam_obj.linear();
    const Eigen::Vector3d t = e.reg.T_cam_obj.translation();
    im.est_score.push_back(e.detection.score);
    im.est_obj.push_back(c + 1);
    const metrics::DepthImage est = metrics::render_depth(m.mesh, R, t, cam, f.camera.width, f.camera.height);
    std::vector<double> mssd(ng, INFINITY), mspd(ng, INFINITY);
    std::vector<std::vector<double>> vsd(nt, std::vector<double>(ng, 1.0));
    std::vector<double> taus;
    for (const double k : th.vsd_taus_frac) taus.push_back(k * m.diameter_mm);
    const metrics::Points pts = metrics::model_points(m.mesh);
    for (size_t g = 0; g < ng; ++g) {
      const auto& o = gt.objects[g];
      if (!im.gt_target[g] || o.model_index != c) continue;
      const Eigen::Matrix3d Rg = o.T_cam_obj.linear();
      const Eigen::Vector3d tg = o.T_cam_obj.translation();
      // MSSD >= |t - t_gt| for a model centred at its origin: far pairs
      // match at no threshold (<= 0.5 d), so skip their costly errors.
      if ((t - tg).norm() > m.diameter_mm) continue;
      mssd[g] = metrics::mssd(R, t, Rg, tg, pts, syms[c]);
      mspd[g] = metrics::mspd(R, t, Rg, tg, K, pts, syms[c]);
      const auto v = metrics::vsd(est, gt_render[g], test, K, th.vsd_delta_mm, taus);
      for (size_t k = 0; k < nt; ++k) vsd[k][g] = v[k];
    }
    im.mssd.push_back(mssd);
    im.mspd.push_back(mspd);
    for (size_t k = 0; k < nt; ++k) im.vsd[k].push_back(vsd[k]);
  }
  return im;
}

// The errors of a pick's estimated pose against one object's true pose.
void pose_errors(const ObjectEstimate& e, const scene::ObjectGroundTruth& o, const Frame& f, const ObjectModel& m,
                 const std::vector<metrics::SymTransform>& S, Pick& p) {
  const Eigen::Matrix3d R = e.reg.T_cam_obj.linear(), Rg = o.T_cam_obj.linear();
  const Eigen::Vector3d t = e.reg.T_cam_obj.translation(), tg = o.T_cam_obj.translation();
  const metrics::Points pts = metrics::model_points(m.mesh);
  p.te_mm = metrics::te_sym(R, t, Rg, tg, S);
  p.re_deg = metrics::re_sym(R, Rg, S) * 180 / M_PI;
  // The tilt part of the error: the angle between the rings' axes (z), up to the flip.
  p.axis_deg = std::acos(std::min(1.0, std::abs(R.col(2).dot(Rg.col(2))))) * 180 / M_PI;
  p.adds_mm = metrics::adds(R, t, Rg, tg, pts);
  p.mssd_mm = metrics::mssd(R, t, Rg, tg, pts, S);
  p.mspd_px = metrics::mspd(R, t, Rg, tg, f.camera.K(), pts, S);
  p.mask_iou = projected_mask_iou(m, e.reg.T_cam_obj, f, o.mask_visib);
}

// Scores the picked detection against the ground truth (see the header).
Pick score_pick_with(const ObjectEstimate& e, const scene::FrameGroundTruth& gt, const Frame& f,
                const std::vector<ObjectModel>& models, const std::vector<std::vector<metrics::SymTransform>>& syms,
                const BenchSpec& bs) {
  Pick p;
  p.pose_ok = e.ok;
  const cv::Rect& box = e.detection.box;
  std::vector<std::pair<int, size_t>> inside;  // visible pixels in the box, object index
  for (size_t g = 0; g < gt.objects.size(); ++g) {
    const auto& o = gt.objects[g];
    if (o.px_count_visib == 0) continue;
    const int n = cv::countNonZero(o.mask_visib(box & cv::Rect(0, 0, f.camera.width, f.camera.height)));
    if (n > 0) inside.emplace_back(n, g);
  }
  std::sort(inside.begin(), inside.end(), std::greater<>());
  const auto pose_right = [&](const Pick& q, const scene::ObjectGroundTruth& o) {
    return e.ok && q.mask_iou >= bs.mask_iou_min && q.mssd_mm <= bs.mssd_max_frac * models[o.model_index].diameter_mm;
  };

  // The box rule: of the objects with at least half their visible mask in
  // the box, the best box IoU.
  int chosen = -1;
  double chosen_iou = -1;
  for (size_t k = 0; k < inside.size(); ++k) {
    const auto& c = gt.objects[inside[k].second];
    const double iou = box_iou(box, c.bbox_visib);
    if (inside[k].first >= 0.5 * c.px_count_visib && iou > chosen_iou) chosen = int(k), chosen_iou = iou;
  }
  Pick by_box = p;
  if (chosen < 0) {
    by_box.reason = "no_object";
    if (!inside.empty()) by_box.gt_id = gt.objects[inside[0].second].id;  // removed all the same
  } else {
    std::vector<std::pair<int, size_t>> in = inside;
    std::swap(in[0], in[chosen]);
    if (in.size() > 2) std::sort(in.begin() + 1, in.end(), std::greater<>());
    const auto& o = gt.objects[in[0].second];
    by_box.gt_id = o.id;
    by_box.topmost = o.topmost;
    by_box.visib_fract = o.visib_fract;
    by_box.box_iou = box_iou(box, o.bbox_visib);
    const bool two = in.size() > 1 && in[1].first >= 0.25 * in[0].first &&
                     in[1].first >= 0.5 * gt.objects[in[1].second].px_count_visib && by_box.box_iou < 0.5;
    if (e.ok) pose_errors(e, o, f, models[o.model_index], syms[o.model_index], by_box);
    if (two) by_box.reason = "two_objects";
    else if (!o.topmost) by_box.reason = "not_topmost";
    else if (!e.ok) by_box.reason = "no_pose";
    else if (!pose_right(by_box, o)) by_box.reason = "wrong_pose";
  }
  by_box.tp = by_box.reason.empty();
  by_box.box_gt_id = by_box.gt_id;
  by_box.box_reason = by_box.tp ? "TP" : by_box.reason;

  // The pose rule: the object in the box that the estimated pose matches
  // (the paper's first TP condition; the one a gripper sent to that pose
  // takes), when there is one. Pose errors pick the nearest by MSSD.
  if (e.ok) {
    Pick best;
    const scene::ObjectGroundTruth* match = nullptr;
    for (const auto& [n, g] : inside) {
      const auto& o = gt.objects[g];
      const ObjectModel& m = models[o.model_index];
      if (o.model_index != e.detection.class_id ||
          (e.reg.T_cam_obj.translation() - o.T_cam_obj.translation()).norm() > m.diameter_mm)
        continue;
      Pick q = p;
      pose_errors(e, o, f, m, syms[o.model_index], q);
      if (pose_right(q, o) && (!match || q.mssd_mm < best.mssd_mm)) best = q, match = &o;
    }
    if (match) {
      best.gt_id = match->id;
      best.topmost = match->topmost;
      best.visib_fract = match->visib_fract;
      best.box_iou = box_iou(box, match->bbox_visib);
      best.reason = match->topmost ? "" : "not_topmost";
      best.tp = best.reason.empty();
      best.box_gt_id = by_box.box_gt_id;
      best.box_reason = by_box.box_reason;
      return best;
    }
  }
  return by_box;
}

ConfigRun run_config(const fs::path& config, const BenchOptions& o, const std::string& detector_override,
                     double noise_scale, const PipelineParams& pipeline_params, int capture_override, int overlays,
                     std::optional<bool> follow_floor) {
  ExperimentSpec spec = load_experiment(config, o.sensor);
  if (o.seed >= 0) spec.seed = static_cast<uint64_t>(o.seed);
  spec.sensor.scale_noise(noise_scale);
  const ExperimentModels models = load_models(spec);
  const int tests = o.tests > 0 ? o.tests : spec.bench.tests;
  const int capture_frames = capture_override > 0 ? capture_override : spec.bench.capture_frames;
  PipelineParams pp = pipeline_params_for(spec, pipeline_params);
  if (follow_floor) pp.floor.follow = *follow_floor;  // a --sweep variant's, over the config's
  // Fused frames keep one frame's delta (3 mm): 0.3 x the ring's height
  // (PipelineParams::delta_height_frac; 1.5 mm for the hex ring) lost hex TP
  // (bench/experiments/NOTES.md, "Fused captures").
  ConfigRun run;
  run.name = spec.name;
  run.seed = spec.seed;
  run.capture_frames = capture_frames;
  run.average_frames = std::max(1, o.average_frames);
  run.detector = detector_override.empty() ? spec.bench.detector : detector_override;
  run.follows_floor = pp.floor.follow;
  run.skips_failed_spots = spec.bench.skip_failed_spots;
  OracleDetector* oracle = nullptr;
  const auto detector = make_detector(run.detector, models, pp.encode, true, &oracle);
  if (const std::string w = detector_area_mismatch(*detector, run.detector, spec); !w.empty()) warn_once(w);
  for (const ObjectModel& m : models.models)
    for (const std::string& w : {part_too_small(m, spec), plane_delta_near_height(m, pp)})
      if (!w.empty()) warn_once(w);
  std::vector<std::vector<metrics::SymTransform>> syms;
  for (const auto& m : models.models) syms.push_back(metrics::symmetry_transforms(m.symmetries));
  const metrics::BopThresholds th = metrics::BopThresholds::bop19(spec.sensor.camera.width);
  const sensor::ToFSensor sensor(spec.sensor);
  scene::check_camera_sees_bin(spec.sensor.camera, experiment_T_world_cam(spec), spec.bin);
  check_looks_see_bin(spec, models.models.size(), tests);
  // The piles of this run (of this shard's, with --shard).
  std::vector<int> piles_here;
  for (int test = 0; test < tests; ++test)
    if (!o.shard || test % o.shard_count == o.shard_index) piles_here.push_back(test);
  // Piles side by side (--jobs), each through a pipeline of its own: the
  // YOLO detector's network runs one frame at a time, and the oracle holds
  // its frame's truth. A pile's picks depend on its own seed only, so the
  // piles come out as one at a time gives them, and are merged in order.
  const int jobs = std::clamp(o.jobs > 0 ? o.jobs : tbb::this_task_arena::max_concurrency(), 1,
                              std::max(1, static_cast<int>(piles_here.size())));
  struct Worker {
    OracleDetector* oracle = nullptr;
    std::unique_ptr<Pipeline> pipe;
  };
  std::vector<Worker> workers(static_cast<size_t>(jobs));
  workers[0].oracle = oracle;
  workers[0].pipe = std::make_unique<Pipeline>(models.models, detector, pp);
  for (size_t i = 1; i < workers.size(); ++i)
    workers[i].pipe = std::make_unique<Pipeline>(
        models.models, make_detector(run.detector, models, pp.encode, true, &workers[i].oracle), pp);
  struct PileRun {
    TestResult tr;
    std::vector<metrics::ImageErrors> bop_images;  // every frame's
    std::vector<Overlay> overlays;                 // this pile's first TP and FP ones, in pick order
    StageTimes time_ms;
    int frames = 0, detector_runs = 0;
    long averaged_poses = 0;
    PartsOnASide sides;
  };
  std::vector<PileRun> pile_runs(piles_here.size());
  const auto run_pile = [&](size_t i, const Worker& w) {
    const int test = piles_here[i];
    PileRun& out = pile_runs[i];
    int tp_overlays = 0, fp_overlays = 0;  // this pile's; the first of all piles are kept below
    const uint64_t seed = mix_seed(spec.seed, static_cast<uint64_t>(test));
    physics::Pile pile(spec.bin, spec.physics, models.models);
    pile.drop(models.drop_order, seed);
    const SceneLook look = scene_look(spec, models.models.size(), seed);  // randomize: the pile's cell
    LookedWorld looked(pile, sensor, look);
    scene::SimWorld& world = looked.world();
    out.sides.count(pile, look.T_world_cam);
    TestResult tr;
    tr.test = test;
    tr.objects = static_cast<int>(pile.objects().size());
    const int max_picks = spec.bench.max_picks > 0 ? spec.bench.max_picks : 2 * tr.objects;
    std::vector<FailedSpot> failed_spots;  // camera frame: the camera stays put through a test
    for (int k = 0;; ++k) {
      const auto in_bin = [&] {
        int n = 0;
        for (const auto& s : pile.objects()) n += s.in_bin;
        return n;
      };
      if (in_bin() == 0) {
        tr.stop = "bin empty";
        break;
      }
      if (k >= max_picks) {
        tr.stop = "max_picks";
        break;
      }
      const uint64_t frame_seed = mix_seed(seed, static_cast<uint64_t>(k) + 1);
      const scene::RenderedFrame fr = world.render(frame_seed);
      // More frames of the unchanged bin, each with its own noise, fused.
      std::vector<Frame> captured = {fr.sensor.frame};
      for (int j = 1; j < capture_frames; ++j)
        captured.push_back(world.render(mix_seed(frame_seed, static_cast<uint64_t>(j))).sensor.frame);
      Frame f = fuse_frames(captured);
      if (w.oracle) w.oracle->set_ground_truth(&fr.gt);
      bool pickable = false;
      for (const auto& s : pile.objects())
        for (const auto& g : fr.gt.objects) pickable |= g.id == s.id && s.in_bin && g.topmost;
      tr.pickable_frames += pickable;
      const auto t0 = std::chrono::steady_clock::now();
      const PipelineResult r = w.pipe->process(f);
      const double frame_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      const auto note_floor = [&](const PipelineResult& x) {
        if (!run.follows_floor) return;
        if (x.floor.measured) tr.floor_shift_mm.push_back(x.floor.shift_mm);
        else ++tr.floor_unmeasured;
      };
      note_floor(r);
      ++out.frames;
      out.detector_runs += r.filter.detector_runs + r.deeper_runs + r.relook_runs;
      for (double StageTimes::*m : {&StageTimes::encode, &StageTimes::filter_detect, &StageTimes::back_project,
                                    &StageTimes::plane, &StageTimes::reg, &StageTimes::verify, &StageTimes::total})
        out.time_ms.*m += r.times.*m;
      out.bop_images.push_back(image_errors(r, fr.gt, f, models.models, syms, th));
      if (r.objects.empty()) {
        tr.stop = "nothing detected";
        break;
      }
      // One detected object at random (seeded), from pick_pool, away from
      // the spots where a pick took nothing (BenchSpec::skip_failed_spots).
      const std::vector<bool> at_failed = at_failed_spots(r.objects, failed_spots);
      tr.skipped_estimates += static_cast<int>(std::count(at_failed.begin(), at_failed.end(), true));
      const std::vector<size_t> pool = pick_pool(r.objects, at_failed);
      if (pool.empty()) {
        tr.stop = "only failed spots";
        break;
      }
      Rng rng(mix_seed(seed, 200000 + static_cast<uint64_t>(k)));
      const size_t chosen = pool[std::min(pool.size() - 1, static_cast<size_t>(rng.uniform() * pool.size()))];
      ObjectEstimate picked = r.objects[chosen];
      double more_ms = 0;
      if (run.average_frames > 1) {
        // More frames of the unchanged bin (each fused from capture_frames
        // renders), each through the whole pipeline; the picked pose is
        // averaged with the same object's poses there.
        std::vector<PipelineResult> more;
        for (int j = 1; j < run.average_frames; ++j) {
          std::vector<Frame> frames;
          for (int i = 0; i < capture_frames; ++i)
            frames.push_back(world.render(mix_seed(frame_seed, 1000 * static_cast<uint64_t>(j) + i)).sensor.frame);
          const auto t1 = std::chrono::steady_clock::now();
          more.push_back(w.pipe->process(fuse_frames(frames)));
          more_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t1).count();
          const PipelineResult& m = more.back();
          note_floor(m);
          ++out.frames;
          out.detector_runs += m.filter.detector_runs + m.deeper_runs + m.relook_runs;
          for (double StageTimes::*t : {&StageTimes::encode, &StageTimes::filter_detect, &StageTimes::back_project,
                                        &StageTimes::plane, &StageTimes::reg, &StageTimes::verify, &StageTimes::total})
            out.time_ms.*t += m.times.*t;
        }
        int used = 1;
        picked = average_pose(picked, more, syms[static_cast<size_t>(picked.detection.class_id)], 4, &used);
        out.averaged_poses += used;
      }
      Pick p = score_pick_with(picked, fr.gt, f, models.models, syms, spec.bench);
      p.verified = r.objects[chosen].verify.checked && r.objects[chosen].verify.pass;
      p.verify_reason = r.objects[chosen].verify.reason;
      p.occluded_frac = r.objects[chosen].verify.occluded_frac;
      p.rim_occluded_frac = r.objects[chosen].verify.rim_occluded_frac;
      p.support_frac = r.objects[chosen].verify.support_frac;
      p.behind_patch_frac = r.objects[chosen].verify.behind_patch_frac;
      p.bounds_used = r.objects[chosen].verify.bounds_used;
      p.det_model_box_iou = r.objects[chosen].verify.box_iou;
      p.in_plane_spread_deg = r.objects[chosen].reg.in_plane_spread_deg;
      if (p.gt_id >= 0) p.level_contact_px = level_contact_px(fr.gt, fr.sensor.depth_exact_mm, p.gt_id);
      p.test = test + 1;
      p.pick = k + 1;
      p.detections = static_cast<int>(r.objects.size());
      p.t_filter_mm = r.filter.t_mm;
      p.frame_ms = frame_ms + more_ms;
      tr.picks.push_back(p);
      if ((p.tp ? tp_overlays : fp_overlays) < overlays) {
        PipelineResult one = r;
        one.objects = {picked};
        char name[96];
        std::snprintf(name, sizeof(name), "overlays/%s_test%d_pick%02d_%s.png", spec.name.c_str(), test + 1, k + 1,
                      p.tp ? "TP" : ("FP_" + p.reason).c_str());
        out.overlays.push_back({name, test + 1, k + 1, p.tp, pipeline_overlay(f, r.encoded, one, models.models)});
        ++(p.tp ? tp_overlays : fp_overlays);
      }
      if (p.gt_id >= 0) pile.remove(p.gt_id);
      else if (spec.bench.skip_failed_spots && picked.ok)  // a pick without a pose marks no spot
        failed_spots.push_back(
            {picked.reg.T_cam_obj.translation(), models.models[static_cast<size_t>(picked.detection.class_id)].diameter_mm / 2});
      tr.failed_spots = static_cast<int>(failed_spots.size());
      if (o.progress)
        std::fprintf(stderr, "bench %s: test %d/%d, pick %d, %s\n", spec.name.c_str(), test + 1, tests, k + 1,
                     p.tp ? "TP" : ("FP " + p.reason).c_str());
    }
    for (const auto& s : pile.objects()) tr.left_in_bin += s.in_bin;
    out.tr = std::move(tr);
  };
  if (jobs == 1) {
    for (size_t i = 0; i < piles_here.size(); ++i) run_pile(i, workers[0]);
  } else {
    // Each pile isolated: a thread waiting inside one pile's parallel work
    // takes no other pile's, so no two piles in flight share a worker.
    tbb::task_arena arena(jobs);
    arena.execute([&] {
      tbb::parallel_for(
          size_t(0), piles_here.size(),
          [&](size_t i) {
            tbb::this_task_arena::isolate(
                [&] { run_pile(i, workers[static_cast<size_t>(tbb::this_task_arena::current_thread_index())]); });
          },
          tbb::simple_partitioner());
    });
  }
  run.jobs = jobs;
  if (const RandomizeSpec& r = spec.randomize; r.any()) {
    char b[320];
    std::snprintf(b, sizeof(b),
                  "camera moved by up to (%g, %g, %g) mm and turned by up to %g deg (tilt) and %g deg (roll), "
                  "albedos x 1 +- %g (objects) and %g (bin), noise x %g-%g",
                  r.camera_offset_mm.x(), r.camera_offset_mm.y(), r.camera_offset_mm.z(), r.camera_tilt_deg,
                  r.camera_roll_deg, r.object_albedo_frac, r.bin_albedo_frac, r.noise_scale_min, r.noise_scale_max);
    run.randomized = b;
  }
  int tp_overlays = 0, fp_overlays = 0;
  std::vector<metrics::ImageErrors> bop_images;  // every frame's
  PartsOnASide sides;
  for (PileRun& pr : pile_runs) {
    run.tests.push_back(std::move(pr.tr));
    bop_images.insert(bop_images.end(), pr.bop_images.begin(), pr.bop_images.end());
    for (Overlay& ov : pr.overlays) {
      int& shown = ov.tp ? tp_overlays : fp_overlays;
      if (shown < overlays) run.overlays.push_back(std::move(ov)), ++shown;
    }
    for (double StageTimes::*m : {&StageTimes::encode, &StageTimes::filter_detect, &StageTimes::back_project,
                                  &StageTimes::plane, &StageTimes::reg, &StageTimes::verify, &StageTimes::total})
      run.time_ms.*m += pr.time_ms.*m;
    run.frames += pr.frames;
    run.detector_runs += pr.detector_runs;
    run.averaged_poses += pr.averaged_poses;
    for (size_t m = 0; m < pr.sides.dropped.size(); ++m) {
      if (sides.dropped.size() <= m) sides.dropped.resize(m + 1, 0), sides.on_a_side.resize(m + 1, 0);
      sides.dropped[m] += pr.sides.dropped[m];
      sides.on_a_side[m] += pr.sides.on_a_side[m];
    }
  }
  for (const std::string& w : sides.warnings(models.models)) warn_once(w);
  run.ar_counts = metrics::bop_ar_counts(bop_images, th);
  run.ar = metrics::bop_ar_from_counts(run.ar_counts, th);
  return run;
}

// Precision of the pooled picks with a 95 % percentile bootstrap interval (seeded).
void precision_ci(const std::vector<const Pick*>& picks, double& lo, double& hi) {
  lo = hi = 0;
  if (picks.empty()) return;
  Rng rng(0xB007);
  std::vector<double> ps;
  for (int b = 0; b < 2000; ++b) {
    int tp = 0;
    for (size_t i = 0; i < picks.size(); ++i)
      tp += picks[std::min(picks.size() - 1, static_cast<size_t>(rng.uniform() * picks.size()))]->tp;
    ps.push_back(100.0 * tp / picks.size());
  }
  std::sort(ps.begin(), ps.end());
  lo = ps[50];
  hi = ps[1949];
}

std::string f1(double v) {
  if (std::isnan(v)) return "-";
  char b[32];
  std::snprintf(b, sizeof(b), "%.1f", v);
  return b;
}
std::string f3(double v) {
  if (std::isnan(v)) return "";
  char b[32];
  std::snprintf(b, sizeof(b), "%.3f", v);
  return b;
}

double quantile(std::vector<double> v, double q) {
  v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return std::isnan(x); }), v.end());
  if (v.empty()) return kNan;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5))];
}

// The paper's Tables 2 and 3 (TEST 1-5, TOTAL, TP, FP, Precision %).
const std::map<std::string, std::vector<std::array<int, 3>>> kPaper = {
    {"hex_ring", {{30, 25, 5}, {30, 26, 4}, {30, 26, 4}, {30, 26, 4}, {30, 25, 5}}},
    {"circular_ring", {{20, 17, 3}, {20, 18, 2}, {20, 17, 3}, {20, 17, 3}, {20, 17, 3}}}};

struct Written {
  BenchTotals totals;
  json summary;
  std::string report, csv;
  std::vector<std::pair<std::string, std::vector<unsigned char>>> pngs;
};

// BenchSpec::skip_failed_spots over the run's tests: the failed spots and the
// estimates skipped there.
std::pair<int, int> failed_spot_totals(const ConfigRun& run) {
  std::pair<int, int> n{0, 0};
  for (const TestResult& t : run.tests) n.first += t.failed_spots, n.second += t.skipped_estimates;
  return n;
}

struct FloorStats {
  double median = 0, min = 0, max = 0;
  int frames = 0, unmeasured = 0;
};

FloorStats floor_stats(const ConfigRun& run) {
  FloorStats f;
  std::vector<double> all;
  for (const TestResult& t : run.tests) {
    all.insert(all.end(), t.floor_shift_mm.begin(), t.floor_shift_mm.end());
    f.unmeasured += t.floor_unmeasured;
  }
  f.frames = static_cast<int>(all.size());
  if (all.empty()) return f;
  std::sort(all.begin(), all.end());
  f.median = all[all.size() / 2], f.min = all.front(), f.max = all.back();
  return f;
}

std::string floor_line(const ConfigRun& run) {
  const FloorStats f = floor_stats(run);
  char b[200];
  std::snprintf(b, sizeof(b), "median %+g mm (%+g to %+g) over %d frames; %d frames with too little floor in view kept the config's",
                f.median, f.min, f.max, f.frames, f.unmeasured);
  return b;
}

Written summarise(const ConfigRun& run, const std::string& class_name) {
  Written w;
  BenchTotals& t = w.totals;
  t.config = run.name;
  std::vector<const Pick*> all;
  std::map<std::string, int> reasons;
  int pickable = 0;
  for (const auto& tr : run.tests) {
    for (const auto& p : tr.picks) {
      all.push_back(&p);
      t.tp += p.tp;
      if (!p.tp) ++reasons[p.reason];
    }
    pickable += tr.pickable_frames;
    t.left_in_bin += tr.left_in_bin;
    t.objects += tr.objects;
  }
  t.picks = static_cast<int>(all.size());
  t.fp = t.picks - t.tp;
  t.precision = t.picks ? 100.0 * t.tp / t.picks : 0;
  precision_ci(all, t.precision_lo, t.precision_hi);
  t.recall_topmost = pickable ? 100.0 * t.tp / pickable : 0;
  t.ar = run.ar.ar;

  std::ostringstream csv;
  csv << "config,test,pick,detections,t_filter_mm,gt_id,topmost,visib_fract,box_iou,pose_ok,mask_iou,te_mm,re_deg,"
         "adds_mm,mssd_mm,mspd_px,result,reason,verified,verify_reason,occluded_frac,rim_occluded_frac,support_frac,behind_patch_frac,det_model_box_iou,axis_deg,in_plane_spread_deg,box_gt_id,box_result,level_contact_px,bounds_used\n";
  for (const Pick* p : all)
    csv << run.name << "," << p->test << "," << p->pick << "," << p->detections << "," << f3(p->t_filter_mm) << ","
        << p->gt_id << "," << p->topmost << "," << f3(p->visib_fract) << "," << f3(p->box_iou) << "," << p->pose_ok
        << "," << f3(p->mask_iou) << "," << f3(p->te_mm) << "," << f3(p->re_deg) << "," << f3(p->adds_mm) << ","
        << f3(p->mssd_mm) << "," << f3(p->mspd_px) << "," << (p->tp ? "TP" : "FP") << "," << p->reason << ","
        << p->verified << "," << p->verify_reason << "," << f3(p->occluded_frac) << "," << f3(p->rim_occluded_frac)
        << "," << f3(p->support_frac) << "," << f3(p->behind_patch_frac) << ","
        << f3(p->det_model_box_iou) << "," << f3(p->axis_deg) << "," << f3(p->in_plane_spread_deg) << ","
        << p->box_gt_id << "," << p->box_reason << "," << p->level_contact_px << "," << f3(p->bounds_used) << "\n";
  w.csv = csv.str();

  const double n = std::max(1, run.frames);
  std::ostringstream md;
  md << "## " << run.name << " (" << class_name << "), detector " << run.detector << ", seed " << run.seed << "\n\n";
  md << "| | TOTAL | TP | FP | Precision (%) | paper TOTAL | paper TP | paper FP | paper Precision (%) |\n"
        "|---|---|---|---|---|---|---|---|---|\n";
  const auto paper = kPaper.count(class_name) ? kPaper.at(class_name) : std::vector<std::array<int, 3>>{};
  int ptot = 0, ptp = 0;
  std::vector<double> per_test;
  for (size_t i = 0; i < run.tests.size(); ++i) {
    int tp = 0;
    for (const auto& p : run.tests[i].picks) tp += p.tp;
    const int tot = static_cast<int>(run.tests[i].picks.size());
    per_test.push_back(tot ? 100.0 * tp / tot : 0);
    md << "| TEST " << run.tests[i].test + 1 << " | " << tot << " | " << tp << " | " << tot - tp << " | " << f1(per_test.back())
       << " | ";
    if (i < paper.size()) {
      md << paper[i][0] << " | " << paper[i][1] << " | " << paper[i][2] << " | " << f1(100.0 * paper[i][1] / paper[i][0])
         << " |\n";
      ptot += paper[i][0], ptp += paper[i][1];
    } else {
      md << " | | | |\n";
    }
  }
  md << "| **all** | " << t.picks << " | " << t.tp << " | " << t.fp << " | **" << f1(t.precision) << "** ("
     << f1(t.precision_lo) << "-" << f1(t.precision_hi) << ") | " << ptot << " | " << ptp << " | " << ptot - ptp
     << " | " << (ptot ? f1(100.0 * ptp / ptot) : "-") << " |\n\n";
  md << "Precision in brackets: 95 % bootstrap interval over picks (2000 resamples).\n\n";
  md << "| what the paper lacks | value |\n|---|---|\n";
  md << "| recall of topmost rings (TP / frames with a topmost ring in the bin) | " << f1(t.recall_topmost) << " % |\n";
  md << "| objects left in the bin at the end | " << t.left_in_bin << " of " << t.objects << " |\n";
  md << "| why each test ended | ";
  for (size_t i = 0; i < run.tests.size(); ++i) md << (i ? ", " : "") << run.tests[i].stop;
  md << " |\n";
  md << "| FP reasons | ";
  if (reasons.empty()) md << "none";
  for (auto it = reasons.begin(); it != reasons.end(); ++it) md << (it == reasons.begin() ? "" : ", ") << it->first << " " << it->second;
  md << " |\n";
  {  // The pose rule against the box rule alone (see bench_job.hpp).
    int moved = 0, moved_tp = 0, box_tp = 0;
    for (const Pick* p : all) {
      box_tp += p->box_reason == "TP";
      if (p->gt_id != p->box_gt_id) ++moved, moved_tp += p->tp;
    }
    md << "| picks whose pose landed on another ring in the box than the box's own (TP of them) | " << moved << " ("
       << moved_tp << "); by the box's ring alone: " << box_tp << " TP, " << f1(100.0 * box_tp / std::max<size_t>(1, all.size()))
       << " % |\n";
  }
  md << "| BOP AR (all estimates of all frames vs targets with visib_fract >= 0.1) | " << f3(run.ar.ar) << " (VSD "
     << f3(run.ar.ar_vsd) << ", MSSD " << f3(run.ar.ar_mssd) << ", MSPD " << f3(run.ar.ar_mspd) << "; "
     << run.ar.estimates << " estimates, " << run.ar.targets << " targets) |\n";
  md << "| detector runs per frame (depth filter, deeper levels, relook) | " << f1(run.detector_runs / n) << " |\n";
  md << "| sensor frames per pick (fused per pixel: the median of the surface most frames see; the paper: 1) | " << run.capture_frames << " |\n";
  if (!run.randomized.empty())
    md << "| cell randomized per pile (the config's randomize:; the crop"
       << (run.follows_floor ? " is the config's, the encoder's range follows the floor" : " and the encoder's range are the config's")
       << ") | " << run.randomized << " |\n";
  if (run.follows_floor) md << "| working area shifted per frame to the bin floor it shows (encode: follow_floor) | " << floor_line(run) << " |\n";
  if (run.skips_failed_spots) {
    const auto [spots, skipped] = failed_spot_totals(run);
    md << "| spots where a pick took nothing out, not picked again (bench: skip_failed_spots) | " << spots
       << "; estimates skipped there in later frames: " << skipped << " |\n";
  }
  if (run.average_frames > 1)
    md << "| pipeline frames per pick whose poses of the picked object are averaged (the paper: 1) | "
       << run.average_frames << " (poses averaged per pick: "
       << f1(static_cast<double>(run.averaged_poses) / std::max<size_t>(1, all.size())) << ") |\n";
  char tm[256];
  std::snprintf(tm, sizeof(tm),
                "encode %.2f, filter + detect %.2f, back-project %.2f, plane %.2f, register %.2f, verify %.2f, total (wall clock) %.2f",
                run.time_ms.encode / n, run.time_ms.filter_detect / n, run.time_ms.back_project / n,
                run.time_ms.plane / n, run.time_ms.reg / n, run.time_ms.verify / n, run.time_ms.total / n);
  md << "| time per frame, ms (all detections posed, " << tbb::this_task_arena::max_concurrency()
     << " threads; the pose stages summed over detections"
     << (run.jobs > 1 ? "; " + std::to_string(run.jobs) + " piles side by side, sharing the cores" : std::string())
     << ") | " << tm << " |\n\n";

  // Pose errors of the picks with a pose (median / 90th percentile).
  std::vector<double> te, re, adds, mssd;
  for (const Pick* p : all)
    if (p->pose_ok && p->gt_id >= 0 && !std::isnan(p->te_mm))
      te.push_back(p->te_mm), re.push_back(p->re_deg), adds.push_back(p->adds_mm), mssd.push_back(p->mssd_mm);
  md << "| pose error of the picks (" << te.size() << ") | median | 90th percentile |\n|---|---|---|\n";
  md << "| translation (mm, up to symmetry) | " << f1(quantile(te, 0.5)) << " | " << f1(quantile(te, 0.9)) << " |\n";
  md << "| rotation (deg, symmetry-aware) | " << f1(quantile(re, 0.5)) << " | " << f1(quantile(re, 0.9)) << " |\n";
  md << "| ADD-S (mm) | " << f1(quantile(adds, 0.5)) << " | " << f1(quantile(adds, 0.9)) << " |\n";
  md << "| MSSD (mm) | " << f1(quantile(mssd, 0.5)) << " | " << f1(quantile(mssd, 0.9)) << " |\n\n";

  // Against binpick's target (issue 6), and why it falls short, from the FP reasons.
  constexpr double kTargetPrecision = 95, kTargetRecall = 90;
  const bool met = t.precision >= kTargetPrecision && t.recall_topmost >= kTargetRecall;
  md << "**Target** (precision >= " << f1(kTargetPrecision) << " %, recall of topmost rings >= " << f1(kTargetRecall)
     << " %): " << f1(t.precision) << " % and " << f1(t.recall_topmost) << " %, " << (met ? "met" : "**not met**")
     << (reasons.empty() ? ".\n\n" : ". Where the FPs come from:\n\n");
  const std::map<std::string, std::string> why = {
      {"no_object", "the box holds no ring's visible mask by half: a detector false alarm"},
      {"two_objects", "the box spans two rings: the detector merged them"},
      {"not_topmost", "the picked ring lies partly under another (the detector fired on it, and its pose matched it)"},
      {"no_pose", "plane fit or registration did not converge"},
      {"wrong_pose", "the pose misses the mask IoU or MSSD threshold"}};
  for (const auto& [reason, count] : reasons) {
    int unverified = 0;  // picked because no pose of the frame verified
    for (const Pick* p : all) unverified += p->reason == reason && !p->verified;
    md << "- " << reason << " " << count << ": " << (why.count(reason) ? why.at(reason) : reason) << " ("
       << count - unverified << " passed verification, " << unverified << " picked when no pose did)";
    if (reason == "wrong_pose") {  // which part of the pose is off
      int in_plane = 0;
      std::vector<double> angle;
      for (const Pick* p : all)
        if (p->reason == reason && p->axis_deg < 3 && p->te_mm < 3) ++in_plane, angle.push_back(p->re_deg);
      md << "; in " << in_plane << " of them the axis (< 3 deg) and the position (< 3 mm) are right and the "
         << "rotation about the axis is off (median " << f1(quantile(angle, 0.5)) << " deg)";
    }
    md << ".\n";
  }
  if (!reasons.empty()) {  // wrong poses against a level neighbour along the outline (ground truth)
    int with = 0, with_wrong = 0, without = 0, without_wrong = 0;
    for (const Pick* p : all) {
      if (p->level_contact_px < 0) continue;
      const bool level = p->level_contact_px >= kLevelContactPx;
      (level ? with : without) += 1;
      (level ? with_wrong : without_wrong) += p->reason == "wrong_pose";
    }
    md << "- wrong poses by what touches the ring (level_contact_px: pixels of another ring within 2 px of its visible "
       << "mask and 3 mm of its depth, noise-free): " << with_wrong << " of the " << with << " picks with >= "
       << kLevelContactPx << " such pixels (" << f1(100.0 * with_wrong / std::max(1, with)) << " %), " << without_wrong
       << " of the " << without << " others (" << f1(100.0 * without_wrong / std::max(1, without))
       << " %). Where a neighbour's face meets the ring's at its height, the depth shows no edge between the two.\n";
    md << "\n";
  }

  const std::string prefix = run.name + "_";
  std::vector<std::string> labels;
  for (const auto& tr : run.tests) labels.push_back("TEST " + std::to_string(tr.test + 1));
  w.pngs.emplace_back(prefix + "precision.png",
                      plot::bars("precision per test (%), " + run.name, labels, per_test, 100.0));
  w.pngs.emplace_back(prefix + "errors.png",
                      plot::histograms({{"translation (mm)", te}, {"rotation (deg)", re}, {"ADD-S (mm)", adds},
                                        {"MSSD (mm)", mssd}}));
  md << "![precision per test](" << prefix << "precision.png)\n![pose errors](" << prefix << "errors.png)\n\n";
  for (const Overlay& ov : run.overlays) {
    md << "![" << ov.name << "](" << ov.name << ") ";
    std::vector<unsigned char> buf;
    cv::imencode(".png", ov.image, buf);
    w.pngs.emplace_back(ov.name, std::move(buf));
  }
  md << "\n\n";
  w.report = md.str();

  json reasons_j = json::object();
  for (const auto& [k, v] : reasons) reasons_j[k] = v;
  w.summary = {{"config", run.name},
               {"detector", run.detector},
               {"seed", run.seed},
               {"picks", t.picks},
               {"tp", t.tp},
               {"fp", t.fp},
               {"precision", t.precision},
               {"precision_ci95", {t.precision_lo, t.precision_hi}},
               {"recall_topmost", t.recall_topmost},
               {"left_in_bin", t.left_in_bin},
               {"objects", t.objects},
               {"fp_reasons", reasons_j},
               {"bop", {{"ar", run.ar.ar}, {"ar_vsd", run.ar.ar_vsd}, {"ar_mssd", run.ar.ar_mssd},
                        {"ar_mspd", run.ar.ar_mspd}, {"targets", run.ar.targets}, {"estimates", run.ar.estimates}}},
               {"detector_runs_per_frame", run.detector_runs / n}, {"capture_frames", run.capture_frames}};
  if (run.average_frames > 1) w.summary["average_frames"] = run.average_frames;  // absent: one frame, as before
  if (!run.randomized.empty()) w.summary["randomized"] = run.randomized;  // absent: the config's cell exactly
  if (run.skips_failed_spots) {  // absent: the paper's loop
    const auto [spots, skipped] = failed_spot_totals(run);
    w.summary["failed_spots"] = {{"spots", spots}, {"skipped_estimates", skipped}};
  }
  if (run.follows_floor) {  // absent: the config's working area
    const FloorStats f = floor_stats(run);
    w.summary["floor_shift_mm"] = {{"median", f.median}, {"min", f.min}, {"max", f.max}, {"frames", f.frames},
                                   {"unmeasured_frames", f.unmeasured}};
  }
  return w;
}

std::vector<unsigned char> bytes(const std::string& s) { return {s.begin(), s.end()}; }

}  // namespace

void write_bench_files(const fs::path& out, const std::vector<std::pair<std::string, std::vector<unsigned char>>>& files) {
  std::vector<FolderFile> ff;
  for (const auto& [name, bytes] : files) ff.push_back({name, bytes_of(bytes)});
  write_new_folder(out, ff, {"overlays"});
}

PickScore score_pick(const ObjectEstimate& e, const scene::FrameGroundTruth& gt, const Frame& f,
                     const std::vector<ObjectModel>& models, const BenchSpec& bench) {
  std::vector<std::vector<metrics::SymTransform>> syms;
  for (const auto& m : models) syms.push_back(metrics::symmetry_transforms(m.symmetries));
  return score_pick_with(e, gt, f, models, syms, bench);
}

std::vector<BenchVariant> bench_variants() {
  using P = PipelineParams;
  std::vector<BenchVariant> v;
  const auto add = [&](const char* name, std::function<void(P&)> change = [](P&) {}) {
    BenchVariant b;
    b.name = name;
    b.change = std::move(change);
    v.push_back(b);
    return &v.back();
  };
  add("default");
  add("depth_only", [](P& p) { p.channels = P::Channels::DepthOnly; });
  add("ir_only", [](P& p) { p.channels = P::Channels::IrOnly; });
  add("no_filter", [](P& p) { p.filter.enabled = false; });
  add("no_plane", [](P& p) { p.plane.enabled = false; });
  add("no_verify", [](P& p) { p.verify.enabled = false; });
  add("geometric")->detector = "geometric";
  add("oracle")->detector = "oracle";
  for (const double s : {0.0, 0.5, 2.0, 4.0}) {
    char name[32];
    std::snprintf(name, sizeof(name), "noise_%g", s);
    add(name)->noise_scale = s;
  }
  add("capture_5")->capture_frames = 5;
  // By name only: in the paper's cell they pick as the default does.
  for (const bool on : {true, false}) {
    BenchVariant* f = add(on ? "follow_floor" : "fixed_area");
    f->follow_floor = on;
    f->in_all = false;
  }
  return v;
}

namespace {

// What one run writes for its runs (a variant x config each): report.md or
// sweep.md and sweep.png, per_pick.csv, summary.json and the PNGs.
std::vector<BenchTotals> write_report(const fs::path& out, const std::string& command, const std::string& sweep,
                                      const std::vector<VariantRun>& runs) {
  std::vector<BenchTotals> totals;
  std::vector<std::pair<std::string, std::vector<unsigned char>>> files;
  std::string report = "# binpick bench: the paper's pick loop (section 4.1)\n\nRegenerate with:\n\n```\n" +
                       command + "\n```\n\n";
  std::string csv;
  json summary = json::array();
  std::string sweep_md = "| variant | config | detector | picks | TP | FP | precision (%) | 95 % CI | recall of topmost (%) | FP reasons |\n|---|---|---|---|---|---|---|---|---|---|\n";
  std::vector<std::string> sweep_labels;
  std::vector<double> sweep_values;
  for (const VariantRun& v : runs) {
    const ConfigRun& run = v.run;
    Written w = summarise(run, v.class_name);
    if (!v.variant.empty()) w.summary["variant"] = v.variant;
    totals.push_back(w.totals);
    summary.push_back(w.summary);
    csv += csv.empty() ? w.csv : w.csv.substr(w.csv.find('\n') + 1);
    if (sweep.empty()) {
      report += w.report;
      for (auto& p : w.pngs) files.push_back(std::move(p));
    } else {
      std::string reasons;
      for (auto it = w.summary["fp_reasons"].begin(); it != w.summary["fp_reasons"].end(); ++it)
        reasons += (reasons.empty() ? "" : ", ") + it.key() + " " + std::to_string(it.value().get<int>());
      sweep_md += "| " + v.variant + " | " + run.name + " | " + run.detector + " | " + std::to_string(w.totals.picks) +
                  " | " + std::to_string(w.totals.tp) + " | " + std::to_string(w.totals.fp) + " | " +
                  f1(w.totals.precision) + " | " + f1(w.totals.precision_lo) + "-" + f1(w.totals.precision_hi) +
                  " | " + f1(w.totals.recall_topmost) + " | " + reasons + " |\n";
      sweep_labels.push_back(v.variant + " " + run.name.substr(run.name.find('_') + 1));
      sweep_values.push_back(w.totals.precision);
    }
  }
  if (!sweep.empty()) {
    report += "## Ablations and sweeps\n\n" + sweep_md + "\n![precision per variant](sweep.png)\n";
    files.emplace_back("sweep.md", bytes(report));
    files.emplace_back("sweep.png", plot::bars("precision (%) per variant", sweep_labels, sweep_values, 100.0));
  } else {
    files.emplace_back("report.md", bytes(report));
  }
  files.emplace_back("per_pick.csv", bytes(csv));
  files.emplace_back("summary.json", bytes(summary.dump(2) + "\n"));
  write_bench_files(out, files);
  return totals;
}

bool gated(const BenchOptions& o) { return o.min_precision || o.min_recall || o.min_ar; }

const char* gate_name(const BenchOptions& o) {
  return o.min_precision ? "--min-precision" : o.min_recall ? "--min-recall" : "--min-ar";
}

[[noreturn]] void refuse_gated_sweep(const BenchOptions& o) {
  throw make_error(gate_name(o), "gates a plain run, not a sweep (its variants fall short by design)",
                   "Gate a run of the setting itself, without --sweep");
}

// The gates' values and the runs they can gate, before anything runs.
void check_gates(const BenchOptions& o) {
  for (const auto& [name, v] : {std::pair{"--min-precision", o.min_precision}, std::pair{"--min-recall", o.min_recall}})
    if (v && !(*v >= 0 && *v <= 100)) {
      std::ostringstream got;
      got << *v;
      throw make_error(std::string(name) + " " + got.str(), "must be a percentage from 0 to 100", "Use e.g. 95");
    }
  if (o.min_ar && !(*o.min_ar >= 0 && *o.min_ar <= 1)) {
    std::ostringstream got;
    got << *o.min_ar;
    throw make_error("--min-ar " + got.str(), "must be from 0 to 1 (BOP's AR)", "Use e.g. 0.15");
  }
  if (!gated(o)) return;
  if (o.shard)
    throw make_error(gate_name(o), "gates the whole run, and a shard holds part of its piles",
                     "Pass it to bench --merge SHARD_DIR... --out DIR instead");
  if (!o.sweep.empty()) refuse_gated_sweep(o);
}

ShardHeader shard_header(const BenchOptions& o) {
  return {o.rerun_command, o.sweep, o.overlays, o.shard_index, o.shard_count};
}

}  // namespace

bool bench_shard_done(const BenchOptions& o) {
  if (!o.shard)
    throw make_error("--resume", "continues a --shard i/N run (a retried task of a cluster job)",
                     "Add --shard i/N, or leave out --resume: an unsharded bench writes its report once, at its end");
  if (o.out.empty()) throw make_error("--out", "missing", "Pass an output folder");
  return shard_already_done(o.out, shard_header(o));
}

std::vector<BenchTotals> run_bench(const BenchOptions& o) {
  if (o.out.empty()) throw make_error("--out", "missing", "Pass an output folder");
  check_new_output_folder(o.out);  // before any work: a run must not fail only at its end
  check_gates(o);
  if (!o.merge.empty()) {
    ShardHeader h;
    const std::vector<VariantRun> runs = merge_shards(o.merge, h);
    if (gated(o) && !h.sweep.empty()) refuse_gated_sweep(o);
    return write_report(o.out, h.rerun_command + " --out " + o.out.string(), h.sweep, runs);
  }
  if (o.configs.empty())
    throw make_error("--config", "missing", "Pass at least one experiment config (or --merge with shard folders)");
  if (o.shard && (o.shard_count < 1 || o.shard_index < 0 || o.shard_index >= o.shard_count))
    throw make_error("--shard " + std::to_string(o.shard_index) + "/" + std::to_string(o.shard_count),
                     "expected i/N with 0 <= i < N", "E.g. --shard 0/4 for the first of 4 shards");
  // 20 x: past it every frame is noise (the edge jitter alone 32 px), and far
  // past it the jittered rays overflow.
  if (!(o.noise_scale >= 0 && o.noise_scale <= 20)) {
    std::ostringstream got;
    got << o.noise_scale;
    throw make_error("--noise-scale", "must be >= 0 and <= 20, got " + got.str(),
                     "Use e.g. 2 (the sweep's noise_N variants go up to 4)");
  }
  if (o.seed < -1) throw make_error("--seed " + std::to_string(o.seed), "must be >= 0", "Use e.g. 2");
  if (o.tests < 0)
    throw make_error("--tests " + std::to_string(o.tests), "must be >= 1 (0: each config's bench.tests)", "Use e.g. 5");
  if (o.overlays < 0) throw make_error("--overlays " + std::to_string(o.overlays), "must be >= 0", "Use 0 for none");
  if (o.jobs < 0) throw make_error("--jobs " + std::to_string(o.jobs), "must be >= 0", "Use 0 for one per core");
  if (o.capture_frames < 0 || o.capture_frames > 100)
    throw make_error("--capture-frames " + std::to_string(o.capture_frames), "must be 1-100 (0: the config's)",
                     "Use e.g. 5");
  if (o.average_frames < 1 || o.average_frames > 100)
    throw make_error("--average-frames " + std::to_string(o.average_frames),
                     "must be 1-100 (1 = the paper's one frame)", "Use e.g. 5");
  for (const auto& c : o.configs) load_experiment(c, o.sensor);  // every config checked before anything runs

  std::vector<BenchVariant> variants;
  if (o.sweep.empty()) {
    variants.push_back(BenchVariant{});  // the command as it is
  } else {
    const auto known = bench_variants();
    std::stringstream ss(o.sweep);
    for (std::string name; std::getline(ss, name, ',');) {
      bool found = false;
      for (const auto& v : known)
        if ((name == "all" && v.in_all) || v.name == name) variants.push_back(v), found = true;
      if (!found) {
        std::string list;
        for (const auto& v : known) list += " " + v.name;
        throw make_error("--sweep " + o.sweep, "unknown variant '" + name + "'", "Use all or a comma list of:" + list);
      }
    }
  }

  std::vector<VariantRun> runs;
  for (const auto& v : variants)
    for (const auto& c : o.configs) {
      const ExperimentModels models = load_models(load_experiment(c));
      PipelineParams pipeline = o.pipeline;
      v.change(pipeline);
      runs.push_back({v.name, models.models.front().class_name,
                      run_config(c, o, v.detector.empty() ? o.detector : v.detector, o.noise_scale * v.noise_scale,
                                 pipeline, v.capture_frames > 0 ? v.capture_frames : o.capture_frames,
                                 o.sweep.empty() ? o.overlays : 0, v.follow_floor)});
    }
  if (!o.shard) return write_report(o.out, o.command, o.sweep, runs);
  write_shard(o.out, shard_header(o), runs);
  std::vector<BenchTotals> totals;  // of this shard's piles
  for (const VariantRun& v : runs) totals.push_back(summarise(v.run, v.class_name).totals);
  return totals;
}

std::vector<std::string> bench_gate_failures(const std::vector<BenchTotals>& totals, const BenchOptions& o) {
  std::vector<std::string> failed;
  char line[256];
  for (const BenchTotals& t : totals) {
    // Two decimals: a precision of 94.96 % prints as 95.0 % in the report.
    if (o.min_precision && !(t.precision >= *o.min_precision)) {
      if (t.picks == 0)
        std::snprintf(line, sizeof(line), "%s: no pick at all (nothing was detected), under --min-precision %g",
                      t.config.c_str(), *o.min_precision);
      else
        std::snprintf(line, sizeof(line), "%s: precision %.2f %% (TP %d of %d picks) is under --min-precision %g",
                      t.config.c_str(), t.precision, t.tp, t.picks, *o.min_precision);
      failed.emplace_back(line);
    }
    if (o.min_recall && !(t.recall_topmost >= *o.min_recall)) {
      std::snprintf(line, sizeof(line), "%s: recall of topmost objects %.2f %% is under --min-recall %g",
                    t.config.c_str(), t.recall_topmost, *o.min_recall);
      failed.emplace_back(line);
    }
    if (o.min_ar && !(t.ar >= *o.min_ar)) {
      std::snprintf(line, sizeof(line), "%s: BOP AR %.4f is under --min-ar %g", t.config.c_str(), t.ar, *o.min_ar);
      failed.emplace_back(line);
    }
  }
  return failed;
}

}  // namespace binpick
