#pragma once
// Ray casting against the bin and the pile. Embree appears only in
// sim/render/*.cpp; this header speaks mm, Eigen and plain structs.
#include <Eigen/Core>
#include <memory>
#include <vector>

#include "pipeline/model/mesh.hpp"
#include "pipeline/types/camera.hpp"
#include "pipeline/types/pose.hpp"

namespace binpick::render {

constexpr int kNoHit = -2;     // the ray left the scene
constexpr int kStaticHit = -1; // the bin, the table: anything that is not an object

struct Hit {
  float t = 0;        // ray parameter; with camera rays of unit z this is the depth Z (mm)
  float dist_mm = 0;  // distance from the ray origin (mm)
  Eigen::Vector3f normal_world = Eigen::Vector3f::Zero();  // unit, facing the ray origin
  int object_id = kNoHit;
  float albedo = 0;
};

// One object instance in the pile.
struct Instance {
  int id;
  int model_index;
  Isometry3 T_world_obj;
};

class RayScene {
 public:
  // One shared Embree mesh per model; objects are instances of it.
  explicit RayScene(const std::vector<const Mesh*>& models, const std::vector<float>& model_albedo);
  ~RayScene();
  RayScene(const RayScene&) = delete;
  RayScene& operator=(const RayScene&) = delete;

  // Static geometry in world coordinates (bin walls, floor, table).
  void add_static_mesh(const Mesh& mesh_world, float albedo);

  // Makes the scene hold exactly these instances. Only what changed is
  // touched: new ids are attached, missing ids detached, moved ones get a
  // new transform; the BVH is then recommitted once.
  void set_instances(const std::vector<Instance>& instances);

  // Nearest hit along org + t dir, t in (t_min, inf).
  Hit cast(const Eigen::Vector3f& org_world, const Eigen::Vector3f& dir_world, float t_min = 0) const;
  // Nearest hit on one object alone (amodal masks).
  Hit cast_object(int id, const Eigen::Vector3f& org_world, const Eigen::Vector3f& dir_world) const;
  // Batched nearest hits (Embree streams); out.size() == dirs.size().
  void cast_many(const Eigen::Vector3f& org_world, const std::vector<Eigen::Vector3f>& dirs_world,
                 std::vector<Hit>& out) const;

  int instance_count() const;
  int commits() const;  // how many times the top-level BVH was rebuilt (tests)

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Closed box meshes in world coordinates for a bin with these dimensions
// (origin at the centre of the floor's top surface, z up), plus a table plane
// under it (a large thin box).
Mesh bin_mesh(double inner_x_mm, double inner_y_mm, double wall_height_mm, double wall_thickness_mm,
              double floor_thickness_mm);

}  // namespace binpick::render
