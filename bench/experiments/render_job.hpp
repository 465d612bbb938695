#pragma once
// `binpick render`: drop an experiment's pile, render one Kinect v2 frame
// with exact ground truth, and write depth / IR / mask PNGs (colour-mapped
// for people) plus gt.json.
#include <filesystem>

#include "bench/experiments/scene_job.hpp"
#include "sim/scene/world.hpp"

namespace binpick {

// The experiment's camera pose, or the default straight-down view.
Isometry3 experiment_T_world_cam(const ExperimentSpec& spec);

// One scene's draw of the config's `randomize:` (RandomizeSpec), from the
// scene's seed alone, so that shards, --jobs and every command draw the
// same. Unset, it is the config's camera, albedos and noise exactly, and
// nothing is drawn.
struct SceneLook {
  Isometry3 T_world_cam = Isometry3::Identity();
  Eigen::Vector3d camera_offset_mm = Eigen::Vector3d::Zero();     // world axes
  Eigen::Vector3d camera_rotation_deg = Eigen::Vector3d::Zero();  // about the camera's x, y, z
  std::vector<double> model_albedo_scale;  // one per model
  double bin_albedo_scale = 1, bin_ir_albedo = 0;
  double noise_scale = 1;
};
SceneLook scene_look(const ExperimentSpec& spec, size_t model_count, uint64_t scene_seed);
// Throws binpick::Error, naming the scene and its draw, if the camera of
// any of the first `scenes` scenes (seeds mix_seed(spec.seed, s)) loses
// the bin: a command calls it before it writes anything.
void check_looks_see_bin(const ExperimentSpec& spec, size_t model_count, int scenes);

// A scene's world under its look: the run's sensor, or, where the look
// scales the noise, a sensor of the scene's own on the run's ray table.
class LookedWorld {
 public:
  LookedWorld(const physics::Pile& pile, const sensor::ToFSensor& run_sensor, const SceneLook& look);
  scene::SimWorld& world() { return *world_; }

 private:
  std::unique_ptr<sensor::ToFSensor> own_;  // before world_, which refers to it
  std::unique_ptr<scene::SimWorld> world_;
};

struct RenderResult {
  SceneResult scene;
  std::unique_ptr<sensor::ToFSensor> sensor;  // before `world`, which refers to it
  std::unique_ptr<scene::SimWorld> world;
  scene::RenderedFrame frame;
  double render_wall_s = 0;
};

RenderResult run_render(const ExperimentSpec& spec, const ExperimentModels& models, uint64_t seed,
                        const DropProgressFn& on_progress = {});

std::string frame_gt_json(const ExperimentSpec& spec, const RenderResult& r);
void write_render(const std::filesystem::path& out_dir, const ExperimentSpec& spec, const RenderResult& r);

}  // namespace binpick
