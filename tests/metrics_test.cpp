// bench/metrics: BOP pose errors and scores against known answers.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <tuple>
#include <vector>

#include "bench/metrics/pose_error.hpp"
#include "bench/metrics/scores.hpp"
#include "sim/render/ray_scene.hpp"

using namespace binpick;
using namespace binpick::metrics;

namespace {

const ObjectModel& hex() {
  static const ObjectModel m = make_ring_model("hex_ring", RingParams{45, 30, 5, 6, 0});
  return m;
}
const ObjectModel& round_ring() {
  static const ObjectModel m = make_ring_model("circular_ring", RingParams{70, 55, 10, 0, 0});
  return m;
}

Eigen::Matrix3d rot_z(double deg) { return Eigen::AngleAxisd(deg * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix(); }

// A ring 600 mm in front of the camera, tilted a little.
const Eigen::Matrix3d R_gt = (Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 0).normalized())).toRotationMatrix();
const Eigen::Vector3d t_gt(20, -10, 600);

Eigen::Matrix3d kinect_K() {
  Eigen::Matrix3d K;
  K << 365.456, 0, 254.878, 0, 365.456, 205.395, 0, 0, 1;
  return K;
}

}  // namespace

TEST(PoseError, IdentityPoseGivesZero) {
  const Points pts = model_points(hex().mesh);
  const auto syms = symmetry_transforms(hex().symmetries);
  EXPECT_EQ(te(t_gt, t_gt), 0);
  EXPECT_NEAR(re(R_gt, R_gt), 0, 1e-7);
  EXPECT_NEAR(add(R_gt, t_gt, R_gt, t_gt, pts), 0, 1e-12);
  EXPECT_NEAR(adds(R_gt, t_gt, R_gt, t_gt, pts), 0, 1e-12);
  EXPECT_NEAR(mssd(R_gt, t_gt, R_gt, t_gt, pts, syms), 0, 1e-9);
  EXPECT_NEAR(mspd(R_gt, t_gt, R_gt, t_gt, kinect_K(), pts, syms), 0, 1e-9);
  const auto round_syms = symmetry_transforms(round_ring().symmetries);
  const Points rp = model_points(round_ring().mesh);
  EXPECT_NEAR(mssd(R_gt, t_gt, R_gt, t_gt, rp, round_syms), 0, 1e-9);  // binpick keeps the zero rotation
}

TEST(PoseError, SymmetricPoseScoresZeroForMssdAndAddsButNotAdd) {
  const Points pts = model_points(hex().mesh);
  const auto syms = symmetry_transforms(hex().symmetries);
  ASSERT_EQ(syms.size(), 12u);  // D6: identity + 11
  const Eigen::Matrix3d R_sym = R_gt * rot_z(60);  // the hex ring turned by one sector
  EXPECT_NEAR(mssd(R_sym, t_gt, R_gt, t_gt, pts, syms), 0, 1e-9);
  EXPECT_NEAR(mspd(R_sym, t_gt, R_gt, t_gt, kinect_K(), pts, syms), 0, 1e-9);
  EXPECT_NEAR(adds(R_sym, t_gt, R_gt, t_gt, pts), 0, 1e-9);
  EXPECT_NEAR(re_sym(R_sym, R_gt, syms), 0, 1e-7);
  EXPECT_NEAR(re(R_sym, R_gt), M_PI / 3, 1e-9);
  EXPECT_GT(add(R_sym, t_gt, R_gt, t_gt, pts), 10.0);
  // The round ring: any turn about its axis is a symmetry (to the 2 pi / 315 discretisation).
  const Points rp = model_points(round_ring().mesh);
  const auto rsyms = symmetry_transforms(round_ring().symmetries);
  ASSERT_EQ(rsyms.size(), 2u * 315u);
  EXPECT_LT(mssd(R_gt * rot_z(37), t_gt, R_gt, t_gt, rp, rsyms), 35.4 * 2 * M_PI / 315 / 2 + 1e-6);
}

TEST(PoseError, HandComputedCases) {
  const Points pts = model_points(hex().mesh);
  const auto syms = symmetry_transforms(hex().symmetries);
  // A pure shift of 3 mm: every point moves 3 mm.
  const Eigen::Vector3d shift(0, 3, 0);
  EXPECT_NEAR(te(t_gt + shift, t_gt), 3, 1e-12);
  EXPECT_NEAR(add(R_gt, t_gt + shift, R_gt, t_gt, pts), 3, 1e-9);
  EXPECT_NEAR(mssd(R_gt, t_gt + shift, R_gt, t_gt, pts, syms), 3, 1e-9);
  // A 3 mm shift along the ring axis maps the top face onto the bottom
  // face's plane plus 2 mm: ADD-S is the mean nearest distance, at most 3.
  const double a = adds(R_gt, t_gt + R_gt * Eigen::Vector3d(0, 0, 3), R_gt, t_gt, pts);
  EXPECT_GT(a, 0.5);
  EXPECT_LE(a, 3 + 1e-9);
  // A 10 deg turn of the hex ring about its axis: MSSD is the largest chord
  // 2 r sin(5 deg) over the vertices (r = the corner radius, 45 / sqrt(3)).
  const double r_corner = 22.5 / std::cos(M_PI / 6);
  EXPECT_NEAR(mssd(R_gt * rot_z(10), t_gt, R_gt, t_gt, pts, syms), 2 * r_corner * std::sin(5 * M_PI / 180), 1e-6);
  EXPECT_NEAR(re_sym(R_gt * rot_z(10), R_gt, syms), 10 * M_PI / 180, 1e-9);
  EXPECT_NEAR(re_sym(R_gt * rot_z(50), R_gt, syms), 10 * M_PI / 180, 1e-9);
  // MSPD of a shift along x at depth Z facing the camera: fx * dx / Z px.
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  const Eigen::Vector3d t0(0, 0, 1000);
  EXPECT_NEAR(mspd(I, t0 + Eigen::Vector3d(2, 0, 0), I, t0, kinect_K(), pts, syms), 365.456 * 2 / 1000, 0.02);
}

// ADD-S runs from the ground truth's points to the estimate's (bop_toolkit
// adi, Hinterstoisser et al.), and the two directions differ. Points 0, 1
// and 3 mm along x, the estimate shifted by 3 mm (at 3, 4, 6): from the
// truth the nearest distances are 3, 2 and 0 (mean 5/3); the other way they
// would be 0, 1 and 3 (mean 4/3).
TEST(PoseError, AddsRunsFromTheGroundTruthsPoints) {
  const Points pts = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(3, 0, 0)};
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  EXPECT_NEAR(adds(I, Eigen::Vector3d(3, 0, 0), I, Eigen::Vector3d::Zero(), pts), 5.0 / 3, 1e-12);
  EXPECT_NEAR(adds(I, Eigen::Vector3d::Zero(), I, Eigen::Vector3d(3, 0, 0), pts), 4.0 / 3, 1e-12);
}

// The shipped models (their PLY files, as bop_toolkit reads them) against
// the values bop_toolkit_lib's pose_error.add / adi / mssd / mspd and
// misc.get_symmetry_transformations (max_sym_disc_step 0.01) give for the
// same poses (computed once with bop_toolkit, 2026-12-24; bench/experiments/NOTES.md).
// The estimate is R_gt * dR, t_gt + R_gt * dt.
TEST(PoseError, MatchesBopToolkitOnTheShippedModels) {
  struct Case {
    const char* model;
    Eigen::Matrix3d dR;
    Eigen::Vector3d dt;
    double add, adds, mssd, mspd;
  };
  const auto rot_x = [](double deg) {
    return Eigen::AngleAxisd(deg * M_PI / 180, Eigen::Vector3d::UnitX()).toRotationMatrix();
  };
  const Case cases[] = {
      {"hex_ring", rot_z(23) * rot_x(4), Eigen::Vector3d(1.5, -2, 3), 8.590490, 3.155493, 13.181485, 7.899168},
      {"hex_ring", rot_z(60), Eigen::Vector3d::Zero(), 19.311429, 0, 0, 0},
      {"circular_ring", rot_z(37) * rot_x(3), Eigen::Vector3d(2, 1, -1.5), 19.974080, 2.367756, 3.583137, 1.417503},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.model);
    const ObjectModel m = load_object_model(std::filesystem::path(BINPICK_SOURCE_DIR) / "assets/objects" / c.model);
    const Points pts = model_points(m.mesh);
    const auto syms = symmetry_transforms(m.symmetries);
    const Eigen::Matrix3d R = R_gt * c.dR;
    const Eigen::Vector3d t = t_gt + R_gt * c.dt;
    EXPECT_NEAR(add(R, t, R_gt, t_gt, pts), c.add, 2e-6);
    EXPECT_NEAR(adds(R, t, R_gt, t_gt, pts), c.adds, 2e-6);
    EXPECT_NEAR(mssd(R, t, R_gt, t_gt, pts, syms), c.mssd, 2e-6);
    EXPECT_NEAR(mspd(R, t, R_gt, t_gt, kinect_K(), pts, syms), c.mspd, 2e-6);
  }
}

TEST(PoseError, RenderedPlaneHasItsDepth) {
  Mesh plane;  // a square facing the camera at Z = 1000
  plane.vertices = {{-100, -100, 0}, {100, -100, 0}, {100, 100, 0}, {-100, 100, 0}};
  plane.faces = {{0, 1, 2}, {0, 2, 3}};
  const DepthImage d = render_depth(plane, Eigen::Matrix3d::Identity(), {0, 0, 1000}, kinect_K(), 512, 424);
  EXPECT_FLOAT_EQ(d.at(255, 205), 1000.f);
  EXPECT_FLOAT_EQ(d.at(230, 190), 1000.f);
  EXPECT_EQ(d.at(10, 10), 0.f);
  // 200 mm at 1000 mm is 73 px wide.
  EXPECT_NEAR(d.u1 - d.u0 + 1, 365.456 * 0.2, 1.5);
}

// VSD's rasteriser against a second, independent renderer: Embree's ray
// cast of the same mesh (the simulator's, sim/render) through each pixel
// centre. Both agree on which pixels the ring covers and on their depth,
// for both rings at poses from face-on to steeply tilted (when written: 0
// pixels apart in all 8 cases, 205-654 pixels each, depths within 0.0006 mm).
TEST(PoseError, RasteriserDepthIsEmbreesRayCast) {
  const Eigen::Matrix3d K = kinect_K();
  for (const ObjectModel* m : {&hex(), &round_ring()}) {
    render::RayScene scene({&m->mesh}, {0.5f});
    for (const auto& [axis, deg, t] : std::vector<std::tuple<Eigen::Vector3d, double, Eigen::Vector3d>>{
             {Eigen::Vector3d::UnitX(), 0, {0, 0, 700}},
             {Eigen::Vector3d(1, 2, 0).normalized(), 17, {20, -10, 600}},
             {Eigen::Vector3d(-2, 1, 0.5).normalized(), 55, {-80, 60, 800}},
             {Eigen::Vector3d(0, 1, 0), 80, {60, 30, 650}}}) {
      const Eigen::Matrix3d R = Eigen::AngleAxisd(deg * M_PI / 180, axis).toRotationMatrix() * rot_z(deg / 3);
      Isometry3 T_cam_obj = Isometry3::Identity();
      T_cam_obj.linear() = R;
      T_cam_obj.translation() = t;
      scene.set_instances({{0, 0, T_cam_obj}});  // world = camera
      const DepthImage d = render_depth(m->mesh, R, t, K, 512, 424);
      int both = 0, raster_only = 0, ray_only = 0;
      double worst_mm = 0;
      for (int v = 0; v < 424; ++v)
        for (int u = 0; u < 512; ++u) {
          const Eigen::Vector3f dir(float((u - K(0, 2)) / K(0, 0)), float((v - K(1, 2)) / K(1, 1)), 1.f);
          const render::Hit h = scene.cast(Eigen::Vector3f::Zero(), dir);
          const bool ray = h.object_id == 0, raster = d.at(u, v) > 0;
          if (ray && raster) {
            ++both;
            worst_mm = std::max(worst_mm, std::abs(double(h.t) - d.at(u, v)));
          }
          raster_only += raster && !ray;
          ray_only += ray && !raster;
        }
      SCOPED_TRACE(m->class_name + " at " + std::to_string(deg) + " deg");
      EXPECT_GT(both, 150);
      EXPECT_LT(worst_mm, 0.01);  // float rays at 600-800 mm
      // A pixel centre within float rounding of an edge may fall either way.
      EXPECT_LE(raster_only + ray_only, 2) << raster_only << " raster only, " << ray_only << " ray only of " << both;
    }
  }
}

TEST(PoseError, VsdKnownCases) {
  const Mesh& m = hex().mesh;
  const Eigen::Matrix3d K = kinect_K();
  const double d = hex().diameter_mm;
  std::vector<double> taus;
  for (int k = 1; k <= 10; ++k) taus.push_back(0.05 * k * d);
  // The test depth is the object itself, rendered at the true pose.
  const DepthImage test = render_depth(m, R_gt, t_gt, K, 512, 424);
  for (const double e : vsd(R_gt, t_gt, R_gt, t_gt, test, K, m, 15, taus)) EXPECT_NEAR(e, 0, 1e-12);
  // Far off in the image: nothing in common, error 1.
  for (const double e : vsd(R_gt, t_gt + Eigen::Vector3d(150, 0, 0), R_gt, t_gt, test, K, m, 15, taus))
    EXPECT_DOUBLE_EQ(e, 1.0);
  // 4 mm nearer: the shared top-face pixels differ by ~4 mm along the ray,
  // above the smallest tau (2.6 mm) and below the second (5.2 mm); larger
  // taus forgive the side walls too, never more.
  const auto e = vsd(R_gt, t_gt - Eigen::Vector3d(0, 0, 4), R_gt, t_gt, test, K, m, 15, taus);
  EXPECT_GT(e[0], 0.9);
  EXPECT_LT(e[1], 0.1);
  for (size_t k = 1; k < e.size(); ++k) EXPECT_LE(e[k], e[k - 1]);
  EXPECT_GT(e[9], 0);  // the silhouette grew: pixels of one render only
}

TEST(Scores, GreedyMatchingByScore) {
  // Two estimates of object 1, two targets. The better-scored estimate takes
  // the target it fits best; the other gets what is left.
  const std::vector<std::vector<double>> err = {{1.0, 2.0}, {0.5, 3.0}};
  auto m = greedy_match({0.9, 0.8}, {1, 1}, {1, 1}, {true, true}, err, 2.5);
  EXPECT_EQ(m[0], 0);
  EXPECT_EQ(m[1], -1);  // target 0 taken; target 1 is 3.0 away (> 2.5)
  m = greedy_match({0.7, 0.8}, {1, 1}, {1, 1}, {true, true}, err, 2.5);
  EXPECT_EQ(m[1], 0);
  EXPECT_EQ(m[0], 1);
  // n_top: one target of object 1 -> only the best-scored estimate counts.
  m = greedy_match({0.7, 0.8}, {1, 1}, {1, 1}, {true, false}, err, 2.5);
  EXPECT_EQ(m[1], 0);
  EXPECT_EQ(m[0], -1);
}

TEST(Scores, AverageRecallOfAHandBuiltCase) {
  // One image, one target of diameter 100 mm, one estimate: MSSD 12 mm
  // (correct at 0.15 .. 0.5 x d: 8 of 10 thresholds), MSPD 22 px at width
  // 640 (correct at 25 .. 50: 6 of 10), VSD 0.33 at every tau (correct at
  // 0.35 .. 0.5: 4 of 10).
  ImageErrors im;
  im.est_score = {1};
  im.est_obj = {1};
  im.gt_obj = {1};
  im.gt_target = {true};
  im.gt_diameter_mm = {100};
  im.mssd = {{12}};
  im.mspd = {{22}};
  im.vsd.assign(10, {{0.33}});
  const ArScores s = bop_ar({im}, BopThresholds::bop19(640));
  EXPECT_NEAR(s.ar_mssd, 0.8, 1e-12);
  EXPECT_NEAR(s.ar_mspd, 0.6, 1e-12);
  EXPECT_NEAR(s.ar_vsd, 0.4, 1e-12);
  EXPECT_NEAR(s.ar, 0.6, 1e-12);
  // A second, unmatched target halves every recall.
  im.gt_obj.push_back(1);
  im.gt_target.push_back(true);
  im.gt_diameter_mm.push_back(100);
  im.mssd[0].push_back(1e9);
  im.mspd[0].push_back(1e9);
  for (auto& t : im.vsd) t[0].push_back(1.0);
  EXPECT_NEAR(bop_ar({im}, BopThresholds::bop19(640)).ar, 0.3, 1e-12);
}
