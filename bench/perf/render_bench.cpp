// Render benchmarks (Google Benchmark): frames/s for the paper's 30-ring pile
// at 512x424, ray casting alone and with the full sensor model, at S = 1 and
// S = 4, plus ground truth. Run: build/bench/binpick_perf_render
#include <benchmark/benchmark.h>

#include <filesystem>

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
  scene::SimWorld world(*r.pile, p, experiment_T_world_cam(r.spec), r.spec.bin_ir_albedo);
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

}  // namespace

BENCHMARK(BM_RayCastOnly)->Arg(1)->Arg(4)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_FullSensor)->Arg(1)->Arg(4)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_FullSensorWithGroundTruth)->Arg(4)->Unit(benchmark::kMillisecond)->UseRealTime();

BENCHMARK_MAIN();
