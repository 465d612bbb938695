#include "bench/experiments/sim_source.hpp"

#include "pipeline/types/rng.hpp"

namespace binpick {

SimSource::SimSource(const ExperimentSpec& spec, const ExperimentModels& models, int scenes, int frames_per_scene)
    : spec_(spec), models_(models), scenes_(scenes), frames_per_scene_(frames_per_scene),
      sensor_(std::make_unique<sensor::ToFSensor>(spec.sensor)) {
  scene::check_camera_sees_bin(spec.sensor.camera, experiment_T_world_cam(spec), spec.bin);
  check_looks_see_bin(spec, models.models.size(), scenes);
}

uint64_t SimSource::scene_seed() const { return mix_seed(spec_.seed, static_cast<uint64_t>(scene_)); }

void SimSource::start_scene(int s) {
  world_.reset();
  scene_ = s;
  frame_ = -1;
  pending_pick_ = -1;
  pile_ = std::make_unique<physics::Pile>(spec_.bin, spec_.physics, models_.models);
  pile_->drop(models_.drop_order, scene_seed());
  world_ = std::make_unique<LookedWorld>(*pile_, *sensor_, scene_look(spec_, models_.models.size(), scene_seed()));
}

scene::RenderedFrame SimSource::render(uint64_t seed) { return world_->world().render(seed); }

bool SimSource::next(Frame& frame, scene::FrameGroundTruth& gt) {
  if (scene_ < 0 || frame_ + 1 >= frames_per_scene_ || (frame_ >= 0 && pending_pick_ < 0)) {
    if (scene_ + 1 >= scenes_) return false;
    start_scene(scene_ + 1);
  } else if (pending_pick_ >= 0) {
    pile_->remove(pending_pick_);
  }
  ++frame_;
  scene::RenderedFrame f = world_->world().render(mix_seed(scene_seed(), static_cast<uint64_t>(frame_) + 1));
  frame = f.sensor.frame;
  frame.source_id = "sim:" + spec_.name + "/" + std::to_string(scene_) + "/" + std::to_string(frame_);
  gt = std::move(f.gt);
  // The pick before the next frame: a random topmost object in the bin.
  std::vector<int> pickable;
  for (const auto& o : pile_->objects())
    for (const auto& g : gt.objects)
      if (g.id == o.id && g.topmost && o.in_bin) pickable.push_back(o.id);
  Rng rng(mix_seed(scene_seed(), 100000 + static_cast<uint64_t>(frame_)));
  pending_pick_ = pickable.empty() ? -1 : pickable[static_cast<size_t>(rng.uniform() * pickable.size())];
  return true;
}

}  // namespace binpick
