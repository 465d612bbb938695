#pragma once
// `binpick scene`: drop an experiment's pile and write DIR/scene.json (objects,
// bin, seed, resolved config) and DIR/topview.png, atomically.
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "bench/config/experiment.hpp"
#include "sim/physics/pile.hpp"

namespace binpick {

// Models of an experiment, and the model index of each object to drop.
struct ExperimentModels {
  std::vector<ObjectModel> models;
  std::vector<int> drop_order;
};
ExperimentModels load_models(const ExperimentSpec& spec);

struct SceneResult {
  std::unique_ptr<physics::Pile> pile;
  physics::SettleReport report;
  uint64_t seed = 0;
  double wall_time_s = 0;  // printed, never written into scene.json (determinism)
};

using DropProgressFn = std::function<void(const physics::DropProgress&)>;

// Builds the pile and drops it. Throws binpick::Error on bad input.
// `on_progress`: see physics::Pile::drop.
SceneResult run_scene(const ExperimentSpec& spec, const ExperimentModels& models, uint64_t seed,
                      const DropProgressFn& on_progress = {});

std::string scene_json(const ExperimentSpec& spec, const SceneResult& scene);
std::vector<unsigned char> scene_topview_png(const SceneResult& scene);

// Writes scene.json and topview.png into out_dir (created if needed; removed
// again if nothing could be written).
void write_scene(const std::filesystem::path& out_dir, const ExperimentSpec& spec, const SceneResult& scene);

// Human-readable lines for the terminal.
std::string scene_summary(const ExperimentSpec& spec, const SceneResult& scene);

}  // namespace binpick
