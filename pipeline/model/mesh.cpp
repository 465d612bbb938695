#include "pipeline/model/mesh.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <numeric>

#include "pipeline/types/error.hpp"
#include "pipeline/types/triangle.hpp"

namespace binpick {

MassProperties mass_properties(const Mesh& mesh) {
  // Signed tetrahedra from the origin; second moments with the standard
  // closed form for a tetrahedron (Tonon 2004, covariance form).
  double volume = 0;
  Eigen::Vector3d first = Eigen::Vector3d::Zero();
  Eigen::Matrix3d second = Eigen::Matrix3d::Zero();  // integral of x x^T dV
  const Eigen::Matrix3d canonical = (Eigen::Matrix3d() << 2, 1, 1, 1, 2, 1, 1, 1, 2).finished() / 120.0;
  for (const auto& f : mesh.faces) {
    Eigen::Matrix3d A;
    A.col(0) = mesh.vertices[f[0]];
    A.col(1) = mesh.vertices[f[1]];
    A.col(2) = mesh.vertices[f[2]];
    const double det = A.determinant();
    volume += det / 6.0;
    first += det / 24.0 * (A.col(0) + A.col(1) + A.col(2));
    second += det * A * canonical * A.transpose();
  }
  MassProperties mp;
  mp.volume_mm3 = volume;
  if (std::abs(volume) < 1e-12) return mp;
  mp.centroid_mm = first / volume;
  // Covariance about the centroid, then inertia I = tr(C) * Id - C.
  const Eigen::Matrix3d C = second - volume * mp.centroid_mm * mp.centroid_mm.transpose();
  mp.inertia_unit_density = C.trace() * Eigen::Matrix3d::Identity() - C;
  return mp;
}

double mesh_diameter(const Mesh& mesh) {
  const auto& v = mesh.vertices;
  if (v.size() < 2) return 0;
  // Exact all-pairs maximum with pruning: sort by distance from the centroid;
  // a pair can beat `best` only if r_i + r_j > best.
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& p : v) c += p;
  c /= static_cast<double>(v.size());
  std::vector<size_t> order(v.size());
  std::iota(order.begin(), order.end(), 0);
  std::vector<double> r(v.size());
  for (size_t i = 0; i < v.size(); ++i) r[i] = (v[i] - c).norm();
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return r[a] > r[b]; });
  double best2 = 0, best = 0;
  for (size_t a = 0; a < order.size(); ++a) {
    const size_t i = order[a];
    if (2 * r[i] <= best) break;
    for (size_t b = a + 1; b < order.size(); ++b) {
      const size_t j = order[b];
      if (r[i] + r[j] <= best) break;
      const double d2 = (v[i] - v[j]).squaredNorm();
      if (d2 > best2) {
        best2 = d2;
        best = std::sqrt(d2);
      }
    }
  }
  return best;
}

Eigen::AlignedBox3d mesh_bbox(const Mesh& mesh) {
  Eigen::AlignedBox3d box;
  for (const auto& p : mesh.vertices) box.extend(p);
  return box;
}

double mesh_area(const Mesh& mesh) {
  double area = 0;
  for (const auto& f : mesh.faces)
    area += 0.5 * (mesh.vertices[f[1]] - mesh.vertices[f[0]])
                      .cross(mesh.vertices[f[2]] - mesh.vertices[f[0]])
                      .norm();
  return area;
}

bool is_watertight(const Mesh& mesh) {
  std::map<std::pair<int, int>, int> directed;
  for (const auto& f : mesh.faces)
    for (int k = 0; k < 3; ++k) ++directed[{f[k], f[(k + 1) % 3]}];
  for (const auto& [edge, count] : directed) {
    if (count != 1) return false;
    auto it = directed.find({edge.second, edge.first});
    if (it == directed.end() || it->second != 1) return false;
  }
  return !mesh.faces.empty();
}

Mesh transformed(const Mesh& mesh, const Isometry3& T_b_a) {
  Mesh out = mesh;
  for (auto& p : out.vertices) p = T_b_a * p;
  return out;
}

double symmetry_error_mm(const Mesh& mesh, const Isometry3& T, int samples) {
  const size_t n = mesh.vertices.size();
  if (n == 0 || mesh.faces.empty()) return 0;
  std::vector<Eigen::AlignedBox3d> boxes;
  boxes.reserve(mesh.faces.size());
  for (const auto& f : mesh.faces) {
    Eigen::AlignedBox3d b(mesh.vertices[f[0]]);
    b.extend(mesh.vertices[f[1]]).extend(mesh.vertices[f[2]]);
    boxes.push_back(b);
  }
  const size_t step = std::max<size_t>(1, (n + samples - 1) / std::max(1, samples));
  double worst = 0;
  for (size_t i = 0; i < n; i += step) {
    const Eigen::Vector3d p = T * mesh.vertices[i];
    double best2 = std::numeric_limits<double>::infinity();
    for (size_t k = 0; k < mesh.faces.size(); ++k) {
      if (boxes[k].squaredExteriorDistance(p) >= best2) continue;  // this face cannot be nearer
      const auto& f = mesh.faces[k];
      best2 = std::min(best2, (closest_on_triangle(p, mesh.vertices[f[0]], mesh.vertices[f[1]], mesh.vertices[f[2]]) - p)
                                  .squaredNorm());
    }
    worst = std::max(worst, std::sqrt(best2));
  }
  return worst;
}

Mesh make_box_mesh(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  Mesh m;
  for (int i = 0; i < 8; ++i)
    m.vertices.emplace_back(i & 1 ? hi.x() : lo.x(), i & 2 ? hi.y() : lo.y(), i & 4 ? hi.z() : lo.z());
  // Quads counter-clockwise seen from outside: -z, +z, -y, +y, -x, +x.
  const int q[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& f : q) {
    m.faces.emplace_back(f[0], f[1], f[2]);
    m.faces.emplace_back(f[0], f[2], f[3]);
  }
  return m;
}

void append(Mesh& a, const Mesh& b) {
  const int base = static_cast<int>(a.vertices.size());
  a.vertices.insert(a.vertices.end(), b.vertices.begin(), b.vertices.end());
  for (const auto& f : b.faces) a.faces.emplace_back(f + Eigen::Vector3i::Constant(base));
}

void validate_mesh(const Mesh& mesh, const std::string& source) {
  if (mesh.vertices.empty() || mesh.faces.empty())
    throw make_error(source, "mesh is empty (no vertices or no faces)",
                     "Export the part as a closed triangle mesh (PLY, STL or OBJ)");
  for (size_t i = 0; i < mesh.vertices.size(); ++i)
    if (!mesh.vertices[i].allFinite())
      throw make_error(source, "vertex " + std::to_string(i) + " is not finite (NaN or Inf)",
                       "Repair or re-export the mesh");
  const int n = static_cast<int>(mesh.vertices.size());
  for (size_t i = 0; i < mesh.faces.size(); ++i)
    for (int k = 0; k < 3; ++k)
      if (mesh.faces[i][k] < 0 || mesh.faces[i][k] >= n)
        throw make_error(source, "face " + std::to_string(i) + " refers to a missing vertex",
                         "Repair or re-export the mesh");
  const Eigen::Vector3d size = mesh_bbox(mesh).sizes();
  if (size.maxCoeff() > 10000.0)
    throw make_error(source, "mesh is absurdly large: " + std::to_string(size.maxCoeff()) +
                                 " mm across (over 10 m)",
                     "binpick meshes are in millimetres; rescale the part");
  // A part exported in metres reads 1000 times too small, and loaded
  // without a word as a speck under one Kinect pixel.
  if (size.maxCoeff() < 1.0)
    throw make_error(source, "mesh is only " + std::to_string(size.maxCoeff()) + " mm across: too small to pick",
                     "binpick meshes are in millimetres, as BOP's are; for a mesh exported in metres set "
                     "`mesh_units: m` in its object.yaml");
  if (size.minCoeff() < 1e-3 || mesh_area(mesh) < 1e-6)
    throw make_error(source, "mesh is degenerate (flat or zero area, extent " +
                                 std::to_string(size.minCoeff()) + " mm)",
                     "Use a closed solid mesh in millimetres");
  if (std::abs(mass_properties(mesh).volume_mm3) < 1e-6)
    throw make_error(source, "mesh encloses no volume", "Use a closed solid mesh in millimetres");
}

std::string mesh_to_ply(const Mesh& mesh, const std::string& comment) {
  std::string out;
  out += "ply\nformat ascii 1.0\n";
  if (!comment.empty()) out += "comment " + comment + "\n";
  out += "element vertex " + std::to_string(mesh.vertices.size()) + "\n";
  out += "property float x\nproperty float y\nproperty float z\n";
  out += "element face " + std::to_string(mesh.faces.size()) + "\n";
  out += "property list uchar int vertex_indices\nend_header\n";
  char buf[128];
  for (const auto& p : mesh.vertices) {
    // 1e-6 mm is far below any use; clean "-0.000000" to keep files stable.
    auto clean = [](double x) { return std::abs(x) < 5e-7 ? 0.0 : x; };
    std::snprintf(buf, sizeof(buf), "%.6f %.6f %.6f\n", clean(p.x()), clean(p.y()), clean(p.z()));
    out += buf;
  }
  for (const auto& f : mesh.faces) {
    std::snprintf(buf, sizeof(buf), "3 %d %d %d\n", f[0], f[1], f[2]);
    out += buf;
  }
  return out;
}

}  // namespace binpick
