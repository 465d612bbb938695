// Physics benchmarks (Google Benchmark): settling the paper's piles, and one
// pick (remove + re-settle). Each iteration is a new seed, so the numbers are
// over many piles, not one lucky one. Run:
//   build/bench/binpick_perf_physics --benchmark_repetitions=3
#include <benchmark/benchmark.h>

#include <filesystem>

#include "bench/experiments/scene_job.hpp"
#include "pipeline/types/rng.hpp"

using namespace binpick;

namespace {

ExperimentSpec spec_of(const char* name) {
  return load_experiment(std::filesystem::path(BINPICK_SOURCE_DIR) / "assets/experiments" / name);
}

void settle_pile(benchmark::State& state, const char* config) {
  const ExperimentSpec spec = spec_of(config);
  const ExperimentModels models = load_models(spec);
  uint64_t seed = 1000;
  double sim_s = 0, steps = 0, settled = 0;
  for (auto _ : state) {
    state.PauseTiming();
    physics::Pile pile(spec.bin, spec.physics, models.models);
    state.ResumeTiming();
    const physics::SettleReport r = pile.drop(models.drop_order, seed++);
    sim_s += r.sim_time_s;
    steps += static_cast<double>(r.steps);
    settled += r.settled;
  }
  state.counters["sim_s"] = benchmark::Counter(sim_s, benchmark::Counter::kAvgIterations);
  state.counters["steps"] = benchmark::Counter(steps, benchmark::Counter::kAvgIterations);
  state.counters["settled"] = benchmark::Counter(settled, benchmark::Counter::kAvgIterations);
}

void BM_SettleHex30(benchmark::State& state) { settle_pile(state, "paper_hex.yaml"); }
void BM_SettleCircular20(benchmark::State& state) { settle_pile(state, "paper_circular.yaml"); }

// One pick of the pick loop: remove a random object and re-settle the rest.
void remove_resettle(benchmark::State& state, const char* config) {
  const ExperimentSpec spec = spec_of(config);
  const ExperimentModels models = load_models(spec);
  Rng rng(7);
  uint64_t seed = 2000;
  std::unique_ptr<physics::Pile> pile;
  double sim_s = 0, steps = 0;
  for (auto _ : state) {
    state.PauseTiming();
    if (!pile || pile->objects().size() < models.drop_order.size() / 2) {
      pile = std::make_unique<physics::Pile>(spec.bin, spec.physics, models.models);
      pile->drop(models.drop_order, seed++);
    }
    const auto objs = pile->objects();
    const int id = objs[static_cast<size_t>(rng.uniform() * objs.size())].id;
    state.ResumeTiming();
    const physics::SettleReport r = pile->remove(id);
    sim_s += r.sim_time_s;
    steps += static_cast<double>(r.steps);
  }
  state.counters["sim_s"] = benchmark::Counter(sim_s, benchmark::Counter::kAvgIterations);
  state.counters["steps"] = benchmark::Counter(steps, benchmark::Counter::kAvgIterations);
}

void BM_RemoveResettleHex30(benchmark::State& state) { remove_resettle(state, "paper_hex.yaml"); }
void BM_RemoveResettleCircular20(benchmark::State& state) { remove_resettle(state, "paper_circular.yaml"); }

}  // namespace

BENCHMARK(BM_SettleHex30)->Unit(benchmark::kMillisecond)->Iterations(8)->UseRealTime();
BENCHMARK(BM_SettleCircular20)->Unit(benchmark::kMillisecond)->Iterations(8)->UseRealTime();
BENCHMARK(BM_RemoveResettleHex30)->Unit(benchmark::kMillisecond)->Iterations(30)->UseRealTime();
BENCHMARK(BM_RemoveResettleCircular20)->Unit(benchmark::kMillisecond)->Iterations(20)->UseRealTime();

BENCHMARK_MAIN();
