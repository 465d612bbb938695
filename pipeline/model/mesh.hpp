#pragma once
// Triangle meshes in millimetres, and the geometric facts binpick needs from
// them: volume and inertia (physics), diameter (BOP), watertightness (tests).
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/types/pose.hpp"

namespace binpick {

struct Mesh {
  std::vector<Eigen::Vector3d> vertices;  // mm, object frame
  std::vector<Eigen::Vector3i> faces;     // counter-clockwise seen from outside
};

struct MassProperties {
  double volume_mm3 = 0;
  Eigen::Vector3d centroid_mm = Eigen::Vector3d::Zero();
  // Inertia tensor about the centroid for unit density (mm^5); multiply by
  // density to get mass * mm^2.
  Eigen::Matrix3d inertia_unit_density = Eigen::Matrix3d::Zero();
};

// Exact for a closed, consistently oriented mesh (signed tetrahedra).
MassProperties mass_properties(const Mesh& mesh);

// BOP's diameter: the largest distance between any two vertices (exact).
double mesh_diameter(const Mesh& mesh);

Eigen::AlignedBox3d mesh_bbox(const Mesh& mesh);
double mesh_area(const Mesh& mesh);

// Every edge is shared by exactly two faces with opposite orientation.
bool is_watertight(const Mesh& mesh);

Mesh transformed(const Mesh& mesh, const Isometry3& T_b_a);

// How far T moves the mesh off itself: the largest distance (mm) from a
// vertex, moved by T, to the mesh's surface, over every k-th vertex (at most
// `samples` of them). 0 when T is a symmetry of the mesh; a declared
// symmetry that is not one makes every symmetry-aware error wrong.
double symmetry_error_mm(const Mesh& mesh, const Isometry3& T, int samples = 128);

// Closed axis-aligned box [lo, hi] (12 triangles, outward).
Mesh make_box_mesh(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi);
// Appends b's vertices and faces to a.
void append(Mesh& a, const Mesh& b);

// Throws binpick::Error naming `source` if the mesh is empty, has
// non-finite vertices or bad indices, is degenerate, is absurdly large
// (> 10 m), or is under 1 mm across (a part exported in metres).
void validate_mesh(const Mesh& mesh, const std::string& source);

// Reads PLY / STL / OBJ (anything assimp reads), scales its vertices by
// `to_mm` (1000 for a file in metres) and validates it.
Mesh load_mesh(const std::filesystem::path& file, double to_mm = 1.0);

// ASCII PLY as BOP models use (x y z float, vertex_indices), deterministic.
std::string mesh_to_ply(const Mesh& mesh, const std::string& comment);

}  // namespace binpick
