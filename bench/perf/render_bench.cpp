// Render benchmarks (Google Benchmark): frames/s for the paper's 30-ring pile
// at 512x424, ray casting alone and with the full sensor model, at S = 1 and
// S = 4, plus ground truth. Run: build/bench/binpick_perf_render
#include <benchmark/benchmark.h>

#include <filesystem>

#include <unistd.h>

#include "bench/dataset/dataset_job.hpp"
#include "bench/experiments/render_job.hpp"

using namespace binpick;

namespace {

struct Rig {
  ExperimentSpec spec;
  ExperimentModels models;
  std::unique_ptr<physics::Pile> pile;
  Rig() {
    spec = load_experiment(std::filesystem::path(BINPICK_SOURCE_DIR) / "assets/experiments/paper_hex.yaml");
    models = load_models(spec);
    pile = std::make_unique<physics::Pile>(spec.bin, spec.physics, models.models);
    pile->drop(models.drop_order, 1);
  }
};

Rig& rig() {
  static Rig r;
  return r;
}

void frames(benchmark::State& state, bool full_sensor, bool with_gt) {
  Rig& r = rig();
  sensor::ToFParams p = full_sensor ? r.spec.sensor : sensor::ToFParams::exact();
  p.samples_per_pixel = static_cast<int>(state.range(0));
  if (!full_sensor && p.samples_per_pixel > 1) p.mixed_pixels.enabled = true;  // cast all S rays
  const sensor::ToFSensor tof(p);
  scene::SimWorld world(*r.pile, tof, experiment_T_world_cam(r.spec), r.spec.bin_ir_albedo);
  const sensor::ToFSensor& sensor = world.sensor();
  world.render(0);  // sync instances
  uint64_t seed = 1;
  for (auto _ : state) {
    if (with_gt) {
      benchmark::DoNotOptimize(world.render(seed++));
    } else {
      benchmark::DoNotOptimize(sensor.capture(world.ray_scene(), world.T_world_cam(), seed++));
    }
  }
  state.counters["fps"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}

void BM_RayCastOnly(benchmark::State& s) { frames(s, false, false); }
void BM_FullSensor(benchmark::State& s) { frames(s, true, false); }
void BM_FullSensorWithGroundTruth(benchmark::State& s) { frames(s, true, true); }

// End to end: one 30-ring scene, 10 frames along a pick sequence, BOP +
// Darknet (drop, re-settles, render, ground truth, encoding, PNG + JSON).
void BM_DatasetBopDarknet(benchmark::State& state) {
  const std::filesystem::path out =
      std::filesystem::temp_directory_path() / ("binpick_perf_dataset_" + std::to_string(::getpid()));
  int frames = 0;
  for (auto _ : state) {
    state.PauseTiming();
    std::filesystem::remove_all(out);
    DatasetOptions o;
    o.config = std::filesystem::path(BINPICK_SOURCE_DIR) / "assets/experiments/paper_hex.yaml";
    o.out = out;
    o.scenes = 1;
    o.frames_per_scene = static_cast<int>(state.range(0));
    o.coco = false;
    o.progress = false;
    state.ResumeTiming();
    frames += run_dataset(o).frames_written;
  }
  std::filesystem::remove_all(out);
  state.counters["img_per_s"] = benchmark::Counter(frames, benchmark::Counter::kIsRate);
}

}  // namespace

BENCHMARK(BM_DatasetBopDarknet)->Arg(10)->Iterations(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_RayCastOnly)->Arg(1)->Arg(4)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_FullSensor)->Arg(1)->Arg(4)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_FullSensorWithGroundTruth)->Arg(4)->Unit(benchmark::kMillisecond)->UseRealTime();

BENCHMARK_MAIN();
