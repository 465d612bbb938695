// Pipeline benchmarks (Google Benchmark) on seeded frames of the paper's
// piles (2 piles x 3 picks per ring type; oracle boxes, so every method gets
// the same inputs):
//   BM_Pose/<method>/<ring>    one object's registration, PCL ICP vs fast;
//                              counters: median translation error (mm) and
//                              axis error (deg) against the truth
//   BM_DepthFilter/<search>    the filter loop around the geometric detector:
//                              detector runs per frame, time per frame
//   BM_FrameToPose/<detector>  encode -> filter -> detect -> one pose
// Run: build/bench/binpick_perf_pipeline
#include <benchmark/benchmark.h>

#include <algorithm>
#include <filesystem>
#include <map>

#include "bench/dataset/dataset_job.hpp"
#include "bench/experiments/oracle_detector.hpp"
#include "bench/experiments/sim_source.hpp"
#include "pipeline/detect/geometric_detector.hpp"
#include "pipeline/pipeline.hpp"

using namespace binpick;

namespace {

struct PoseInput {
  int model = 0;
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
      p.plane = fit_plane_and_select(back_project(frame.depth_mm, frame.camera, o.bbox_visib), PlaneFitParams{});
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
  // Accuracy over every object (untimed), then the timing loop.
  std::vector<double> t_err, axis_err;
  for (const PoseInput& p : d.poses) {
    const RegisterResult r = d.registrars[p.model]->register_points(p.selected, p.plane, rp);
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
  state.counters["t_err_mm_median"] = median(t_err);
  state.counters["axis_err_deg_median"] = median(axis_err);
}

void BM_DepthFilter(benchmark::State& state) {
  const Data& d = data(kCfg[state.range(1)]);
  GeometricDetector det([&] {
    std::vector<RingClass> c;
    for (size_t k = 0; k < d.models.models.size(); ++k) c.push_back(ring_class(d.models.models[k], int(k)));
    return c;
  }(), d.enc);
  FilterParams fp;
  fp.search = static_cast<FilterParams::Search>(state.range(0));
  size_t i = 0;
  double runs = 0;
  for (auto _ : state) {
    const Frame& f = d.frames[i++ % d.frames.size()].first;
    const cv::Mat encoded = encode_frame(f.depth_mm, f.ir, d.enc);
    const FilterResult r = filtered_detect(encoded, f, d.enc, det, fp);
    runs += r.detector_runs;
  }
  state.counters["detector_runs_per_frame"] = runs / state.iterations();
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

}  // namespace

// Args: {method: 0 PclIcp, 1 PclIcpNormals, 2 Fast} x {0 hex, 1 circular}
BENCHMARK(BM_Pose)->ArgsProduct({{0, 1, 2}, {0, 1}})->ArgNames({"method", "ring"})->Unit(benchmark::kMillisecond);
// Args: {search: 0 Naive, 1 Fast} x ring
BENCHMARK(BM_DepthFilter)->ArgsProduct({{0, 1}, {0, 1}})->ArgNames({"search", "ring"})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_FrameToPose)->Arg(0)->Arg(1)->ArgNames({"ring"})->Unit(benchmark::kMillisecond)->UseRealTime();

BENCHMARK_MAIN();
