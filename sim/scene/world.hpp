#pragma once
// A pile seen by the sensor: the built world that makes frames with exact
// ground truth. Between picks only the instances that moved are updated.
#include <memory>

#include "sim/physics/pile.hpp"
#include "sim/render/ray_scene.hpp"
#include "sim/scene/ground_truth.hpp"
#include "sim/sensor/tof_sensor.hpp"

namespace binpick::scene {

struct RenderedFrame {
  sensor::SensorFrame sensor;
  FrameGroundTruth gt;
};

// Throws binpick::Error if the camera does not see the bin floor (every
// corner and the centre in front of the camera and inside the image).
void check_camera_sees_bin(const CameraModel& camera, const Isometry3& T_world_cam, const physics::BinSpec& bin);

class SimWorld {
 public:
  // `sensor` is shared across scenes (its per-pixel ray table is costly to
  // build) and must outlive the world. Throws if the camera misses the bin.
  // `model_albedo_scale`, one per model of the pile (empty: all 1), scales
  // each model's IR albedo, capped at 1 (a dataset's randomized look).
  SimWorld(const physics::Pile& pile, const sensor::ToFSensor& sensor, const Isometry3& T_world_cam,
           double bin_ir_albedo, const std::vector<double>& model_albedo_scale = {});
  // Syncs the ray-casting scene with the pile, then renders one frame.
  RenderedFrame render(uint64_t seed);

  const Isometry3& T_world_cam() const { return T_world_cam_; }
  const render::RayScene& ray_scene() const { return *scene_; }
  const sensor::ToFSensor& sensor() const { return sensor_; }

 private:
  const physics::Pile& pile_;
  const sensor::ToFSensor& sensor_;
  Isometry3 T_world_cam_;
  std::unique_ptr<render::RayScene> scene_;
  std::vector<double> bound_radius_mm_;
};

}  // namespace binpick::scene
