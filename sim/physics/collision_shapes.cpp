// Convex decompositions of object models. HACD (Bullet extras) appears only here.
#include <HACD/hacdHACD.h>

#include <cmath>

#include "pipeline/types/error.hpp"
#include "sim/physics/pile.hpp"

namespace binpick::physics {
namespace {

// One prism per angular sector [t0, t1]. The hole side is a chord whose ends
// lie at r_v = 2 r / (1 + cos(pi/n)), just outside the hole, so the chord's
// middle cuts into the hole by as much as its ends leave open:
// r (1 - cos) / (1 + cos) either way (<= 0.3 mm, see ring_collision_pieces).
// The outer side follows the boundary (n-gon corners included).
std::vector<std::vector<Eigen::Vector3d>> ring_sectors(const RingParams& p, int pieces) {
  std::vector<std::vector<Eigen::Vector3d>> out;
  const double h2 = p.height_mm / 2;
  const double r_in = p.inner_mm / (1 + std::cos(M_PI / pieces));
  const int per_piece = std::max(2, (ring_segments(p) + pieces - 1) / pieces);
  for (int k = 0; k < pieces; ++k) {
    const double t0 = 2 * M_PI * k / pieces, t1 = 2 * M_PI * (k + 1) / pieces;
    std::vector<double> angles;
    for (int i = 0; i <= per_piece; ++i) angles.push_back(t0 + (t1 - t0) * i / per_piece);
    if (p.sides > 0)  // corners strictly inside the sector
      for (int c = 0; c < p.sides; ++c) {
        const double tc = 2 * M_PI * c / p.sides;
        if (tc > t0 + 1e-9 && tc < t1 - 1e-9) angles.push_back(tc);
      }
    std::vector<Eigen::Vector3d> pts;
    for (double t : angles) {
      const double r = ring_outer_radius(p, t);
      for (double z : {-h2, h2}) pts.emplace_back(r * std::cos(t), r * std::sin(t), z);
    }
    for (double t : {t0, t1})
      for (double z : {-h2, h2}) pts.emplace_back(r_in * std::cos(t), r_in * std::sin(t), z);
    out.push_back(std::move(pts));
  }
  return out;
}

std::vector<std::vector<Eigen::Vector3d>> hacd_pieces(const ObjectModel& m) {
  std::vector<HACD::Vec3<HACD::Real>> points;
  std::vector<HACD::Vec3<long>> triangles;
  for (const auto& v : m.mesh.vertices) points.emplace_back(v.x(), v.y(), v.z());
  for (const auto& f : m.mesh.faces) triangles.emplace_back(f[0], f[1], f[2]);
  HACD::HACD hacd;
  hacd.SetPoints(points.data());
  hacd.SetNPoints(points.size());
  hacd.SetTriangles(triangles.data());
  hacd.SetNTriangles(triangles.size());
  // Settings of Bullet's ConvexDecomposition demo; concavity is in mesh units
  // (mm), so 1 % of the diameter keeps holes and notches open.
  hacd.SetCompacityWeight(0.1);
  hacd.SetVolumeWeight(0.0);
  hacd.SetNClusters(std::max(2, m.collision_pieces));
  hacd.SetNVerticesPerCH(32);
  hacd.SetConcavity(0.01 * m.diameter_mm);
  hacd.SetAddExtraDistPoints(true);
  hacd.SetAddNeighboursDistPoints(false);
  hacd.SetAddFacesPoints(true);
  if (!hacd.Compute())
    throw make_error(m.mesh_path.string(), "HACD convex decomposition failed",
                     "Check that the mesh is closed and manifold");
  std::vector<std::vector<Eigen::Vector3d>> out;
  for (size_t c = 0; c < hacd.GetNClusters(); ++c) {
    const size_t np = hacd.GetNPointsCH(c), nt = hacd.GetNTrianglesCH(c);
    std::vector<HACD::Vec3<HACD::Real>> ch_pts(np);
    std::vector<HACD::Vec3<long>> ch_tris(nt);
    hacd.GetCH(c, ch_pts.data(), ch_tris.data());
    std::vector<Eigen::Vector3d> pts;
    for (const auto& q : ch_pts) pts.emplace_back(q.X(), q.Y(), q.Z());
    if (pts.size() >= 4) out.push_back(std::move(pts));
  }
  return out;
}

}  // namespace

std::vector<std::vector<Eigen::Vector3d>> convex_pieces(const ObjectModel& m) {
  switch (m.collision) {
    case CollisionMethod::RingSectors:
      if (!m.ring) throw make_error(m.yaml_path.string(), "ring_sectors needs a ring shape", "");
      return ring_sectors(*m.ring, m.collision_pieces > 0 ? m.collision_pieces : ring_collision_pieces(*m.ring));
    case CollisionMethod::ConvexHull:
      return {m.mesh.vertices};
    case CollisionMethod::Hacd:
      return hacd_pieces(m);
  }
  return {};
}

}  // namespace binpick::physics
