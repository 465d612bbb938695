#pragma once
// An object model: assets/objects/NAME/{object.yaml, mesh}. object.yaml holds
// the class name, diameter and symmetries in BOP form, the IR material and
// the physics (mass, friction, restitution, collision decomposition).
#include <Eigen/Core>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/model/mesh.hpp"
#include "pipeline/model/ring.hpp"

namespace binpick {

// BOP models_info.json symmetry forms (bop_toolkit misc.get_symmetry_transformations).
struct ContinuousSymmetry {
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d offset_mm = Eigen::Vector3d::Zero();  // a point on the axis
};
struct Symmetries {
  std::vector<Eigen::Matrix4d> discrete;  // excludes the identity; translation in mm
  std::vector<ContinuousSymmetry> continuous;
};

// A declared symmetry that does not map a mesh onto itself: which list and
// entry, and how far it moves the mesh (symmetry_error_mm).
struct SymmetryMismatch {
  bool continuous = false;  // symmetries_continuous, else symmetries_discrete
  size_t index = 0;
  double error_mm = 0;
};
// The entries of `s` that move `mesh` off itself by more than tol_mm. A
// continuous one is tried at 1, 2.5 and 4 rad (no multiple of any n-fold
// step up to 64) and reports the worst.
std::vector<SymmetryMismatch> symmetries_off_mesh(const Mesh& mesh, const Symmetries& s, double tol_mm);

// How the physics builds the collision shape. A plain convex hull fills a
// ring's hole, so it is only allowed for meshes that are convex.
enum class CollisionMethod { RingSectors, Hacd, ConvexHull };

struct ObjectModel {
  std::string class_name;
  std::filesystem::path yaml_path;
  std::filesystem::path mesh_path;
  Mesh mesh;
  std::optional<RingParams> ring;  // set for generated rings
  double diameter_mm = 0;
  double volume_mm3 = 0;
  Symmetries symmetries;
  double ir_albedo = 0.5;
  double density_g_cm3 = 1.0;
  double mass_g = 0;
  double friction = 0.5;
  double restitution = 0.1;
  CollisionMethod collision = CollisionMethod::Hacd;
  int collision_pieces = 0;  // ring sectors, or HACD's minimum cluster count; 0 = auto
};

// Symmetries derived from the ring's shape: an n-gon ring is n-fold about z
// plus a flip (the dihedral group D_n, identity excluded); a round ring is
// continuous about z plus a flip.
Symmetries ring_symmetries(const RingParams& p);

// Ring sectors so that the hole's boundary is within 0.3 mm (a multiple of sides).
int ring_collision_pieces(const RingParams& p);

struct RingMaterial {
  double ir_albedo = 0.55;      // matte machined steel at 850 nm (assumed)
  double density_g_cm3 = 7.85;  // steel
  double friction = 0.5;
  double restitution = 0.1;
};

// A complete model for a generated ring (mesh, symmetries, mass, ...).
ObjectModel make_ring_model(const std::string& class_name, const RingParams& p,
                            const RingMaterial& material = {});

// object.yaml text for a model; `command` is written at the top.
std::string object_yaml(const ObjectModel& model, const std::string& mesh_file, const std::string& command);

// Loads NAME/object.yaml (a folder or the yaml itself) and its mesh. Every
// error names the file and, for object.yaml, the key path.
ObjectModel load_object_model(const std::filesystem::path& dir_or_yaml);

}  // namespace binpick
