// Geometry (3.1) and registration (3.2) with known answers: rings rendered
// at known poses by binpick's own sensor.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "pipeline/pipeline.hpp"
#include "pipeline/register/register.hpp"
#include "pipeline/types/error.hpp"
#include "pipeline/types/rng.hpp"
#include "pipeline/verify/verify.hpp"
#include "sim/scene/world.hpp"

using namespace binpick;

namespace {

double deg(double rad) { return rad * 180 / M_PI; }

// Rotation error up to the model's symmetries (identity included).
double sym_rotation_error_deg(const ObjectModel& m, const Eigen::Matrix3d& R_est, const Eigen::Matrix3d& R_gt) {
  if (!m.symmetries.continuous.empty()) {  // round ring: only the axis matters, up to the flip
    const double c = std::abs(R_est.col(2).dot(R_gt.col(2)));
    return deg(std::acos(std::min(1.0, c)));
  }
  double best = deg(Eigen::AngleAxisd(R_gt.transpose() * R_est).angle());
  for (const auto& S : m.symmetries.discrete)
    best = std::min(best, deg(Eigen::AngleAxisd((R_gt * S.topLeftCorner<3, 3>()).transpose() * R_est).angle()));
  return best;
}

struct View {
  Isometry3 T_cam_obj;
  cv::Rect box;
  PointCloud points;  // back-projected detection box
};

// One ring alone at a known pose, seen by the default camera.
class RingRig {
 public:
  explicit RingRig(const RingParams& p, sensor::ToFParams sp) : RingRig(make_ring_model("ring", p), sp) {}
  // Any object, alone at known poses.
  RingRig(ObjectModel m, sensor::ToFParams sp)
      : models_{std::move(m)}, pile_(physics::BinSpec{}, physics::PhysicsParams{}, models_), sensor_(sp),
        T_world_cam_(scene::default_T_world_cam(sp.camera, 280, 220, 100)) {}

  const ObjectModel& model() const { return models_[0]; }

  // Rings at the given poses (no physics), rendered.
  scene::RenderedFrame render(const std::vector<Isometry3>& T_world_objs, uint64_t seed) {
    for (const auto& o : pile_.objects()) pile_.remove(o.id);
    for (const Isometry3& T : T_world_objs) pile_.place(0, T);
    scene::SimWorld world(pile_, sensor_, T_world_cam_, 0.3);
    return world.render(seed);
  }

  // The ring's visible box grown by grow_px (negative shrinks it), back-projected.
  View view(const Isometry3& T_world_obj, uint64_t seed, int grow_px = 0) {
    const scene::RenderedFrame f = render({T_world_obj}, seed);
    View v;
    v.T_cam_obj = f.gt.objects.at(0).T_cam_obj;
    const cv::Rect& b = f.gt.objects[0].bbox_visib;
    v.box = cv::Rect(b.x - grow_px, b.y - grow_px, b.width + 2 * grow_px, b.height + 2 * grow_px);
    v.points = back_project(f.sensor.frame.depth_mm, sensor_.params().camera, v.box);
    return v;
  }
  const CameraModel& camera() const { return sensor_.params().camera; }

 private:
  std::vector<ObjectModel> models_;
  physics::Pile pile_;
  sensor::ToFSensor sensor_;
  Isometry3 T_world_cam_;
};

Isometry3 ring_pose(double x, double y, double tilt_deg, double yaw_deg) {
  Isometry3 T = Isometry3::Identity();
  T.linear() = (Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitZ()) *
                Eigen::AngleAxisd(tilt_deg * M_PI / 180, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, 30);  // floating 30 mm above the floor
  return T;
}

sensor::ToFParams noisy() {
  sensor::ToFParams p = sensor::ToFParams::exact();
  p.axial_noise.enabled = p.amplitude_noise.enabled = p.ir_shot_noise.enabled = true;
  p.samples_per_pixel = 1;
  return p;
}

const RingParams kHex{45, 30, 5, 6, 0};
const RingParams kCircular{70, 55, 10, 0, 0};

}  // namespace

TEST(Geometry, BackProjectingAPlaneRecoversIt) {
  CameraModel cam;
  const Eigen::Vector3d n = Eigen::Vector3d(0.2, -0.3, 1).normalized();
  const double d = -800;  // n . x + d = 0
  cv::Mat depth(cam.height, cam.width, CV_32F);
  for (int v = 0; v < cam.height; ++v)
    for (int u = 0; u < cam.width; ++u) {
      const Eigen::Vector2d xy = cam.pixel_to_normalized({double(u), double(v)});
      depth.at<float>(v, u) = static_cast<float>(-d / n.dot(Eigen::Vector3d(xy.x(), xy.y(), 1)));
    }
  const PointCloud pts = back_project(depth, cam, cv::Rect(0, 0, cam.width, cam.height));
  ASSERT_EQ(pts.size(), size_t(cam.width) * cam.height);
  double worst = 0;
  for (const auto& p : pts) worst = std::max(worst, std::abs(n.dot(p.cast<double>()) + d));
  EXPECT_LT(worst, 0.01);
  const PlaneFitResult fit = fit_plane_and_select(pts, PlaneFitParams{});
  ASSERT_TRUE(fit.ok);
  EXPECT_LT(deg(std::acos(std::min(1.0, double(fit.normal.cast<double>().dot(n))))), 0.01);
  EXPECT_GE(fit.normal.z(), 0);  // Eq. 3: c >= 0
}

TEST(Geometry, NoisyPlaneFitRecoversTheNormalWithinHalfADegree) {
  Rng rng(3);
  PixelRng noise(4);
  const Eigen::Vector3f n = Eigen::Vector3f(0.3f, 0.1f, 1).normalized();
  const Eigen::Vector3f o(10, -5, 700);
  const Eigen::Vector3f a = n.unitOrthogonal(), b = n.cross(a);
  PointCloud pts;
  for (int i = 0; i < 1000; ++i)  // a 60 mm patch, 1.5 mm noise, plus deeper clutter
    pts.push_back(o + float(rng.uniform(-30, 30)) * a + float(rng.uniform(-30, 30)) * b + float(1.5 * noise.normal()) * n);
  for (int i = 0; i < 300; ++i)
    pts.push_back(o + float(rng.uniform(-30, 30)) * a + float(rng.uniform(-30, 30)) * b + float(rng.uniform(8, 30)) * n);
  PlaneFitParams p;
  p.ransac_threshold_mm = 3;
  const PlaneFitResult fit = fit_plane_and_select(pts, p);
  ASSERT_TRUE(fit.ok);
  EXPECT_LT(deg(std::acos(std::min(1.0f, fit.normal.dot(n)))), 0.5);
  EXPECT_LE(static_cast<int>(fit.selected.size()), p.max_points);
  for (const auto& q : fit.selected) EXPECT_LE(fit.normal.dot(q) + fit.d, p.delta_mm + 1e-3);  // clutter left out
}

bool same_fit(const PlaneFitResult& a, const PlaneFitResult& b) {
  return a.ok == b.ok && a.normal == b.normal && a.d == b.d && a.inliers == b.inliers && a.centroid == b.centroid &&
         a.selected == b.selected && a.beyond == b.beyond;
}

// binpick's RANSAC inlier count (PlaneFitParams::fast_inlier_count) against
// pcl::SACSegmentation, the reference: the same fit bit for bit, on noisy
// ring views (top face, hole, floor, mixed pixels) and on synthetic planes
// whose points lie exactly on them, where many distances sit on the
// threshold's float neighbours.
TEST(Geometry, FastInlierCountGivesPclsPlaneFitExactly) {
  PlaneFitParams pcl_ref;
  pcl_ref.fast_inlier_count = false;
  int compared = 0;
  for (const RingParams& rp : {kHex, kCircular}) {
    RingRig rig(rp, sensor::ToFParams{});
    Rng rng(41);
    for (int i = 0; i < 10; ++i) {
      Isometry3 T = ring_pose(rng.uniform(-60, 60), rng.uniform(-40, 40), rng.uniform(0, 30), rng.uniform(0, 360));
      if (i % 2) T.translation().z() = rp.height_mm / 2;  // on the floor: the floor is near the top face
      const View v = rig.view(T, static_cast<uint64_t>(i) + 1);
      for (double thr : {1.5, 0.7, 3.0}) {
        PlaneFitParams fast;
        fast.ransac_threshold_mm = pcl_ref.ransac_threshold_mm = thr;
        const PlaneFitResult a = fit_plane_and_select(v.points, fast), b = fit_plane_and_select(v.points, pcl_ref);
        EXPECT_TRUE(a.ok);
        EXPECT_TRUE(same_fit(a, b)) << "sides " << rp.sides << " view " << i << " threshold " << thr;
        ++compared;
      }
    }
  }
  Rng rng(5);
  for (int i = 0; i < 20; ++i) {  // points on a grid of two planes 0.5 mm apart: exact ties near the threshold
    PointCloud pts;
    for (int u = 0; u < 30; ++u)
      for (int w = 0; w < 30; ++w)
        pts.emplace_back(float(u), float(w), float(500 + 0.5 * ((u + w + i) % 3 == 0) + 0.25 * (i % 4)));
    PlaneFitParams fast;
    fast.ransac_threshold_mm = pcl_ref.ransac_threshold_mm = 0.5;
    EXPECT_TRUE(same_fit(fit_plane_and_select(pts, fast), fit_plane_and_select(pts, pcl_ref))) << "grid " << i;
    ++compared;
  }
  EXPECT_EQ(compared, 80);
  // A small face of few distinct points (quantised depth): most samples are
  // degenerate and are redrawn, as PCL redraws them, but without PCL's
  // "Sample points too similar or collinear!" on stderr.
  PointCloud few;
  for (int k = 0; k < 30; ++k) few.emplace_back(0, 0, 600), few.emplace_back(5, 0, 600);
  few.emplace_back(0, 5, 600), few.emplace_back(5, 5, 600);
  testing::internal::CaptureStderr();
  const PlaneFitResult quiet = fit_plane_and_select(few, PlaneFitParams{});
  EXPECT_EQ(testing::internal::GetCapturedStderr(), "");
  EXPECT_TRUE(quiet.ok);
  testing::internal::CaptureStderr();
  EXPECT_TRUE(same_fit(quiet, fit_plane_and_select(few, pcl_ref)));
  EXPECT_NE(testing::internal::GetCapturedStderr().find("too similar or collinear"), std::string::npos);
}

// The count itself, where it is most fragile: points whose distance lies
// within a few float steps of the threshold, so that the order of the float
// operations and the float / double comparison decide. Plane z = d exactly
// at thresholds that are not floats (0.7, 1.3), and general planes.
TEST(Geometry, FastInlierCountIsPclsCountAtTheThreshold) {
  Rng rng(12);
  for (int trial = 0; trial < 400; ++trial) {
    const double thr = trial % 3 == 0 ? 0.7 : trial % 3 == 1 ? 1.3 : 1.5;
    Eigen::Vector4f coef;
    Eigen::Vector3d n = trial < 40 ? Eigen::Vector3d::UnitZ()
                                   : Eigen::Vector3d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0.2, 1)).normalized();
    const double d = trial < 40 ? 0.0 : rng.uniform(-900, -300);
    coef << float(n.x()), float(n.y()), float(n.z()), float(d);
    PointCloud pts;
    for (int i = 0; i < 300; ++i) {
      // A point on the plane, moved along n by the threshold plus a few float steps.
      const Eigen::Vector3d q(rng.uniform(-50, 50), rng.uniform(-50, 50), 0);
      const Eigen::Vector3d on = q - (n.dot(q) + d) / n.z() * Eigen::Vector3d::UnitZ();
      const double off = (i % 2 ? 1 : -1) * (thr + rng.uniform(-4, 4) * 1e-7 * (trial < 40 ? 1 : 500));
      pts.push_back((on + off * n).cast<float>());
    }
    EXPECT_EQ(count_plane_inliers(pts, coef, thr, true), count_plane_inliers(pts, coef, thr, false))
        << "trial " << trial << " threshold " << thr;
  }
}

TEST(Geometry, EmptyOrTinyInputIsNotOk) {
  EXPECT_FALSE(fit_plane_and_select({}, PlaneFitParams{}).ok);
  cv::Mat invalid(424, 512, CV_32F, cv::Scalar(0));
  EXPECT_TRUE(back_project(invalid, CameraModel{}, cv::Rect(0, 0, 512, 424)).empty());
  RingRig rig(kHex, sensor::ToFParams::exact());
  const Registrar reg(make_model_cloud(rig.model()));
  const RegisterResult r = reg.register_points({}, PlaneFitResult{}, RegisterParams{});
  EXPECT_FALSE(r.converged);
}

struct PathCase {
  const char* name;
  RegisterMethod method;
};
void PrintTo(const PathCase& c, std::ostream* os) { *os << c.name; }
class Registration : public ::testing::TestWithParam<PathCase> {};

// Issue 4's accuracy targets, on dense model samples (150k: sparser samples
// bias point-to-plane at the edges), all three paths. Exact points: within
// 0.03 mm / 0.04 deg (PclIcp through its closest points on the model's
// triangles, RegisterParams::exact_iterations: PCL's point-to-point on
// samples alone stuck at 0.12-0.18 mm / 1.7-3.0 deg). Noisy points, hex ring
// (no edge jitter: the sharp hinge over every point, its mean angle, and
// the axis refitted to the top face): 0.36-0.69 deg on these views, where
// the hinge's first minimum and ICP's axis gave up to 1.72 deg. These
// views are not the rule: on 40 other seeded views (a one-off check) 7 of
// 40 are more than 1 deg off for each path, against 13-20 before (median
// 0.70-0.74 deg; the axis alone 0.37-0.40 deg at the median, where a
// least-squares plane through the true top-face pixels gives 0.41).
class RegistrationAccuracy : public ::testing::TestWithParam<PathCase> {};
class NoisyRegistrationAccuracy : public ::testing::TestWithParam<PathCase> {};

TEST_P(RegistrationAccuracy, ExactPointsGiveTheKnownPose) {
  double worst_t = 0, worst_r = 0;
  for (const RingParams& rp : {kHex, kCircular}) {
    RingRig rig(rp, sensor::ToFParams::exact());
    const Registrar reg(make_model_cloud(rig.model(), 150000, 5));
    RegisterParams params;
    params.method = GetParam().method;
    for (const Isometry3& T : {ring_pose(10, -20, 12, 17), ring_pose(-30, 15, 25, 41)}) {
      const View v = rig.view(T, 1);
      const PlaneFitResult plane = fit_plane_and_select(v.points, PlaneFitParams{});
      const RegisterResult r = reg.register_points(plane.selected, plane, params);
      EXPECT_TRUE(r.converged) << GetParam().name;
      const double te = (r.T_cam_obj.translation() - v.T_cam_obj.translation()).norm();
      const double re = sym_rotation_error_deg(rig.model(), r.T_cam_obj.linear(), v.T_cam_obj.linear());
      EXPECT_LT(te, 0.1) << GetParam().name << " sides " << rp.sides;
      EXPECT_LT(re, 0.1) << GetParam().name << " sides " << rp.sides;
      worst_t = std::max(worst_t, te);
      worst_r = std::max(worst_r, re);
    }
  }
  std::printf("%s, exact points: worst %.4f mm, %.4f deg\n", GetParam().name, worst_t, worst_r);
}

TEST_P(NoisyRegistrationAccuracy, WithinOneMillimetreAndOneDegree) {
  for (const RingParams& rp : {kHex, kCircular}) {
    RingRig rig(rp, noisy());
    const Registrar reg(make_model_cloud(rig.model(), 150000, 5));
    RegisterParams params;
    params.method = GetParam().method;
    params.silhouette_sigma_mm = 0;  // this sensor has no lateral noise: sharp edges
    for (uint64_t seed = 1; seed <= 3; ++seed) {
      const View v = rig.view(ring_pose(-15, 10, 8 * double(seed), 23 * double(seed)), seed);
      const PlaneFitResult plane = fit_plane_and_select(v.points, PlaneFitParams{});
      const RegisterResult r = reg.register_points(plane.selected, plane, params);
      const double te = (r.T_cam_obj.translation() - v.T_cam_obj.translation()).norm();
      const double re = sym_rotation_error_deg(rig.model(), r.T_cam_obj.linear(), v.T_cam_obj.linear());
      EXPECT_LT(te, 1.0) << GetParam().name << " sides " << rp.sides << " seed " << seed;
      EXPECT_LT(re, 1.0) << GetParam().name << " sides " << rp.sides << " seed " << seed;
      std::printf("%s sides %d seed %d: %.3f mm, %.3f deg\n", GetParam().name, rp.sides, int(seed), te, re);
    }
  }
}

TEST_P(Registration, HexSectorIsRightIn98PercentOf200Trials) {
  RingRig rig(kHex, noisy());
  const Registrar reg(make_model_cloud(rig.model(), 6000, 5));
  RegisterParams params;
  params.method = GetParam().method;
  Rng rng(2024);
  int right = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const Isometry3 T = ring_pose(rng.uniform(-80, 80), rng.uniform(-60, 60), rng.uniform(0, 20), rng.uniform(0, 360));
    const View v = rig.view(T, static_cast<uint64_t>(trial) + 1);
    const PlaneFitResult plane = fit_plane_and_select(v.points, PlaneFitParams{});
    const RegisterResult r = reg.register_points(plane.selected, plane, params);
    const double err = sym_rotation_error_deg(rig.model(), r.T_cam_obj.linear(), v.T_cam_obj.linear());
    // Symmetry-reduced error: a wrong sector leaves the corners on the flats
    // (about 30 deg); a right one is within a few degrees.
    right += err < 15.0;
  }
  EXPECT_GE(right, 196) << GetParam().name << ": " << right << " / 200";
}

INSTANTIATE_TEST_SUITE_P(Paths, RegistrationAccuracy,
                         ::testing::Values(PathCase{"PclIcp", RegisterMethod::PclIcp},
                                           PathCase{"PclIcpNormals", RegisterMethod::PclIcpNormals},
                                           PathCase{"Fast", RegisterMethod::Fast}),
                         [](const auto& info) { return std::string(info.param.name); });
INSTANTIATE_TEST_SUITE_P(Paths, NoisyRegistrationAccuracy,
                         ::testing::Values(PathCase{"PclIcp", RegisterMethod::PclIcp},
                                           PathCase{"PclIcpNormals", RegisterMethod::PclIcpNormals},
                                           PathCase{"Fast", RegisterMethod::Fast}),
                         [](const auto& info) { return std::string(info.param.name); });
INSTANTIATE_TEST_SUITE_P(Paths, Registration,
                         ::testing::Values(PathCase{"PclIcp", RegisterMethod::PclIcp},
                                           PathCase{"PclIcpNormals", RegisterMethod::PclIcpNormals},
                                           PathCase{"Fast", RegisterMethod::Fast}),
                         [](const auto& info) { return std::string(info.param.name); });

// The silhouette refinement on a full Kinect v2 frame (1.6 px edge jitter):
// a hex ring lying on the floor, where the floor is only its 5 mm height
// below the top face, so the floor's noisy points and the mixed pixels of
// the edge lie near the plane stage's delta. Seeded views at random
// in-plane angles; the rotation about the axis decides the pick's MSSD
// (11.5 deg moves a corner by the 0.1 x diameter of the paper benchmark).
// Measured: 5 of 100 views more than 10 deg off (10 when the silhouette
// read every second point); 20 with the plane stage's hard split of the
// points (before the depth-weighted likelihood).
TEST(Registration, SilhouetteFixesTheHexAngleOfARingOnTheFloor) {
  RingRig rig(kHex, sensor::ToFParams{});
  const Registrar reg(make_model_cloud(rig.model()));
  const RegisterParams params;  // the silhouette's default sigma, 4.5 mm
  Rng rng(7);
  int off = 0, spread_known = 0;
  for (int i = 0; i < 100; ++i) {
    Isometry3 T = ring_pose(rng.uniform(-40, 40), rng.uniform(-30, 30), 0, rng.uniform(0, 360));
    T.translation().z() = 2.5;  // resting on the floor
    const View v = rig.view(T, mix_seed(11, static_cast<uint64_t>(i)));
    const PlaneFitResult plane = fit_plane_and_select(v.points, PlaneFitParams{});
    const RegisterResult r = reg.register_points(plane.selected, plane, params);
    off += sym_rotation_error_deg(rig.model(), r.T_cam_obj.linear(), v.T_cam_obj.linear()) > 10;
    spread_known += std::isfinite(r.in_plane_spread_deg) && r.in_plane_spread_deg > 0;
  }
  EXPECT_LE(off, 8) << off << " of 100 views more than 10 deg off";
  EXPECT_EQ(spread_known, 100);  // the angle's spread is reported for every noisy view
  std::printf("hex on the floor, 1 Kinect frame: %d of 100 views > 10 deg off\n", off);
}

// SilhouetteEvidence: a doubtful point at trust 1 is a top point (the same
// pose, bit for bit, as with it among the top points), and without evidence
// the silhouette reads the plane stage's points.
TEST(Registration, DoubtfulPointsAtTrustOneAreTopPoints) {
  RingRig rig(kHex, sensor::ToFParams{});
  const Registrar reg(make_model_cloud(rig.model()));
  const RegisterParams params;
  Isometry3 T = ring_pose(10, -5, 0, 17);
  T.translation().z() = 2.5;
  const View v = rig.view(T, 5);
  const PlaneFitResult plane = fit_plane_and_select(v.points, PlaneFitParams{});
  const size_t half = plane.selected.size() / 2;
  const PointCloud first(plane.selected.begin(), plane.selected.begin() + static_cast<std::ptrdiff_t>(half)),
      second(plane.selected.begin() + static_cast<std::ptrdiff_t>(half), plane.selected.end());
  const SilhouetteEvidence as_top{plane.selected, plane.beyond, {}, 0.5, {}}, trusted{first, plane.beyond, second, 1.0, {}};
  const RegisterResult a = reg.register_points(plane.selected, plane, params, nullptr, &as_top);
  const RegisterResult b = reg.register_points(plane.selected, plane, params, nullptr, &trusted);
  EXPECT_EQ(a.T_cam_obj.matrix(), b.T_cam_obj.matrix());
  EXPECT_EQ(a.in_plane_spread_deg, b.in_plane_spread_deg);
  // Without evidence the plane stage's points are read, as with as_top.
  const RegisterResult c = reg.register_points(plane.selected, plane, params);
  EXPECT_EQ(a.T_cam_obj.matrix(), c.T_cam_obj.matrix());
}

// The rebox passes' silhouette ring (PipelineParams::silhouette_margin_px),
// on a lone hex ring on the floor: the box shrunk by 2 px, as the rebox
// passes cut it, ends at the ring's own outline, so a corner beyond it has
// no evidence against it. The ring of pixels out to 4 px beyond the ring's
// visible box (about the model's box at the true pose, as the pipeline
// grows it) gives it: views more than 10 deg off, without the ring and
// with it.
TEST(Registration, SilhouetteRingFixesMoreHexAngles) {
  RingRig rig(kHex, sensor::ToFParams{});
  const Registrar reg(make_model_cloud(rig.model()));
  const RegisterParams params;
  const PlaneFitParams pp;
  Rng rng(7);
  int off[2] = {0, 0};
  for (int i = 0; i < 100; ++i) {
    Isometry3 T = ring_pose(rng.uniform(-40, 40), rng.uniform(-30, 30), 0, rng.uniform(0, 360));
    T.translation().z() = 2.5;
    const View v = rig.view(T, mix_seed(11, static_cast<uint64_t>(i)), -2);
    const PlaneFitResult plane = fit_plane_and_select(v.points, pp);
    const View outer = rig.view(T, mix_seed(11, static_cast<uint64_t>(i)), 4);
    // The pipeline's split (Pipeline::silhouette_evidence): the box's points
    // by the plane, the ring's near-plane points doubtful.
    SilhouetteEvidence ev;
    const auto split = [&](const PointCloud& points, PointCloud& near_plane, bool ring) {
      for (const auto& q : points) {
        const Eigen::Vector2d uv = rig.camera().project(q.cast<double>());
        if (ring && v.box.contains(cv::Point(static_cast<int>(std::lround(uv.x())), static_cast<int>(std::lround(uv.y()))))) continue;
        const float sd = plane.normal.dot(q) + plane.d;
        if (sd > pp.delta_mm) ev.deeper.push_back(q);
        else if (sd >= -pp.above_mm) near_plane.push_back(q);
      }
    };
    split(v.points, ev.top, false);
    split(outer.points, ev.doubtful, true);
    const RegisterResult without = reg.register_points(plane.selected, plane, params);
    const RegisterResult with = reg.register_points(plane.selected, plane, params, nullptr, &ev);
    off[0] += sym_rotation_error_deg(rig.model(), without.T_cam_obj.linear(), v.T_cam_obj.linear()) > 10;
    off[1] += sym_rotation_error_deg(rig.model(), with.T_cam_obj.linear(), v.T_cam_obj.linear()) > 10;
  }
  std::printf("hex on the floor, box shrunk by 2 px: %d of 100 views > 10 deg off without the ring, %d with\n", off[0],
              off[1]);
  EXPECT_LT(off[1], off[0]);
  EXPECT_LE(off[1], 13);  // at this commit: 17 without, 11 with
}

namespace {
// Pipeline::estimate reads no detector; the Pipeline still needs one.
struct NoDetector : Detector {
  std::vector<Detection> detect(const cv::Mat&, const Frame&) override { return {}; }
  std::string name() const override { return "none"; }
};
}  // namespace

// The rebox passes read the IR too (PipelineParams::silhouette_ir_background):
// a pixel darker than Eq. 2's threshold is the bin, free space whatever its
// depth. Hex rings on the floor, half of them against a wall (whose inner
// face, seen at a grazing angle, is dark), posed by the whole pipeline
// (3.1-3.2 with reboxing) from their visible boxes: with the IR the angle
// about the axis is off by less at the median, and more views pass the
// angle check (VerifyParams::max_in_plane_spread_deg) with the right angle.
TEST(Registration, IrBackgroundFixesMoreHexAngles) {
  RingRig rig(kHex, sensor::ToFParams{});
  PipelineParams pp;
  pp.encode.ir_threshold = 14000;  // the paper configs': the bin (albedo 0.3) is background
  pp.verify.enabled = false;
  const Pipeline with({rig.model()}, std::make_shared<NoDetector>(), pp);
  pp.silhouette_ir_background = false;
  const Pipeline without({rig.model()}, std::make_shared<NoDetector>(), pp);
  const double max_spread = VerifyParams{}.max_in_plane_spread_deg;
  Rng rng(7);
  std::vector<double> err[2];
  int passed_right[2] = {0, 0}, passed_wrong[2] = {0, 0};
  for (int i = 0; i < 200; ++i) {
    // Odd views: 0.5 mm clear of one of the four walls (BinSpec's 260 x
    // 200 mm) whatever the angle (corner radius 26 mm); even: free.
    const int wall = (i / 2) % 4;
    const double along = rng.uniform(-60, 60), clear = (wall < 2 ? 130.0 : 100.0) - 26.5;
    double x = wall < 2 ? (wall == 0 ? clear : -clear) : along, y = wall < 2 ? along : (wall == 2 ? clear : -clear);
    if (i % 2 == 0) x = rng.uniform(-40, 40), y = rng.uniform(-30, 30);
    Isometry3 T = ring_pose(x, y, 0, rng.uniform(0, 360));
    T.translation().z() = 2.5;  // resting on the floor
    const scene::RenderedFrame f = rig.render({T}, mix_seed(11, static_cast<uint64_t>(i)));
    const scene::ObjectGroundTruth& g = f.gt.objects.at(0);
    const Detection d{g.bbox_visib, 0, 1.0f};
    const Pipeline* pipes[2] = {&without, &with};
    for (int k = 0; k < 2; ++k) {
      const ObjectEstimate e = pipes[k]->estimate(f.sensor.frame, d);
      ASSERT_TRUE(e.ok);
      const double er = sym_rotation_error_deg(rig.model(), e.reg.T_cam_obj.linear(), g.T_cam_obj.linear());
      err[k].push_back(er);
      if (e.reg.in_plane_spread_deg <= max_spread) ++(er <= 10 ? passed_right : passed_wrong)[k];
    }
  }
  double median[2];
  for (int k = 0; k < 2; ++k) {
    std::nth_element(err[k].begin(), err[k].begin() + 100, err[k].end());
    median[k] = err[k][100];
  }
  std::printf("hex on the floor (half at a wall), 200 views: median angle error %.2f deg by depth alone, %.2f with the "
              "IR; within the angle check and right %d / %d, wrong %d / %d\n",
              median[0], median[1], passed_right[0], passed_right[1], passed_wrong[0], passed_wrong[1]);
  EXPECT_LT(median[1], median[0]);
  EXPECT_GT(passed_right[1], passed_right[0]);
  EXPECT_LE(passed_wrong[1], passed_wrong[0]);
}

// Where no pixel is darker than the threshold the IR changes nothing: the
// same pose, bit for bit, as by depth alone.
TEST(Registration, IrBackgroundWithoutDarkPixelsIsDepthAlone) {
  RingRig rig(kHex, sensor::ToFParams{});
  PipelineParams pp;
  pp.encode.ir_threshold = 0;  // every pixel is an object's face
  pp.verify.enabled = false;
  const Pipeline with({rig.model()}, std::make_shared<NoDetector>(), pp);
  pp.silhouette_ir_background = false;
  const Pipeline without({rig.model()}, std::make_shared<NoDetector>(), pp);
  for (int i = 0; i < 5; ++i) {
    Isometry3 T = ring_pose(10.0 * i - 20, 5, 0, 13.0 * i);
    T.translation().z() = 2.5;
    const scene::RenderedFrame f = rig.render({T}, mix_seed(3, static_cast<uint64_t>(i)));
    const Detection d{f.gt.objects.at(0).bbox_visib, 0, 1.0f};
    const ObjectEstimate a = with.estimate(f.sensor.frame, d), b = without.estimate(f.sensor.frame, d);
    ASSERT_TRUE(a.ok && b.ok);
    EXPECT_EQ(a.reg.T_cam_obj.matrix(), b.reg.T_cam_obj.matrix());
    EXPECT_EQ(a.reg.in_plane_spread_deg, b.reg.in_plane_spread_deg);
  }
}

// Pose verification (pipeline/verify) with known answers, exact sensor.
namespace {

Isometry3 moved(Isometry3 T, const Eigen::Vector3d& by) {
  T.translation() += by;
  return T;
}

}  // namespace

TEST(Verify, TrueCoveredAndFloatingPoses) {
  RingRig rig(kHex, sensor::ToFParams::exact());
  const ModelCloud cloud = make_model_cloud(rig.model(), 150000, 5);
  // Ring 0 flat at z = 30 mm; ring 1 lies on its right half, 5 mm higher.
  const Isometry3 T0 = ring_pose(0, 0, 0, 0), T1 = moved(ring_pose(25, 0, 0, 0), {0, 0, 5});
  const scene::RenderedFrame f = rig.render({T0, T1}, 1);
  const CameraModel& cam = f.sensor.frame.camera;
  const auto& g0 = f.gt.objects.at(0);
  const auto& g1 = f.gt.objects.at(1);
  ASSERT_FALSE(g0.topmost);
  ASSERT_TRUE(g1.topmost);
  const VerifyParams vp;
  // The top ring at its true pose: nothing in front of it, all of it explained.
  const VerifyResult top = verify_pose(f.sensor.frame.depth_mm, cam, cloud, g1.T_cam_obj, g1.bbox_obj, g1.bbox_obj, vp);
  EXPECT_TRUE(top.pass) << top.reason;
  EXPECT_EQ(top.occluded_frac, 0.0);
  EXPECT_GT(top.support_frac, 0.95);
  EXPECT_EQ(top.box_iou, 1.0);
  // The ring under it, at its true pose: the top ring is in front of part of it.
  const VerifyResult under = verify_pose(f.sensor.frame.depth_mm, cam, cloud, g0.T_cam_obj, g0.bbox_obj, g0.bbox_obj, vp);
  EXPECT_FALSE(under.pass);
  EXPECT_EQ(under.reason, "occluded");
  // ... about the hidden fraction of its mask (interior pixels only, so not exactly).
  const double hidden = 1.0 - double(g0.px_count_visib) / g0.px_count_all;
  EXPECT_GT(hidden, 0.1);
  EXPECT_NEAR(under.occluded_frac, hidden, 0.05);
  // The top ring 8 mm nearer the camera than it is: the model floats in
  // front of every measurement (occlusion needs the measurement in front).
  const Isometry3 T_near = moved(g1.T_cam_obj, -8.0 * g1.T_cam_obj.translation().normalized());
  const VerifyResult floating = verify_pose(f.sensor.frame.depth_mm, cam, cloud, T_near, g1.bbox_obj, g1.bbox_obj, vp);
  EXPECT_FALSE(floating.pass);
  EXPECT_EQ(floating.reason, "support");
  EXPECT_LT(floating.support_frac, 0.05);
  // A detection box twice the ring's size does not match the model's box.
  const cv::Rect& b = g1.bbox_obj;
  const cv::Rect big(b.x - b.width / 2, b.y - b.height / 2, 2 * b.width, 2 * b.height);
  const VerifyResult box = verify_pose(f.sensor.frame.depth_mm, cam, cloud, g1.T_cam_obj, big, b, vp);
  EXPECT_EQ(box.reason, "box");
  EXPECT_LT(box.box_iou, 0.3);
  // A depth image that is not CV_32F millimetres is a clear error.
  EXPECT_THROW(verify_pose(cv::Mat(cam.height, cam.width, CV_16U, cv::Scalar(700)), cam, cloud, g1.T_cam_obj, b, b, vp),
               Error);
}

// The rim check (VerifyParams::max_rim_occluded_frac): ring 1 lies 5 mm
// higher over one flat edge of ring 0, by 2 mm (4 % of ring 0 hidden).
// Ring 0's interior is free, so only the rim check tells that it is not
// topmost; the free ring passes it.
TEST(Verify, RimCheckCatchesANeighbourOnTheEdge) {
  RingRig rig(kHex, sensor::ToFParams::exact());
  const ModelCloud cloud = make_model_cloud(rig.model(), 150000, 5);
  const scene::RenderedFrame f = rig.render({ring_pose(0, 0, 0, 30), moved(ring_pose(43, 0, 0, 30), {0, 0, 5})}, 1);
  const CameraModel& cam = f.sensor.frame.camera;
  const auto& g0 = f.gt.objects.at(0);
  const auto& g1 = f.gt.objects.at(1);
  ASSERT_FALSE(g0.topmost);
  ASSERT_TRUE(g1.topmost);
  VerifyParams vp;  // on by default
  const VerifyResult on = verify_pose(f.sensor.frame.depth_mm, cam, cloud, g0.T_cam_obj, g0.bbox_obj, g0.bbox_obj, vp);
  EXPECT_EQ(on.reason, "rim");
  EXPECT_GT(on.rim_occluded_frac, 0.04);
  const VerifyResult top = verify_pose(f.sensor.frame.depth_mm, cam, cloud, g1.T_cam_obj, g1.bbox_obj, g1.bbox_obj, vp);
  EXPECT_TRUE(top.pass) << top.reason;
  EXPECT_EQ(top.rim_occluded_frac, 0.0);
  vp.max_rim_occluded_frac = 1;  // off: the interior is free, so the pose passes
  const VerifyResult off = verify_pose(f.sensor.frame.depth_mm, cam, cloud, g0.T_cam_obj, g0.bbox_obj, g0.bbox_obj, vp);
  EXPECT_TRUE(off.pass) << off.reason << " occluded " << off.occluded_frac;
  std::printf("rim occluded: under %.3f (interior %.3f, hidden %.3f), top %.3f\n", on.rim_occluded_frac,
              on.occluded_frac, 1.0 - double(g0.px_count_visib) / g0.px_count_all, top.rim_occluded_frac);
}

// The rim check's depth bound follows the ring's height
// (VerifyParams::rim_occluder_height_frac, 0.8): over a 10 mm circular
// ring's edge, a neighbour 5 mm higher (less than a ring lying on it would
// be, and what edge jitter shows of a neighbour beside a free ring) does not
// count; one 10 mm higher does.
TEST(Verify, RimCheckBoundFollowsTheRingsHeight) {
  RingRig rig(kCircular, sensor::ToFParams::exact());
  const ModelCloud cloud = make_model_cloud(rig.model(), 150000, 5);
  const VerifyParams vp;
  double frac[2];
  for (int k = 0; k < 2; ++k) {
    const double dz = k == 0 ? 5 : 10;
    const scene::RenderedFrame f = rig.render({ring_pose(0, 0, 0, 0), moved(ring_pose(67, 0, 0, 0), {0, 0, dz})}, 1);
    const auto& g0 = f.gt.objects.at(0);
    ASSERT_FALSE(g0.topmost) << dz;
    const VerifyResult r =
        verify_pose(f.sensor.frame.depth_mm, f.sensor.frame.camera, cloud, g0.T_cam_obj, g0.bbox_obj, g0.bbox_obj, vp);
    frac[k] = r.rim_occluded_frac;
    if (k == 0) EXPECT_NE(r.reason, "rim") << "5 mm higher: rim " << r.rim_occluded_frac;
    else EXPECT_EQ(r.reason, "rim") << "10 mm higher: rim " << r.rim_occluded_frac;
  }
  EXPECT_EQ(frac[0], 0.0);
  EXPECT_GT(frac[1], vp.max_rim_occluded_frac);
}

// The behind check (VerifyParams::max_behind_patch_frac): a pose tilted
// 8 deg up about one edge of a flat ring (as when the plane fit takes a
// neighbour's face for the ring's) lifts its far side up to 6.3 mm off the
// face, so a patch in one piece of its interior is measured behind it. The
// same number of see-through pixels scattered over the face (edge jitter
// shows what lies beyond a narrow face) passes.
TEST(Verify, BehindCheckCatchesAPoseLiftedOffTheFace) {
  RingRig rig(kHex, sensor::ToFParams::exact());
  const ModelCloud cloud = make_model_cloud(rig.model(), 150000, 5);
  const scene::RenderedFrame f = rig.render({ring_pose(0, 0, 0, 0)}, 1);
  const CameraModel& cam = f.sensor.frame.camera;
  const auto& g = f.gt.objects.at(0);
  const VerifyParams vp;
  const auto check = [&](const cv::Mat& depth, const Isometry3& T) {
    return verify_pose(depth, cam, cloud, T, g.bbox_obj, g.bbox_obj, vp);
  };
  const VerifyResult truth = check(f.sensor.frame.depth_mm, g.T_cam_obj);
  EXPECT_TRUE(truth.pass) << truth.reason;
  EXPECT_EQ(truth.behind_patch_frac, 0.0);
  // The hinge: the ring's edge at y = -22.5 mm (object frame; z, the axis, faces the camera).
  const Isometry3 T_hinge = Eigen::Translation3d(0, -22.5, 0) * Eigen::AngleAxisd(8 * M_PI / 180, Eigen::Vector3d::UnitX()) *
                            Eigen::Translation3d(0, 22.5, 0);
  const VerifyResult lifted = check(f.sensor.frame.depth_mm, g.T_cam_obj * T_hinge);
  EXPECT_EQ(lifted.reason, "behind");
  EXPECT_EQ(lifted.occluded_frac, 0.0);
  EXPECT_GE(lifted.support_frac, vp.min_support_frac);  // the support check alone would pass it
  EXPECT_GT(lifted.behind_patch_frac, 0.2);
  // Every second pixel of every second row 10 mm deeper: isolated see-through pixels.
  cv::Mat scattered = f.sensor.frame.depth_mm.clone(), block = scattered.clone();
  int n = 0;
  for (int v = g.bbox_obj.y; v < g.bbox_obj.br().y; v += 2)
    for (int u = g.bbox_obj.x; u < g.bbox_obj.br().x; u += 2) {
      if (g.mask.at<uint8_t>(v, u) == 0) continue;
      scattered.at<float>(v, u) += 10;
      ++n;
    }
  const VerifyResult spots = check(scattered, g.T_cam_obj);
  EXPECT_TRUE(spots.pass) << spots.reason;
  EXPECT_EQ(spots.behind_patch_frac, 1.0 / spots.model_px);
  // The same number of pixels in one piece: the ring's mask pixels in row order from the top.
  for (int v = g.bbox_obj.y, left = n; v < g.bbox_obj.br().y && left > 0; ++v)
    for (int u = g.bbox_obj.x; u < g.bbox_obj.br().x && left > 0; ++u)
      if (g.mask.at<uint8_t>(v, u)) block.at<float>(v, u) += 10, --left;
  const VerifyResult patch = check(block, g.T_cam_obj);
  EXPECT_EQ(patch.reason, "behind");
  EXPECT_GT(patch.behind_patch_frac, vp.max_behind_patch_frac);
  std::printf("behind patch: lifted %.3f (support %.3f), %d scattered px %.4f, in one piece %.3f\n",
              lifted.behind_patch_frac, lifted.support_frac, n, spots.behind_patch_frac, patch.behind_patch_frac);
}

// The behind check reads the model's flat faces only: a circular ring
// tilted 40 deg shows a band of its 10 mm outer wall, and every wall pixel
// measured 20 mm deeper (what edge jitter shows beyond a wall) does not
// count; the face's pixels do.
TEST(Verify, BehindCheckLeavesOutSideWalls) {
  RingRig rig(kCircular, sensor::ToFParams::exact());
  const ModelCloud cloud = make_model_cloud(rig.model(), 150000, 5);
  const scene::RenderedFrame f = rig.render({ring_pose(0, 0, 40, 0)}, 1);
  const CameraModel& cam = f.sensor.frame.camera;
  const auto& g = f.gt.objects.at(0);
  cv::Mat flat;
  const cv::Mat z = model_depth(cloud, cam, g.T_cam_obj, g.bbox_obj, &flat);
  const int wall_px = cv::countNonZero((z > 0) & (flat == 0)), face_px = cv::countNonZero(flat);
  EXPECT_GT(wall_px, 0.1 * face_px);
  // Measured 20 mm deeper on the wall's pixels only, then on the face's.
  const auto deeper_on = [&](const cv::Mat& where) {
    cv::Mat d = f.sensor.frame.depth_mm.clone(), roi = d(g.bbox_obj);
    cv::add(roi, cv::Scalar(20), roi, where & (roi > 0));
    return d;
  };
  VerifyParams vp;
  vp.min_support_frac = 0;  // the moved pixels are no longer explained; only the behind check is tested here
  const VerifyResult w =
      verify_pose(deeper_on((z > 0) & (flat == 0)), cam, cloud, g.T_cam_obj, g.bbox_obj, g.bbox_obj, vp);
  const VerifyResult as_is = verify_pose(f.sensor.frame.depth_mm, cam, cloud, g.T_cam_obj, g.bbox_obj, g.bbox_obj, vp);
  EXPECT_TRUE(w.pass) << w.reason;
  EXPECT_EQ(w.behind_patch_frac, as_is.behind_patch_frac);
  EXPECT_LT(as_is.behind_patch_frac, 0.02);
  const VerifyResult all = verify_pose(deeper_on(flat), cam, cloud, g.T_cam_obj, g.bbox_obj, g.bbox_obj, vp);
  EXPECT_EQ(all.reason, "behind");
  EXPECT_GT(all.behind_patch_frac, 0.5);
  std::printf("tilted circular ring: %d wall px, %d face px; behind patch %.3f as rendered, %.3f walls deeper, %.3f all deeper\n",
              wall_px, face_px, as_is.behind_patch_frac, w.behind_patch_frac, all.behind_patch_frac);
}

// The angle check (VerifyParams::max_in_plane_spread_deg): a pose whose
// in-plane angle the silhouette hardly fixes fails with reason "angle",
// after every other check; an unknown spread (NaN: a round ring) passes.
TEST(Verify, AngleCheckRejectsAPoorlyFixedInPlaneAngle) {
  RingRig rig(kHex, sensor::ToFParams::exact());
  const ModelCloud cloud = make_model_cloud(rig.model(), 150000, 5);
  const scene::RenderedFrame f = rig.render({ring_pose(0, 0, 0, 0)}, 1);
  const auto& g = f.gt.objects.at(0);
  const VerifyParams vp;  // 4 deg
  const auto check = [&](double spread) {
    return verify_pose(f.sensor.frame.depth_mm, f.sensor.frame.camera, cloud, g.T_cam_obj, g.bbox_obj, g.bbox_obj, vp,
                       spread);
  };
  EXPECT_TRUE(check(3.9).pass);
  EXPECT_TRUE(check(NAN).pass);
  EXPECT_EQ(check(4.1).reason, "angle");
  // The other checks come first: the same spread on a covered pose reads "support".
  const VerifyResult floating = verify_pose(f.sensor.frame.depth_mm, f.sensor.frame.camera, cloud,
                                            moved(g.T_cam_obj, -8.0 * g.T_cam_obj.translation().normalized()),
                                            g.bbox_obj, g.bbox_obj, vp, 9.0);
  EXPECT_EQ(floating.reason, "support");
}

// The bounds check (VerifyParams::max_bounds_used): each measure as a share
// of its bound, summed; a pose under every bound alone but near three of
// them at once fails with reason "bounds".
TEST(Verify, BoundsUsedSumsEachChecksShareOfItsBound) {
  VerifyParams vp;  // occluded 0.02, rim 0.03, support 0.5, behind 0.12
  VerifyResult r;
  r.occluded_frac = 0.01;
  r.rim_occluded_frac = 0.015;
  r.support_frac = 0.75;
  r.behind_patch_frac = 0.06;
  EXPECT_DOUBLE_EQ(bounds_used(r, vp), 2.0);
  vp.max_rim_occluded_frac = 0;  // a bound of 0 adds nothing
  vp.min_support_frac = 1;
  EXPECT_DOUBLE_EQ(bounds_used(r, vp), 1.0);

  RingRig rig(kHex, sensor::ToFParams::exact());
  const ModelCloud cloud = make_model_cloud(rig.model(), 150000, 5);
  const scene::RenderedFrame f = rig.render({ring_pose(0, 0, 0, 0)}, 1);
  const CameraModel& cam = f.sensor.frame.camera;
  const auto& g = f.gt.objects.at(0);
  // The model's interior and its 1 px rim, as verify_pose draws them.
  const cv::Mat z = model_depth(cloud, cam, g.T_cam_obj, g.bbox_obj);
  cv::Mat interior;
  cv::erode(z > 0, interior, cv::Mat::ones(3, 3, CV_8U), cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, 0);
  const cv::Mat rim = (z > 0) & ~interior;
  const int n_interior = cv::countNonZero(interior), n_rim = cv::countNonZero(rim);
  // Edits of the measured depth, in row order from the ring's top: 1.5 % of
  // the interior 6 mm nearer (occluded share 0.75), the next 10 % 10 mm
  // deeper in one piece (behind share 0.83, support 0.885), 2.5 % of the
  // rim 6 mm in front of the model (share 0.83; a rim pixel may show the
  // floor beyond the ring).
  const auto edited = [&](bool occlude, bool dip, bool rim_over) {
    cv::Mat d = f.sensor.frame.depth_mm.clone(), roi = d(g.bbox_obj);
    int near_left = occlude ? n_interior * 15 / 1000 : 0, deep_left = dip ? n_interior / 10 : 0;
    int rim_left = rim_over ? n_rim * 25 / 1000 : 0;
    for (int v = 0; v < roi.rows; ++v)
      for (int u = 0; u < roi.cols; ++u) {
        if (interior.at<uint8_t>(v, u) && near_left > 0) roi.at<float>(v, u) -= 6, --near_left;
        else if (interior.at<uint8_t>(v, u) && deep_left > 0) roi.at<float>(v, u) += 10, --deep_left;
        else if (rim.at<uint8_t>(v, u) && rim_left > 0) roi.at<float>(v, u) = z.at<float>(v, u) - 6, --rim_left;
      }
    return d;
  };
  VerifyParams on;  // 2.2
  const auto check = [&](const cv::Mat& d, const VerifyParams& p) {
    return verify_pose(d, cam, cloud, g.T_cam_obj, g.bbox_obj, g.bbox_obj, p);
  };
  const VerifyResult truth = check(f.sensor.frame.depth_mm, on);
  EXPECT_TRUE(truth.pass) << truth.reason;
  EXPECT_LT(truth.bounds_used, 0.1);
  const VerifyResult all3 = check(edited(true, true, true), on);
  EXPECT_LE(all3.occluded_frac, on.max_occluded_frac);
  EXPECT_LE(all3.rim_occluded_frac, on.max_rim_occluded_frac);
  EXPECT_GE(all3.support_frac, on.min_support_frac);
  EXPECT_LE(all3.behind_patch_frac, on.max_behind_patch_frac);
  EXPECT_EQ(all3.bounds_used, bounds_used(all3, on));
  EXPECT_NEAR(all3.bounds_used, 0.75 + 0.83 + 0.23 + 0.83, 0.1);
  EXPECT_EQ(all3.reason, "bounds");
  VerifyParams off = on;
  off.max_bounds_used = INFINITY;
  EXPECT_TRUE(check(edited(true, true, true), off).pass);
  // Two of the three stay under 2.2.
  const VerifyResult two = check(edited(true, true, false), on);
  EXPECT_TRUE(two.pass) << two.reason << " " << two.bounds_used;
  std::printf("bounds used: true pose %.3f, three edits %.3f (occluded %.3f, rim %.3f, support %.3f, behind %.3f), two %.3f\n",
              truth.bounds_used, all3.bounds_used, all3.occluded_frac, all3.rim_occluded_frac, all3.support_frac,
              all3.behind_patch_frac, two.bounds_used);
}

namespace {

// A detector that sees the lower ring only once the filter reveals most of
// it, and before that boxes the whole scene (a box no pose can explain).
class LateDetector : public Detector {
 public:
  LateDetector(cv::Rect ring, cv::Rect scene) : ring_(ring), scene_(scene) {}
  std::vector<Detection> detect(const cv::Mat& encoded, const Frame&) override {
    cv::Mat ch[3];
    cv::split(encoded, ch);
    const int revealed = cv::countNonZero(ch[2]);
    if (revealed == 0) return {};
    std::vector<Detection> d = {{scene_, 0, 0.9f}};
    if (cv::countNonZero(ch[2](ring_)) >= 0.5 * ring_.area() * 0.3) d.push_back({ring_, 0, 0.8f});
    return d;
  }
  std::string name() const override { return "late"; }

 private:
  cv::Rect ring_, scene_;
};

}  // namespace

// No pose of the first level verifies: the filter goes on and the lower
// ring, revealed deeper, is posed and verified.
TEST(Verify, PipelineGoesDeeperWhenNothingVerifies) {
  RingRig rig(kHex, sensor::ToFParams::exact());
  // Ring 1 is 6 mm lower than ring 0, apart from it.
  const scene::RenderedFrame f =
      rig.render({ring_pose(-40, 0, 0, 0), moved(ring_pose(40, 0, 0, 10), {0, 0, -6})}, 1);
  const auto& g0 = f.gt.objects.at(0);
  const auto& g1 = f.gt.objects.at(1);
  PipelineParams pp;
  pp.encode.depth_min_mm = g0.T_cam_obj.translation().z() - 40;
  pp.encode.depth_max_mm = g0.T_cam_obj.translation().z() + 60;
  pp.encode.ir_threshold = 14000;  // the bin (albedo 0.3) is background
  const cv::Rect scene_box = g0.bbox_obj | g1.bbox_obj;
  const Pipeline pipe({rig.model()}, std::make_shared<LateDetector>(g1.bbox_obj, scene_box), pp);
  const PipelineResult r = pipe.process(f.sensor.frame);
  ASSERT_TRUE(r.filter.found);
  ASSERT_EQ(r.filter.detections.size(), 1u);  // the scene box, at ring 0's top
  EXPECT_FALSE(r.objects.at(0).verify.pass);
  EXPECT_GE(r.deeper_runs, 1);
  ASSERT_EQ(r.objects.size(), 2u);
  const ObjectEstimate& e = r.objects[1];
  EXPECT_EQ(e.detection.box, g1.bbox_obj);
  EXPECT_TRUE(e.ok && e.verify.pass) << e.verify.reason;
  EXPECT_LT((e.reg.T_cam_obj.translation() - g1.T_cam_obj.translation()).norm(), 0.5);
  // Off: the first level's estimate only.
  pp.verify.enabled = false;
  const Pipeline off({rig.model()}, std::make_shared<LateDetector>(g1.bbox_obj, scene_box), pp);
  const PipelineResult r_off = off.process(f.sensor.frame);
  EXPECT_EQ(r_off.objects.size(), 1u);
  EXPECT_FALSE(r_off.objects[0].verify.checked);
  EXPECT_EQ(r_off.deeper_runs, 0);
}

namespace {
// A flat part with no symmetry at all: an L-shaped plate, legs 60 and 40 mm
// long and 14 mm wide, 6 mm thick, centred near its centroid.
ObjectModel l_plate() {
  const std::vector<Eigen::Vector2d> L = {{0, 0}, {60, 0}, {60, 14}, {14, 14}, {14, 40}, {0, 40}};
  ObjectModel m;
  m.class_name = "l_plate";
  const int n = static_cast<int>(L.size());
  for (const double z : {-3.0, 3.0})
    for (const auto& p : L) m.mesh.vertices.emplace_back(p.x() - 22, p.y() - 14, z);
  for (const auto& t : std::vector<Eigen::Vector3i>{{0, 1, 2}, {0, 2, 3}, {0, 3, 4}, {0, 4, 5}}) {
    m.mesh.faces.emplace_back(t[0], t[2], t[1]);          // bottom, seen from below
    m.mesh.faces.emplace_back(t[0] + n, t[1] + n, t[2] + n);  // top
  }
  for (int i = 0; i < n; ++i) {
    const int j = (i + 1) % n;
    m.mesh.faces.emplace_back(i, j, j + n);
    m.mesh.faces.emplace_back(i, j + n, i + n);
  }
  m.diameter_mm = mesh_diameter(m.mesh);
  m.volume_mm3 = mass_properties(m.mesh).volume_mm3;
  m.mass_g = m.volume_mm3 * m.density_g_cm3 / 1000;
  return m;
}

double rotation_error_deg(const Eigen::Matrix3d& R_est, const Eigen::Matrix3d& R_gt) {
  return deg(Eigen::AngleAxisd(R_gt.transpose() * R_est).angle());
}
}  // namespace

TEST(Pipeline, TurningAModelOverIsHalfATurnAboutX) {
  EXPECT_TRUE(flip_is_a_symmetry(make_ring_model("hex", kHex)));
  EXPECT_TRUE(flip_is_a_symmetry(make_ring_model("round", kCircular)));
  ObjectModel m = l_plate();
  EXPECT_FALSE(flip_is_a_symmetry(m));
  // A half turn about z is a symmetry of a rectangle, not a flip; one about x is.
  Eigen::Matrix4d S = Eigen::Matrix4d::Identity();
  S(0, 0) = S(1, 1) = -1;
  m.symmetries.discrete = {S};
  EXPECT_FALSE(flip_is_a_symmetry(m));
  const ObjectModel t = turned_over(m);
  ASSERT_EQ(t.mesh.vertices.size(), m.mesh.vertices.size());
  for (size_t i = 0; i < m.mesh.vertices.size(); ++i) {
    const Eigen::Vector3d& a = m.mesh.vertices[i];
    EXPECT_LT((t.mesh.vertices[i] - Eigen::Vector3d(a.x(), -a.y(), -a.z())).norm(), 1e-12);
  }
  EXPECT_LT((t.symmetries.discrete.at(0) - S).norm(), 1e-12);  // about z either way up
  const ObjectModel back = turned_over(t);
  for (size_t i = 0; i < m.mesh.vertices.size(); ++i)
    EXPECT_LT((back.mesh.vertices[i] - m.mesh.vertices[i]).norm(), 1e-12);
  m.symmetries.continuous = {{Eigen::Vector3d::UnitX(), Eigen::Vector3d::Zero()}};
  EXPECT_TRUE(flip_is_a_symmetry(m));
}

// The paper's method poses a part from its top plane with the model's +z
// towards the camera. A part with no symmetry that turns it over, lying
// face down, then comes out half a turn off. PipelineParams::pose_face_down
// poses it both ways up and keeps the pose that explains the depth.
// 20 seeded views of the L-shaped plate on the bin floor at random angles,
// every other one face down, every sensor effect on, posed by the whole
// pipeline from the visible box.
TEST(Pipeline, AFlatPartLyingFaceDownIsPosedFaceDown) {
  RingRig rig(l_plate(), sensor::ToFParams{});
  PipelineParams pp;
  pp.encode.ir_threshold = 14000;  // the paper configs'
  const Pipeline both({rig.model()}, std::make_shared<NoDetector>(), pp);
  pp.pose_face_down = false;
  const Pipeline up_only({rig.model()}, std::make_shared<NoDetector>(), pp);
  Rng rng(5);
  int right[2][2] = {{0, 0}, {0, 0}};  // [face down][pipeline: up only, both]
  int chose_down = 0;
  for (int i = 0; i < 20; ++i) {
    const bool down = i % 2 == 1;
    Isometry3 T = ring_pose(rng.uniform(-40, 40), rng.uniform(-30, 30), down ? 180 : 0, rng.uniform(0, 360));
    T.translation().z() = 3;  // resting on the floor
    const scene::RenderedFrame f = rig.render({T}, mix_seed(17, static_cast<uint64_t>(i)));
    const scene::ObjectGroundTruth& g = f.gt.objects.at(0);
    const Detection d{g.bbox_visib, 0, 1.0f};
    const Pipeline* pipes[2] = {&up_only, &both};
    for (int k = 0; k < 2; ++k) {
      const ObjectEstimate e = pipes[k]->estimate(f.sensor.frame, d);
      ASSERT_TRUE(e.ok);
      const double er = rotation_error_deg(e.reg.T_cam_obj.linear(), g.T_cam_obj.linear());
      const double te = (e.reg.T_cam_obj.translation() - g.T_cam_obj.translation()).norm();
      right[down][k] += er < 10 && te < 3;
      if (k == 0) {
        EXPECT_FALSE(e.face_down);
      } else {
        chose_down += e.face_down == down;
      }
    }
  }
  std::printf("L-shaped plate on the floor, 10 views face up / 10 face down: within 10 deg and 3 mm, up only %d / %d, "
              "both ways up %d / %d; the right way up chosen in %d of 20\n",
              right[0][0], right[1][0], right[0][1], right[1][1], chose_down);
  // At this commit: up only 9 / 0, both ways up 9 / 10, chosen right in 20.
  // Before the top face's centroid (ModelCloud::top_centroid_mm) and the
  // box in the choice: 8 / 0, 8 / 6 and 18; the L was posed off its angle
  // about the axis, searched about its origin, 1 mm off its face's centroid.
  EXPECT_EQ(right[1][0], 0);             // face down, posed face up: half a turn off, every time
  EXPECT_EQ(right[0][1], right[0][0]);   // face up: the same poses
  EXPECT_GE(right[0][1], 8);
  EXPECT_GE(right[1][1], 8);             // face down: right
  EXPECT_GE(chose_down, 18);
}

// Known answers for the top face's centroid, where the top-face points'
// centroid lies on the part: the L's by hand, (840 mm2 at (30, 7) + 364 at
// (7, 27)) / 1204 less the mesh's offset (22, 14); the rings' exactly 0, so
// their poses do not change.
TEST(Registration, TheTopFacesCentroidIsWhereItsPointsCentroidLies) {
  const ModelCloud l = make_model_cloud(l_plate(), 2000);
  EXPECT_NEAR(l.top_centroid_mm.x(), 27748.0 / 1204 - 22, 1e-9);
  EXPECT_NEAR(l.top_centroid_mm.y(), 15708.0 / 1204 - 14, 1e-9);
  EXPECT_TRUE(make_model_cloud(l_plate(), 2000).top_centroid_mm == l.top_centroid_mm);
  for (const auto& [name, dims] : {std::pair{"hex", kHex}, std::pair{"round", kCircular}})
    EXPECT_TRUE(make_model_cloud(make_ring_model(name, dims), 2000).top_centroid_mm.isZero()) << name;
  // Turned over, the L's top face is its mirror image in y.
  const ModelCloud t = make_model_cloud(turned_over(l_plate()), 2000);
  EXPECT_NEAR(t.top_centroid_mm.x(), l.top_centroid_mm.x(), 1e-9);
  EXPECT_NEAR(t.top_centroid_mm.y(), -l.top_centroid_mm.y(), 1e-9);
}
