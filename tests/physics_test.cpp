// The pile (sim/physics): known resting poses, an open hole, piles without
// interpenetration, determinism, and remove + re-settle.
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <vector>

#include "bench/experiments/scene_job.hpp"
#include "pipeline/types/error.hpp"
#include "sim/physics/pile.hpp"

using namespace binpick;
using namespace binpick::physics;

namespace {

const RingParams kHex{45, 30, 5, 6, 0};
const RingParams kCircular{70, 55, 10, 0, 0};

Isometry3 pose(double x, double y, double z, double tilt_deg = 0, double yaw_deg = 0) {
  Isometry3 T = Isometry3::Identity();
  T.linear() = (Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitZ()) *
                Eigen::AngleAxisd(tilt_deg * M_PI / 180, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

double tilt_deg(const Isometry3& T) { return z_axis_angle(T.linear(), Eigen::Matrix3d::Identity()) * 180 / M_PI; }

// How deep a point (ring frame, mm) lies inside the ideal ring solid; <= 0 outside.
double depth_inside_ring(const RingParams& p, const Eigen::Vector3d& q) {
  const double rho = q.head<2>().norm();
  double outer;
  if (p.sides == 0) {
    outer = p.outer_mm / 2 - rho;
  } else {  // distance to the nearest flat of the n-gon (corners at k * 2 pi / n)
    double best = -1e9;
    for (int k = 0; k < p.sides; ++k) {
      const double a = 2 * M_PI * (k + 0.5) / p.sides;
      best = std::max(best, q.x() * std::cos(a) + q.y() * std::sin(a));
    }
    outer = p.outer_mm / 2 - best;
  }
  return std::min({p.height_mm / 2 - std::abs(q.z()), rho - p.inner_mm / 2, outer});
}

// Largest penetration between any two rings, from dense surface samples of
// one tested against the other's exact solid (independent of Bullet).
double max_ring_penetration_mm(const std::vector<ObjectState>& objs, const std::vector<ObjectModel>& models) {
  double worst = 0;
  for (const auto& a : objs)
    for (const auto& b : objs) {
      if (a.id == b.id) continue;
      const double reach = (models[a.model_index].diameter_mm + models[b.model_index].diameter_mm) / 2;
      if ((a.T_world_obj.translation() - b.T_world_obj.translation()).norm() > reach) continue;
      const Mesh& mesh = models[a.model_index].mesh;
      const Isometry3 T_b_a = b.T_world_obj.inverse() * a.T_world_obj;
      for (const auto& f : mesh.faces)
        for (double u : {0.0, 0.25, 0.5, 0.75, 1.0})
          for (double v = 0; u + v <= 1.0 + 1e-9; v += 0.25) {
            const Eigen::Vector3d p = mesh.vertices[f[0]] + u * (mesh.vertices[f[1]] - mesh.vertices[f[0]]) +
                                      v * (mesh.vertices[f[2]] - mesh.vertices[f[0]]);
            worst = std::max(worst, depth_inside_ring(*models[b.model_index].ring, T_b_a * p));
          }
    }
  return worst;
}

std::vector<ObjectModel> one(const RingParams& p, const std::string& name) { return {make_ring_model(name, p)}; }

}  // namespace

namespace binpick {
void PrintTo(const RingParams& p, std::ostream* os) { *os << "ring " << p.outer_mm << "/" << p.inner_mm << "/" << p.height_mm << " sides " << p.sides; }
}  // namespace binpick

class SingleRing : public ::testing::TestWithParam<RingParams> {};

TEST_P(SingleRing, RestsFlatAtHalfHeight) {
  const RingParams p = GetParam();
  Pile pile(BinSpec{}, PhysicsParams{}, one(p, "ring"));
  pile.place(0, pose(10, -5, p.height_mm / 2 + 15, 4.0, 17));  // dropped from 15 mm, slightly tilted
  const SettleReport r = pile.settle();
  ASSERT_TRUE(r.settled);
  const ObjectState o = pile.objects().at(0);
  EXPECT_NEAR(o.T_world_obj.translation().z(), p.height_mm / 2, 0.2);
  EXPECT_LT(tilt_deg(o.T_world_obj), 1.0);
  EXPECT_TRUE(o.at_rest);
  EXPECT_TRUE(o.in_bin);
  // Neither sinks nor jitters: another second changes nothing measurable.
  pile.simulate(1.0);
  const ObjectState later = pile.objects().at(0);
  EXPECT_LT((later.T_world_obj.translation() - o.T_world_obj.translation()).norm(), 0.05);
  EXPECT_NEAR(later.T_world_obj.translation().z(), p.height_mm / 2, 0.2);
}

INSTANTIATE_TEST_SUITE_P(PaperRings, SingleRing, ::testing::Values(kHex, kCircular),
                         [](const auto& info) { return info.param.sides == 6 ? "Hex" : "Circular"; });

// A ring dropped centred over a peg thinner than its hole slides down over it.
// The control (a peg wider than the hole) holds the ring up: the test can fail.
struct PegCase {
  const char* name;
  CollisionMethod method;
  double peg_radius_mm;
  bool slides_down;
};
void PrintTo(const PegCase& c, std::ostream* os) { *os << c.name; }
class Peg : public ::testing::TestWithParam<PegCase> {};

TEST_P(Peg, HoleIsOpen) {
  const PegCase c = GetParam();
  ObjectModel m = make_ring_model("hex_ring", kHex);
  m.collision = c.method;
  if (c.method == CollisionMethod::Hacd) m.collision_pieces = 8;
  Pile pile(BinSpec{}, PhysicsParams{}, {m});
  const double peg_h = 30;
  pile.add_peg({0, 0}, c.peg_radius_mm, peg_h);
  pile.place(0, pose(0, 0, peg_h + 20, 0.0, 10));
  ASSERT_TRUE(pile.settle().settled);
  const double z = pile.objects().at(0).T_world_obj.translation().z();
  if (c.slides_down) {
    EXPECT_NEAR(z, 2.5, 0.3) << "ring did not slide over the peg: the hole is closed";
  } else {
    EXPECT_GT(z, peg_h) << "ring fell through a peg wider than its hole";
  }
  if (c.method == CollisionMethod::Hacd) {
    EXPECT_GT(pile.collision_pieces(0), 1);
  }
}

INSTANTIATE_TEST_SUITE_P(Cases, Peg,
                         ::testing::Values(PegCase{"RingSectors", CollisionMethod::RingSectors, 12, true},
                                           PegCase{"RingSectorsWidePeg", CollisionMethod::RingSectors, 16, false},
                                           PegCase{"Hacd", CollisionMethod::Hacd, 10, true}),
                         [](const auto& info) { return std::string(info.param.name); });

TEST(Collision, ConvexHullOfARingIsRefused) {
  ObjectModel m = make_ring_model("hex_ring", kHex);
  m.collision = CollisionMethod::ConvexHull;
  try {
    Pile pile(BinSpec{}, PhysicsParams{}, {m});
    FAIL() << "a convex hull of a ring was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("Use collision: hacd"), std::string::npos) << e.what();
  }
}

struct PileCase {
  const char* name;
  RingParams ring;
  int count;
  uint64_t seed;
};
void PrintTo(const PileCase& c, std::ostream* os) { *os << c.name; }
class PaperPile : public ::testing::TestWithParam<PileCase> {};

TEST_P(PaperPile, SettlesInTheBinWithoutInterpenetration) {
  const PileCase c = GetParam();
  const std::vector<ObjectModel> models = one(c.ring, "ring");
  Pile pile(BinSpec{}, PhysicsParams{}, models);
  const SettleReport r = pile.drop(std::vector<int>(c.count, 0), c.seed);
  EXPECT_TRUE(r.settled);
  const auto objs = pile.objects();
  ASSERT_EQ(static_cast<int>(objs.size()), c.count);
  std::vector<int> out;
  for (const auto& o : objs) {
    EXPECT_TRUE(o.at_rest) << "object " << o.id;
    if (!o.in_bin) out.push_back(o.id);
  }
  EXPECT_EQ(out, r.left_bin);  // every object is in the bin or reported
  EXPECT_LE(max_ring_penetration_mm(objs, models), 0.5);
  EXPECT_LE(pile.max_penetration_mm(), 0.5);
  // A pile, not a single layer: something rests on something else.
  double top = 0;
  for (const auto& o : objs) top = std::max(top, o.T_world_obj.translation().z());
  EXPECT_GT(top, c.ring.height_mm * 1.5);
}

INSTANTIATE_TEST_SUITE_P(Paper, PaperPile,
                         ::testing::Values(PileCase{"Hex30", kHex, 30, 7}, PileCase{"Circular20", kCircular, 20, 7}),
                         [](const auto& info) { return std::string(info.param.name); });

TEST(Pile, RemoveThenResettle) {
  const std::vector<ObjectModel> models = one(kHex, "hex_ring");
  Pile pile(BinSpec{}, PhysicsParams{}, models);
  pile.drop(std::vector<int>(30, 0), 3);
  // Take the lowest object first (others rest on it, so they must move),
  // then the last one dropped.
  auto objs = pile.objects();
  auto lowest = std::min_element(objs.begin(), objs.end(), [](const auto& a, const auto& b) {
    return a.T_world_obj.translation().z() < b.T_world_obj.translation().z();
  });
  for (int id : {lowest->id, objs.back().id}) {
    const SettleReport r = pile.remove(id);
    EXPECT_TRUE(r.settled);
    const auto now = pile.objects();
    for (const auto& o : now) {
      EXPECT_NE(o.id, id);
      EXPECT_TRUE(o.at_rest) << o.id;
    }
  }
  EXPECT_EQ(pile.objects().size(), 28u);
  EXPECT_THROW(pile.remove(lowest->id), Error);
  EXPECT_LE(max_ring_penetration_mm(pile.objects(), models), 0.5);
}

TEST(Pile, SameSeedSamePileDifferentSeedDifferentPile) {
  const ExperimentSpec spec =
      load_experiment(std::filesystem::path(BINPICK_SOURCE_DIR) / "assets/experiments/paper_hex.yaml");
  ExperimentSpec small = spec;
  small.objects[0].count = 12;
  const ExperimentModels models = load_models(small);
  const std::string a = scene_json(small, run_scene(small, models, 5));
  const std::string b = scene_json(small, run_scene(small, models, 5));
  const std::string c = scene_json(small, run_scene(small, models, 6));
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  // Listening to the drop's progress changes nothing. It hears each wave
  // (up to wave_size 10 objects), then the settling's seconds.
  std::vector<physics::DropProgress> heard;
  const std::string d =
      scene_json(small, run_scene(small, models, 5, [&](const physics::DropProgress& p) { heard.push_back(p); }));
  EXPECT_EQ(d, a);
  ASSERT_GE(heard.size(), 2u);
  EXPECT_FALSE(heard[0].settling);
  EXPECT_GE(heard[0].spawned, 1);
  EXPECT_LE(heard[0].spawned, 10);
  for (size_t k = 0; k < heard.size(); ++k) {
    EXPECT_EQ(heard[k].total, 12);
    if (k == 0) continue;
    EXPECT_GE(heard[k].sim_time_s, heard[k - 1].sim_time_s) << k;
    EXPECT_LE(heard[k].spawned - heard[k - 1].spawned, 10) << k;
    EXPECT_GE(heard[k].spawned, heard[k - 1].spawned) << k;
    if (heard[k].settling) {
      EXPECT_EQ(heard[k].spawned, 12) << k;
    }
    if (heard[k - 1].settling) {
      EXPECT_TRUE(heard[k].settling) << k;
    }
  }
  EXPECT_EQ(heard.back().spawned, 12);
  const auto settle = nlohmann::json::parse(a)["settle"];
  EXPECT_LE(heard.back().sim_time_s, settle["sim_time_s"].get<double>() + 1e-9);
}
