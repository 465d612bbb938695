// Pipeline benchmarks (Google Benchmark) on seeded frames of the paper's
// piles (2 piles x 3 picks per ring type; oracle boxes, so every method gets
// the same inputs):
//   BM_Pose/<method>/<ring>    one object's registration, PCL ICP vs fast;
//                              counters: median translation error (mm) and
//                              axis error (deg) against the truth
//   BM_PlaneFit/<path>/<ring>  one region's plane fit + shift (3.1), PCL's
//                              SACSegmentation vs binpick's inlier count
//                              (PlaneFitParams::fast_inlier_count); counter:
//                              fits identical to PCL's
//   BM_DepthFilter/<search>/<ring>/<detector>  the filter loop around the
//                              geometric, oracle or shipped YOLO detector:
//                              detector runs and time per frame, and on how
//                              many frames fast equals naive
//   BM_YoloForward/<w>/<h>     one YOLO run of binpick's network (OpenCV DNN)
//   BM_FrameToPose/<ring>      encode -> filter -> detect -> one pose, with
//                              the geometric detector
//   BM_Process/<ring>          the whole Pipeline::process of a frame as
//                              `binpick bench` runs it: the shipped YOLO
//                              model, the config's pipeline keys (the
//                              circular ring's relook), every detection
//                              posed and verified; counters: detector runs,
//                              detections and verified poses per frame
// Run: build/bench/binpick_perf_pipeline
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <filesystem>
#include <map>
#include <opencv2/imgproc.hpp>

#include "bench/dataset/dataset_job.hpp"
#include "bench/experiments/oracle_detector.hpp"
#include "bench/experiments/run_job.hpp"
#include "bench/experiments/sim_source.hpp"
#include "bench/train/darknet_cfg.hpp"
#include "pipeline/detect/geometric_detector.hpp"
#include "pipeline/detect/yolo_detector.hpp"
#include "pipeline/pipeline.hpp"

using namespace binpick;

namespace {

struct PoseInput {
  int model = 0;
  PointCloud region;  // the back-projected box
  PointCloud selected;
  PlaneFitResult plane;
  Isometry3 T_cam_obj_gt;
};

struct Data {
  ExperimentSpec spec;
  ExperimentModels models;
  EncodeParams enc;
  std::vector<std::pair<Frame, scene::FrameGroundTruth>> frames;
  std::vector<PoseInput> poses;
  std::vector<std::unique_ptr<Registrar>> registrars;
};

const Data& data(const std::string& cfg) {
  static std::map<std::string, Data> cache;
  auto it = cache.find(cfg);
  if (it != cache.end()) return it->second;
  Data d;
  d.spec = load_experiment(std::filesystem::path(BINPICK_SOURCE_DIR) / "assets/experiments" / cfg);
  d.models = load_models(d.spec);
  d.enc = encode_params_for(d.spec);
  SimSource src(d.spec, d.models, 2, 3);
  Frame f;
  scene::FrameGroundTruth gt;
  while (src.next(f, gt)) d.frames.emplace_back(f, gt);
  for (const auto& m : d.models.models) d.registrars.push_back(std::make_unique<Registrar>(make_model_cloud(m)));
  for (const auto& [frame, g] : d.frames)
    for (const auto& o : g.objects) {
      if (!o.topmost || o.visib_fract < 0.9) continue;
      PoseInput p;
      p.model = o.model_index;
      p.region = back_project(frame.depth_mm, frame.camera, o.bbox_visib);
      p.plane = fit_plane_and_select(p.region, PlaneFitParams{});
      p.selected = p.plane.selected;
      p.T_cam_obj_gt = o.T_cam_obj;
      if (p.plane.ok) d.poses.push_back(std::move(p));
    }
  return cache.emplace(cfg, std::move(d)).first->second;
}

const char* kCfg[] = {"paper_hex.yaml", "paper_circular.yaml"};

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

void BM_Pose(benchmark::State& state) {
  const Data& d = data(kCfg[state.range(1)]);
  RegisterParams rp;
  rp.method = static_cast<RegisterMethod>(state.range(0));
  // Accuracy and the per-object time over every object, then the timing loop.
  std::vector<double> t_err, axis_err, ms;
  for (const PoseInput& p : d.poses) {
    const auto t0 = std::chrono::steady_clock::now();
    const RegisterResult r = d.registrars[p.model]->register_points(p.selected, p.plane, rp);
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    t_err.push_back((r.T_cam_obj.translation() - p.T_cam_obj_gt.translation()).norm());
    axis_err.push_back(std::acos(std::min(1.0, std::abs(r.T_cam_obj.linear().col(2).dot(
                                                   p.T_cam_obj_gt.linear().col(2))))) * 180 / M_PI);
  }
  size_t i = 0;
  for (auto _ : state) {
    const PoseInput& p = d.poses[i++ % d.poses.size()];
    benchmark::DoNotOptimize(d.registrars[p.model]->register_points(p.selected, p.plane, rp));
  }
  state.counters["objects"] = static_cast<double>(d.poses.size());
  state.counters["ms_median"] = median(ms);
  state.counters["t_err_mm_median"] = median(t_err);
  state.counters["axis_err_deg_median"] = median(axis_err);
}

bool same_fit(const PlaneFitResult& a, const PlaneFitResult& b) {
  return a.ok == b.ok && a.normal == b.normal && a.d == b.d && a.inliers == b.inliers && a.centroid == b.centroid &&
         a.selected == b.selected && a.beyond == b.beyond;
}

void BM_PlaneFit(benchmark::State& state) {
  const Data& d = data(kCfg[state.range(1)]);
  PlaneFitParams fast, pcl;
  pcl.fast_inlier_count = false;
  const PlaneFitParams& pp = state.range(0) ? fast : pcl;
  int equal = 0;
  for (const PoseInput& p : d.poses) equal += same_fit(fit_plane_and_select(p.region, fast), fit_plane_and_select(p.region, pcl));
  size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(fit_plane_and_select(d.poses[i++ % d.poses.size()].region, pp));
  state.counters["regions"] = static_cast<double>(d.poses.size());
  state.counters["fast_equal_to_pcl"] = equal;
}

// The detector of BM_DepthFilter: 0 geometric, 1 oracle, 2 the shipped YOLO model.
std::unique_ptr<Detector> filter_detector(const Data& d, int which, const std::string& cfg) {
  if (which == 1) return std::make_unique<OracleDetector>();
  if (which == 2)
    return YoloDetector::from_dir(std::filesystem::path(BINPICK_SOURCE_DIR) / "assets/detectors" /
                                  (cfg == kCfg[0] ? "hex_ring" : "circular_ring"));
  std::vector<RingClass> c;
  for (size_t k = 0; k < d.models.models.size(); ++k) c.push_back(ring_class(d.models.models[k], int(k)));
  return std::make_unique<GeometricDetector>(c, d.enc);
}

void BM_DepthFilter(benchmark::State& state) {
  const std::string cfg = kCfg[state.range(1)];
  const Data& d = data(cfg);
  const std::unique_ptr<Detector> det = filter_detector(d, static_cast<int>(state.range(2)), cfg);
  auto* oracle = dynamic_cast<OracleDetector*>(det.get());
  FilterParams fp;
  fp.search = static_cast<FilterParams::Search>(state.range(0));
  std::vector<const ModelCloud*> clouds;
  for (const auto& r : d.registrars) clouds.push_back(&r->model());
  fill_filter_guess(fp, clouds);  // what the Pipeline does
  // Untimed: does the fast search give the naive loop's detections?
  int agree = 0;
  if (fp.search == FilterParams::Search::Fast)
    for (const auto& [f, gt] : d.frames) {
      if (oracle) oracle->set_ground_truth(&gt);
      const cv::Mat encoded = encode_frame(f.depth_mm, f.ir, d.enc);
      FilterParams naive = fp;
      naive.search = FilterParams::Search::Naive;
      const FilterResult a = filtered_detect(encoded, f, d.enc, *det, naive), b = filtered_detect(encoded, f, d.enc, *det, fp);
      bool same = a.t_mm == b.t_mm && a.detections.size() == b.detections.size();
      for (size_t i = 0; same && i < a.detections.size(); ++i)
        same = a.detections[i].box == b.detections[i].box && a.detections[i].score == b.detections[i].score;
      agree += same;
    }
  // Encoding (2.1) is the stage before the filter and the same for both
  // searches: done once per frame, outside the timed loop.
  std::vector<cv::Mat> encoded;
  for (const auto& fg : d.frames) encoded.push_back(encode_frame(fg.first.depth_mm, fg.first.ir, d.enc));
  size_t i = 0;
  double runs = 0;
  for (auto _ : state) {
    const size_t k = i++ % d.frames.size();
    const auto& [f, gt] = d.frames[k];
    if (oracle) oracle->set_ground_truth(&gt);
    const FilterResult r = filtered_detect(encoded[k], f, d.enc, *det, fp);
    runs += r.detector_runs;
  }
  state.counters["detector_runs_per_frame"] = runs / state.iterations();
  if (fp.search == FilterParams::Search::Fast) state.counters["frames_equal_to_naive"] = agree;
  state.counters["frames"] = static_cast<double>(d.frames.size());
}

void BM_FrameToPose(benchmark::State& state) {
  const Data& d = data(kCfg[state.range(0)]);
  std::vector<RingClass> c;
  for (size_t k = 0; k < d.models.models.size(); ++k) c.push_back(ring_class(d.models.models[k], int(k)));
  PipelineParams pp;
  pp.encode = d.enc;
  const Pipeline pipe(d.models.models, std::make_shared<GeometricDetector>(c, d.enc), pp);
  size_t i = 0;
  for (auto _ : state) {
    const Frame& f = d.frames[i++ % d.frames.size()].first;
    const PipelineResult r = pipe.detect(f);
    if (!r.filter.detections.empty()) benchmark::DoNotOptimize(pipe.estimate(f, r.filter.detections[0]));
  }
}

void BM_Process(benchmark::State& state) {
  const std::string cfg = kCfg[state.range(0)];
  const Data& d = data(cfg);
  const Pipeline pipe(d.models.models, filter_detector(d, 2, cfg), pipeline_params_for(d.spec, PipelineParams{}));
  // Untimed: what each frame does.
  double runs = 0, detections = 0, verified = 0;
  for (const auto& fg : d.frames) {
    const PipelineResult r = pipe.process(fg.first);
    runs += r.filter.detector_runs + r.deeper_runs + r.relook_runs;
    detections += static_cast<double>(r.objects.size());
    for (const ObjectEstimate& e : r.objects) verified += e.verify.checked && e.verify.pass;
  }
  size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(pipe.process(d.frames[i++ % d.frames.size()].first));
  const double n = static_cast<double>(d.frames.size());
  state.counters["frames"] = n;
  state.counters["detector_runs_per_frame"] = runs / n;
  state.counters["detections_per_frame"] = detections / n;
  state.counters["verified_per_frame"] = verified / n;
  state.counters["relook"] = pipe.params().verify.relook;
}

// One YOLO run (OpenCV DNN, 2 cores) of binpick's detector network on the
// bin's working area, with seeded random weights: the time does not depend
// on the weights' values. Multiply by the filter's runs per frame for the
// frame -> pose budget.
void BM_YoloForward(benchmark::State& state) {
  const Data& d = data(kCfg[0]);
  YoloNetSpec spec;
  spec.width = static_cast<int>(state.range(0));
  spec.height = static_cast<int>(state.range(1));
  spec.pools = static_cast<int>(state.range(2));  // 4: output stride 16 (shipped), 5: stride 32
  spec.passthrough = state.range(3) != 0;         // YOLOv2's passthrough (bench/train/darknet_cfg.hpp)
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "binpick_perf_yolo";
  std::filesystem::create_directories(dir);
  { std::ofstream(dir / "net.cfg") << yolo_cfg(spec); }
  write_random_yolo_weights(spec, dir / "net.weights", 1);
  { std::ofstream(dir / "net.names") << "hex_ring\n"; }
  const Frame& f = d.frames[0].first;
  const cv::Mat encoded = encode_frame(f.depth_mm, f.ir, d.enc);
  YoloParams yp;
  cv::Mat ch[3];
  cv::split(encoded, ch);
  yp.roi = cv::boundingRect(ch[2] > 0);  // the bin and its contents
  yp.score_threshold = 0.99f;
  YoloDetector det(dir / "net.cfg", dir / "net.weights", {"hex_ring"}, yp);
  for (auto _ : state) benchmark::DoNotOptimize(det.detect(encoded, f));
  state.counters["roi_w"] = yp.roi.width;
  state.counters["roi_h"] = yp.roi.height;
  std::filesystem::remove_all(dir);
}

}  // namespace

// Args: {method: 0 PclIcp, 1 PclIcpNormals, 2 Fast} x {0 hex, 1 circular}
BENCHMARK(BM_Pose)->ArgsProduct({{0, 1, 2}, {0, 1}})->ArgNames({"method", "ring"})->Unit(benchmark::kMillisecond);
// Args: {fast: 0 pcl::SACSegmentation, 1 binpick's inlier count} x ring
BENCHMARK(BM_PlaneFit)->ArgsProduct({{0, 1}, {0, 1}})->ArgNames({"fast", "ring"})->Unit(benchmark::kMillisecond);
// Args: {search: 0 Naive, 1 Fast} x ring x {detector: 0 geometric, 1 oracle, 2 shipped YOLO}
BENCHMARK(BM_DepthFilter)->ArgsProduct({{0, 1}, {0, 1}, {0, 1, 2}})->ArgNames({"search", "ring", "detector"})->Iterations(12)->Unit(benchmark::kMillisecond)->UseRealTime();  // each frame twice
BENCHMARK(BM_YoloForward)->Args({192, 160, 4, 0})->Args({192, 160, 4, 1})->Args({192, 160, 5, 0})->Args({224, 192, 4, 0})->Args({224, 192, 5, 0})->Args({416, 352, 4, 0})->ArgNames({"w", "h", "pools", "passthrough"})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_FrameToPose)->Arg(0)->Arg(1)->ArgNames({"ring"})->Iterations(30)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Process)->Arg(0)->Arg(1)->ArgNames({"ring"})->Iterations(12)->Unit(benchmark::kMillisecond)->UseRealTime();  // each frame twice

BENCHMARK_MAIN();
