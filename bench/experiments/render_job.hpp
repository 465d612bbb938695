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
