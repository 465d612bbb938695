#include "sim/scene/world.hpp"

#include <sstream>

#include "pipeline/types/error.hpp"

namespace binpick::scene {

void check_camera_sees_bin(const CameraModel& camera, const Isometry3& T_world_cam, const physics::BinSpec& b) {
  const Isometry3 T_cam_world = T_world_cam.inverse();
  for (int k = 0; k < 5; ++k) {
    const Eigen::Vector3d w = k == 4 ? Eigen::Vector3d::Zero()
                                     : Eigen::Vector3d(k & 1 ? b.inner_x_mm / 2 : -b.inner_x_mm / 2,
                                                       k & 2 ? b.inner_y_mm / 2 : -b.inner_y_mm / 2, 0);
    const Eigen::Vector3d c = T_cam_world * w;
    std::ostringstream where;
    where << "bin floor point (" << w.x() << ", " << w.y() << ", " << w.z() << ") mm";
    if (c.z() <= 0)
      throw make_error("camera", "the camera looks away from the bin: the " + where.str() + " is behind it",
                       "Point camera.look_at_mm at the bin or remove the camera section for the default view");
    const Eigen::Vector2d px = camera.project(c);
    if (px.x() < 0 || px.y() < 0 || px.x() > camera.width - 1 || px.y() > camera.height - 1)
      throw make_error("camera", "the camera looks away from the bin: the " + where.str() +
                                     " is outside the image (pixel " + std::to_string(px.x()) + ", " +
                                     std::to_string(px.y()) + ")",
                       "Move the camera back or aim it at the bin centre");
  }
}

SimWorld::SimWorld(const physics::Pile& pile, const sensor::ToFSensor& sensor, const Isometry3& T_world_cam,
                   double bin_ir_albedo, const std::vector<double>& model_albedo_scale)
    : pile_(pile), sensor_(sensor), T_world_cam_(T_world_cam) {
  const auto& b = pile.bin();
  check_camera_sees_bin(sensor.params().camera, T_world_cam, b);
  if (!model_albedo_scale.empty() && model_albedo_scale.size() != pile.models().size())
    throw make_error("SimWorld", "one albedo scale per model is needed", "internal use: please report it");
  std::vector<const Mesh*> meshes;
  std::vector<float> albedo;
  for (size_t i = 0; i < pile.models().size(); ++i) {
    const auto& m = pile.models()[i];
    meshes.push_back(&m.mesh);
    const double scale = model_albedo_scale.empty() ? 1.0 : model_albedo_scale[i];
    albedo.push_back(static_cast<float>(scale == 1.0 ? m.ir_albedo : std::min(1.0, m.ir_albedo * scale)));
    double r = 0;
    for (const auto& v : m.mesh.vertices) r = std::max(r, v.norm());
    bound_radius_mm_.push_back(r);
  }
  scene_ = std::make_unique<render::RayScene>(meshes, albedo);
  scene_->add_static_mesh(
      render::bin_mesh(b.inner_x_mm, b.inner_y_mm, b.wall_height_mm, b.wall_thickness_mm, b.floor_thickness_mm),
      static_cast<float>(bin_ir_albedo));
}

RenderedFrame SimWorld::render(uint64_t seed) {
  const auto objects = pile_.objects();
  std::vector<render::Instance> instances;
  std::vector<GtObjectInput> gt_in;
  for (const auto& o : objects) {
    instances.push_back({o.id, o.model_index, o.T_world_obj});
    gt_in.push_back({o.id, o.model_index, o.class_name, o.T_world_obj, bound_radius_mm_[o.model_index]});
  }
  scene_->set_instances(instances);
  RenderedFrame f;
  f.sensor = sensor_.capture(*scene_, T_world_cam_, seed);
  f.gt = compute_ground_truth(*scene_, sensor_, T_world_cam_, gt_in, f.sensor.ids,
                              f.sensor.frame.depth_mm);
  return f;
}

}  // namespace binpick::scene
