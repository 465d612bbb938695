#pragma once
// SimSource: frames from simulated piles, with their exact ground truth.
// Scene s is the experiment's pile dropped with seed mix_seed(run seed, s);
// its frames follow a pick sequence: after each frame one topmost object in
// the bin (seeded choice) is removed and the rest re-settle, as in
// `binpick dataset --frames-per-scene`. The pick loop (bench) drives picks
// itself through pile() and render().
#include <memory>

#include "bench/experiments/render_job.hpp"

namespace binpick {

class SimSource {
 public:
  SimSource(const ExperimentSpec& spec, const ExperimentModels& models, int scenes, int frames_per_scene);
  // The next frame and its ground truth; false after the last one.
  bool next(Frame& frame, scene::FrameGroundTruth& gt);
  int scene_index() const { return scene_; }
  int frame_index() const { return frame_; }  // of the frame last returned

  // For callers that pick themselves: start scene s, render its current state.
  void start_scene(int s);
  scene::RenderedFrame render(uint64_t seed);
  physics::Pile& pile() { return *pile_; }
  uint64_t scene_seed() const;

 private:
  const ExperimentSpec& spec_;
  const ExperimentModels& models_;
  int scenes_, frames_per_scene_;
  int scene_ = -1, frame_ = -1;
  int pending_pick_ = -1;
  std::unique_ptr<sensor::ToFSensor> sensor_;
  std::unique_ptr<physics::Pile> pile_;
  std::unique_ptr<LookedWorld> world_;  // the scene under its look (randomize:)
};

}  // namespace binpick
