// Ray casting, the ToF sensor model and ground truth: exact answers with the
// noise off, seeded statistics with it on.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdio>
#include <random>
#include <vector>

#include "bench/config/sensor_profile.hpp"
#include "bench/experiments/noise_job.hpp"
#include "pipeline/sources/temporal_fusion.hpp"
#include "pipeline/types/error.hpp"
#include "sim/scene/world.hpp"

using namespace binpick;
using namespace binpick::render;
using namespace binpick::sensor;

namespace {

Mesh box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) { return make_box_mesh(lo, hi); }

// A huge slab whose top face z = 0 is the plane under test, as a static mesh.
Mesh plane_slab(const Isometry3& T_world_plane) {
  return transformed(box({-5000, -5000, -50}, {5000, 5000, 0}), T_world_plane);
}

Isometry3 tilt_about_x(double deg) {
  Isometry3 T = Isometry3::Identity();
  T.linear() = Eigen::AngleAxisd(deg * M_PI / 180, Eigen::Vector3d::UnitX()).toRotationMatrix();
  return T;
}

// Camera at height h above the origin looking straight down.
Isometry3 camera_above(double h) { return scene::look_at({0, 0, h}, {0, 0, 0}); }

// Exact Z of pixel (u, v) for the plane n . X = 0 in world, seen from T_world_cam.
double plane_depth(const CameraModel& cam, const Isometry3& T_world_cam, const Eigen::Vector3d& n_world, int u, int v) {
  const Eigen::Vector2d xy = cam.pixel_to_normalized({double(u), double(v)});
  const Eigen::Vector3d d_world = T_world_cam.linear() * Eigen::Vector3d(xy.x(), xy.y(), 1);
  const Eigen::Vector3d o = T_world_cam.translation();
  return -n_world.dot(o) / n_world.dot(d_world);  // t along a unit-z ray is Z
}

struct PlaneRig {
  RayScene scene{{}, {}};
  Isometry3 T_world_cam;
  Eigen::Vector3d n_world;
  PlaneRig(double distance_mm, double tilt_deg, float albedo) {
    const Isometry3 T_world_plane = tilt_about_x(tilt_deg);
    scene.add_static_mesh(plane_slab(T_world_plane), albedo);
    n_world = T_world_plane.linear().col(2);
    T_world_cam = camera_above(distance_mm);
  }
};

ToFParams only(std::initializer_list<Effect ToFParams::*> effects) {
  ToFParams p = ToFParams::exact();
  for (auto e : effects) (p.*e).enabled = true;
  return p;
}

}  // namespace

TEST(Camera, DistortRoundTripsAndBackProjects) {
  const CameraModel cam;
  for (double u : {0.0, 100.5, 254.878, 511.0})
    for (double v : {0.0, 205.395, 423.0}) {
      const Eigen::Vector2d n = cam.pixel_to_normalized({u, v});
      EXPECT_NEAR((cam.distort_to_pixel(n) - Eigen::Vector2d(u, v)).norm(), 0.0, 1e-6);
      const Eigen::Vector3d p = cam.back_project({u, v}, 1234.5);
      EXPECT_NEAR(p.z(), 1234.5, 1e-9);
      EXPECT_NEAR((cam.project(p) - Eigen::Vector2d(u, v)).norm(), 0.0, 1e-6);
    }
}

TEST(Sensor, PlaneAt1000mmGivesDepth1000EverywhereWithNoiseOff) {
  PlaneRig rig(1000, 0, 0.5f);
  ToFSensor sensor(ToFParams::exact());
  const SensorFrame f = sensor.capture(rig.scene, rig.T_world_cam, 1);
  for (int v = 0; v < f.frame.depth_mm.rows; ++v)
    for (int u = 0; u < f.frame.depth_mm.cols; ++u) ASSERT_NEAR(f.frame.depth_mm.at<float>(v, u), 1000.0, 0.01) << u << "," << v;
  EXPECT_EQ(f.ids.at<int>(200, 250), kStaticHit);
}

TEST(Sensor, TiltedPlaneGivesTheAnalyticDepth) {
  PlaneRig rig(1500, 35, 0.5f);
  ToFSensor sensor(ToFParams::exact());
  const SensorFrame f = sensor.capture(rig.scene, rig.T_world_cam, 1);
  const CameraModel cam;
  for (int v = 0; v < cam.height; v += 7)
    for (int u = 0; u < cam.width; u += 7)
      ASSERT_NEAR(f.frame.depth_mm.at<float>(v, u), plane_depth(cam, rig.T_world_cam, rig.n_world, u, v), 0.01);
}

// A 150 mm box standing on a plane 1000 mm below the camera.
std::unique_ptr<RayScene> box_on_floor() {
  auto scene = std::make_unique<RayScene>(std::vector<const Mesh*>{}, std::vector<float>{});
  scene->add_static_mesh(plane_slab(Isometry3::Identity()), 0.5f);
  scene->add_static_mesh(box({-100, -100, 0}, {100, 100, 150}), 0.5f);
  return scene;
}

TEST(Sensor, BoxEdgeGivesNoMixedPixelsWithOneSample) {
  const auto scene = box_on_floor();
  ToFParams p = ToFParams::exact();
  p.mixed_pixels.enabled = true;
  p.samples_per_pixel = 1;
  const SensorFrame f = ToFSensor(p).capture(*scene, camera_above(1000), 1);
  int top = 0, floor = 0;
  for (int v = 0; v < p.camera.height; ++v)
    for (int u = 0; u < p.camera.width; ++u) {
      // With one ray per pixel nothing is mixed: every depth is its ray's exact hit.
      const float d = f.frame.depth_mm.at<float>(v, u);
      ASSERT_NEAR(d, f.depth_exact_mm.at<float>(v, u), 0.01) << u << "," << v;
      top += std::abs(d - 850) < 0.01;
      floor += std::abs(d - 1000) < 0.01;
    }
  EXPECT_GT(top, 1000);
  EXPECT_GT(floor, 1000);
}

TEST(Sensor, MixedPixelsAppearOnlyNearDepthEdges) {
  const auto scene = box_on_floor();
  ToFParams p = ToFParams::exact();
  p.mixed_pixels.enabled = true;
  p.samples_per_pixel = 4;
  const Isometry3 T = camera_above(1000);
  const SensorFrame f = ToFSensor(p).capture(*scene, T, 1);
  const CameraModel& cam = p.camera;
  int mixed = 0;
  for (int v = 1; v < cam.height - 1; ++v)
    for (int u = 1; u < cam.width - 1; ++u) {
      const float d = f.frame.depth_mm.at<float>(v, u), e = f.depth_exact_mm.at<float>(v, u);
      if (std::abs(d - e) < 1.0) continue;  // a clean pixel (a smooth surface mixes to itself)
      ++mixed;
      // A mixed pixel: its 3x3 neighbourhood spans a depth edge (> 50 mm).
      float lo = 1e9f, hi = 0;
      for (int dv = -1; dv <= 1; ++dv)
        for (int du = -1; du <= 1; ++du) {
          lo = std::min(lo, f.depth_exact_mm.at<float>(v + dv, u + du));
          hi = std::max(hi, f.depth_exact_mm.at<float>(v + dv, u + du));
        }
      EXPECT_GT(hi - lo, 50.0f) << "mixed pixel away from an edge at " << u << "," << v;
    }
  EXPECT_GT(mixed, 50);  // the box outline does produce flying pixels
}

TEST(Sensor, AxialNoiseMatchesFankhauser) {
  // 1 m at 0 deg and 2 m at 60 deg: the measured spread of depth errors,
  // in units of the formula's sigma per pixel, is 1 within 15 %.
  for (const auto& [dist, tilt] : {std::pair{1000.0, 0.0}, std::pair{2000.0, 60.0}}) {
    PlaneRig rig(dist, tilt, 1.0f);
    const ToFParams p = only({&ToFParams::axial_noise, &ToFParams::amplitude_noise});
    ToFSensor sensor(p);
    double sum2 = 0;
    int n = 0;
    for (uint64_t seed = 1; seed <= 8; ++seed) {
      const SensorFrame f = sensor.capture(rig.scene, rig.T_world_cam, seed);
      for (int v = 180; v < 230; ++v)
        for (int u = 230; u < 280; ++u) {
          const double e = f.depth_exact_mm.at<float>(v, u);
          const Eigen::Vector2d xy = p.camera.pixel_to_normalized({double(u), double(v)});
          const Eigen::Vector3d d = (rig.T_world_cam.linear() * Eigen::Vector3d(xy.x(), xy.y(), 1)).normalized();
          const double theta = std::acos(std::abs(d.dot(rig.n_world)));
          const double sigma = ToFSensor::axial_sigma_mm(e, theta);
          const double z = (f.frame.depth_mm.at<float>(v, u) - e) / sigma;
          sum2 += z * z;
          ++n;
        }
    }
    EXPECT_NEAR(std::sqrt(sum2 / n), 1.0, 0.15) << dist << " mm, " << tilt << " deg";
  }
  EXPECT_NEAR(ToFSensor::axial_sigma_mm(1000, 0), 1.3, 1e-12);
}

TEST(Sensor, IrFollowsCosineOverDistanceSquared) {
  PlaneRig rig(1200, 40, 0.6f);
  const ToFParams p = only({&ToFParams::ir_shot_noise});
  const SensorFrame f = ToFSensor(p).capture(rig.scene, rig.T_world_cam, 3);
  double ratio_sum = 0;
  int n = 0;
  for (int v = 20; v < p.camera.height - 20; v += 3)
    for (int u = 20; u < p.camera.width - 20; u += 3) {
      const Eigen::Vector2d xy = p.camera.pixel_to_normalized({double(u), double(v)});
      const Eigen::Vector3d d = rig.T_world_cam.linear() * Eigen::Vector3d(xy.x(), xy.y(), 1);
      const double r_m = f.depth_exact_mm.at<float>(v, u) * d.norm() / 1000;
      const double expected = p.ir_at_1m * 0.6 * std::abs(d.normalized().dot(rig.n_world)) / (r_m * r_m);
      ratio_sum += f.frame.ir.at<float>(v, u) / expected;
      ++n;
    }
  EXPECT_NEAR(ratio_sum / n, 1.0, 0.02);
}

TEST(Sensor, InvalidFractionRisesAtGrazingAngles) {
  double last = -1;
  for (double tilt : {0.0, 40.0, 70.0, 84.0}) {
    PlaneRig rig(1500, tilt, 0.1f);
    const ToFParams p = only({&ToFParams::low_amplitude, &ToFParams::ir_shot_noise, &ToFParams::range_limits});
    const SensorFrame f = ToFSensor(p).capture(rig.scene, rig.T_world_cam, 5);
    int invalid = 0;
    for (int v = 150; v < 260; ++v)
      for (int u = 200; u < 310; ++u) invalid += f.frame.depth_mm.at<float>(v, u) == 0;
    const double frac = invalid / (110.0 * 110.0);
    EXPECT_GE(frac, last) << tilt << " deg";
    last = frac;
  }
  EXPECT_GT(last, 0.5);
}

TEST(Sensor, MultipathBiasesDepthInConcaveCorners) {
  // Floor pixels up to 100 mm from a wall, with and without the wall.
  const Isometry3 T = camera_above(1000);
  const ToFParams p = only({&ToFParams::multipath});
  for (bool wall : {false, true}) {
    RayScene scene({}, {});
    scene.add_static_mesh(plane_slab(Isometry3::Identity()), 0.6f);
    if (wall) scene.add_static_mesh(box({100, -300, 0}, {160, 300, 300}), 0.6f);
    const SensorFrame f = ToFSensor(p).capture(scene, T, 9);
    double bias = 0, lowest = 0;
    int n = 0;
    for (int v = 120; v < 300; ++v)
      for (int u = 0; u < p.camera.width; ++u) {
        const double e = f.depth_exact_mm.at<float>(v, u);
        if (std::abs(e - 1000) > 0.01) continue;  // floor pixels only
        const Eigen::Vector3d X = T * p.camera.back_project({double(u), double(v)}, e);
        if (X.x() < 0 || X.x() > 100) continue;
        const double b = f.frame.depth_mm.at<float>(v, u) - e;
        bias += b;
        lowest = std::min(lowest, b);
        ++n;
      }
    ASSERT_GT(n, 500);
    if (wall) {
      EXPECT_GT(bias / n, 0.2) << "the corner should look deeper";
      EXPECT_GT(lowest, -1e-3) << "an extra bounce only lengthens the path";
    } else {
      EXPECT_NEAR(bias / n, 0.0, 1e-6) << "open floor: the bounce escapes";
    }
  }
}

// Multipath in the corner of the same scene, K bounce rays per pixel,
// static or drawn with each frame's seed: per floor pixel near the wall,
// the depth minus the exact depth.
namespace {

struct CornerScene {
  RayScene scene{{}, {}};
  Isometry3 T = camera_above(1000);
  CornerScene() {
    scene.add_static_mesh(plane_slab(Isometry3::Identity()), 0.6f);
    scene.add_static_mesh(box({100, -300, 0}, {160, 300, 300}), 0.6f);
  }
  // Per-pixel bias of the floor pixels 0-100 mm from the wall, row-major.
  std::vector<double> bias(const ToFParams& p, uint64_t seed) const {
    const SensorFrame f = ToFSensor(p).capture(scene, T, seed);
    std::vector<double> out;
    for (int v = 120; v < 300; ++v)
      for (int u = 0; u < p.camera.width; ++u) {
        const double e = f.depth_exact_mm.at<float>(v, u);
        if (std::abs(e - 1000) > 0.01) continue;
        const Eigen::Vector3d X = T * p.camera.back_project({double(u), double(v)}, e);
        if (X.x() < 0 || X.x() > 100) continue;
        out.push_back(f.frame.depth_mm.at<float>(v, u) - e);
      }
    return out;
  }
};

double mean(const std::vector<double>& x) {
  double s = 0;
  for (const double v : x) s += v;
  return s / x.size();
}

double spread(const std::vector<double>& x) {
  const double m = mean(x);
  double s = 0;
  for (const double v : x) s += (v - m) * (v - m);
  return std::sqrt(s / x.size());
}

}  // namespace

TEST(Sensor, StaticMultipathIsTheSameInEveryFrame) {
  const CornerScene c;
  ToFParams p = only({&ToFParams::multipath});
  // Drawn with each frame's seed (the default): two frames differ.
  EXPECT_NE(c.bias(p, 1), c.bias(p, 2));
  // Static: the same bounce rays, the same depth in every frame.
  p.multipath_static = true;
  const std::vector<double> a = c.bias(p, 1), b = c.bias(p, 2);
  ASSERT_GT(a.size(), 500u);
  EXPECT_EQ(a, b);
  EXPECT_GT(mean(a), 0.2) << "the corner still looks deeper";
}

TEST(Sensor, MoreMultipathRaysGiveTheSameBiasWithLessSpread) {
  const CornerScene c;
  ToFParams p = only({&ToFParams::multipath});
  p.multipath_static = true;
  const std::vector<double> one = c.bias(p, 1);
  p.multipath_rays = 16;
  const std::vector<double> many = c.bias(p, 1);
  ASSERT_EQ(one.size(), many.size());
  std::printf("corner bias, 1 ray: mean %.3f spread %.3f mm; 16 rays: mean %.3f spread %.3f mm\n", mean(one),
              spread(one), mean(many), spread(many));
  // One ray is an unbiased estimate of the same bounce: the means agree,
  // and 16 rays scatter far less about it.
  EXPECT_NEAR(mean(many), mean(one), 0.25 * mean(one));
  EXPECT_LT(spread(many), 0.5 * spread(one));
  for (const double b : many) EXPECT_GT(b, -1e-3) << "an extra bounce only lengthens the path";
}

TEST(Sensor, MultipathSettingsLeaveTheOtherNoiseAlone) {
  // Axial noise and multipath over an open floor, where every bounce ray
  // escapes: the depth is the same whatever the multipath settings, since
  // the frame's noise stream takes the same draws.
  RayScene scene({}, {});
  scene.add_static_mesh(plane_slab(Isometry3::Identity()), 0.6f);
  ToFParams p = only({&ToFParams::multipath, &ToFParams::axial_noise});
  const SensorFrame ref = ToFSensor(p).capture(scene, camera_above(1000), 5);
  p.multipath_rays = 4;
  p.multipath_static = true;
  const SensorFrame other = ToFSensor(p).capture(scene, camera_above(1000), 5);
  EXPECT_EQ(cv::countNonZero(ref.frame.depth_mm != other.frame.depth_mm), 0);
  EXPECT_GT(cv::countNonZero(ref.frame.depth_mm != ref.depth_exact_mm), 1000);  // the noise is there
}

// Lateral noise the way it is usually measured on a real sensor: in one
// frame, the spread of a straight edge's outermost pixels about a line
// fitted through them (px). A plate 150 mm above the floor at 850 mm, turned
// 10 deg so that its edge crosses the pixel grid. Every effect on, only the
// jitter's sigma changed. Known answer: without jitter the spread is the
// pixel grid's alone, 1 / sqrt(12) x cos 10 deg = 0.284 px. With jitter it is less than
// the sigma the simulator draws, because each row's outermost pixel is the
// extreme of several jittered pixels (bench/experiments/NOTES.md, "What the 1.6 px is").
TEST(Sensor, EdgePixelSpreadOfAStraightEdge) {
  const Mesh plate = box({-100, -100, 0}, {100, 100, 150});
  Isometry3 T_world_plate = Isometry3::Identity();
  T_world_plate.linear() = Eigen::AngleAxisd(10 * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  RayScene scene({&plate}, {0.5f});
  scene.add_static_mesh(plane_slab(Isometry3::Identity()), 0.5f);
  scene.set_instances({{0, 0, T_world_plate}});
  const auto spread = [&](double sigma_px) {
    ToFParams p;  // the Kinect v2 defaults
    p.lateral_sigma_px = sigma_px;
    p.lateral_noise.enabled = sigma_px > 0;
    const ToFSensor sensor(p);
    std::vector<Frame> frames;
    for (uint64_t seed = 1; seed <= 10; ++seed) frames.push_back(sensor.capture(scene, camera_above(1000), seed).frame);
    // The plate's left edge, clear of its corners.
    const EdgeSpread e = straight_edge_spread(frames, {100, 180, 256, 232});
    EXPECT_TRUE(e.along_rows);
    EXPECT_NEAR(e.near_mm, 850, 2);
    EXPECT_NEAR(e.far_mm, 1000, 2);
    EXPECT_NEAR(e.slope_deg, 10, 1.5);  // image v runs along -y: the edge turns by the plate's angle
    EXPECT_EQ(e.lines, 10 * 52);
    return e.spread_px;
  };
  const double none = spread(0), kinect = spread(1.6), wide = spread(2.2);
  std::printf("edge-pixel spread: jitter off %.3f px, sigma 1.6 px -> %.3f px, sigma 2.2 px -> %.3f px\n", none, kinect,
              wide);
  EXPECT_NEAR(none, std::cos(10 * M_PI / 180) / std::sqrt(12.0), 0.03);
  EXPECT_GT(kinect, 1.1);
  EXPECT_LT(kinect, 1.45);
  EXPECT_GT(wide, kinect + 0.2);
}

// A plane's depth error over `seeds` frames in the image's middle: its sd
// and the correlation of horizontal neighbours' errors.
struct FlatNoise {
  double sd = 0, neighbours = 0;
};
FlatNoise flat_noise(const ToFSensor& sensor, const PlaneRig& rig, int seeds) {
  double sum2 = 0, cross = 0;
  int n = 0;
  for (int seed = 1; seed <= seeds; ++seed) {
    const SensorFrame g = sensor.capture(rig.scene, rig.T_world_cam, static_cast<uint64_t>(seed));
    const auto err = [&](int u, int v) { return double(g.frame.depth_mm.at<float>(v, u)) - g.depth_exact_mm.at<float>(v, u); };
    for (int v = 150; v < 260; ++v)
      for (int u = 200; u < 310; ++u) sum2 += err(u, v) * err(u, v), cross += err(u, v) * err(u + 1, v), ++n;
  }
  return {std::sqrt(sum2 / n), cross / sum2};
}

// libfreenect2's joint bilateral filter (ToFParams::bilateral_filter). A
// plane stays exact; its noise becomes the kernel's weighted mean over 3x3:
// sd x sqrt(sum k^2) / sum k = 0.334, and horizontal neighbours share 0.678
// of it (the kernel products over their 6 common pixels / sum k^2).
TEST(Sensor, BilateralFilterKeepsAPlaneAndAveragesItsNoiseOver3x3) {
  PlaneRig rig(1000, 0, 1.0f);
  ToFParams exact = ToFParams::exact();
  exact.bilateral_filter.enabled = true;
  const SensorFrame f = ToFSensor(exact).capture(rig.scene, rig.T_world_cam, 1);
  for (int v = 0; v < f.frame.depth_mm.rows; ++v)
    for (int u = 0; u < f.frame.depth_mm.cols; ++u) ASSERT_NEAR(f.frame.depth_mm.at<float>(v, u), 1000.0, 0.01) << u << "," << v;

  ToFParams p = only({&ToFParams::axial_noise});
  const FlatNoise off = flat_noise(ToFSensor(p), rig, 8);
  p.bilateral_filter.enabled = true;
  const FlatNoise on = flat_noise(ToFSensor(p), rig, 8);
  std::printf("plane at 1 m: depth sd %.3f mm -> %.3f mm filtered; neighbours' correlation %.3f -> %.3f\n", off.sd,
              on.sd, off.neighbours, on.neighbours);
  EXPECT_NEAR(on.sd / off.sd, 0.334, 0.02);
  EXPECT_NEAR(off.neighbours, 0.0, 0.03);
  EXPECT_NEAR(on.neighbours, 0.678, 0.03);
}

// The filter's weights by hand on a 3 x 3 image: the centre at 700 mm,
// one neighbour (an edge one, kernel 0.1131098) 100 mm farther, the rest at
// 700 mm, all of one amplitude. At 120 MHz that neighbour's phase is
// 0.5031 rad off, so its weight is 0.1131098 x exp(-7.213475 x (1 - cos
// 0.5031) / 2), and the centre's phasor is the weighted mean. A dark
// neighbour (amplitude / 16 < 3) is left out; the border is kept.
TEST(Sensor, BilateralFilterWeightsAreLibfreenect2s) {
  const ToFParams p;
  std::vector<PixelPhasors> in(9);
  for (auto& px : in) px.dist_mm = {700, 700, 700}, px.amp = {1000, 1000, 1000};
  in[1].dist_mm = {800, 800, 800};  // the neighbour above the centre
  std::vector<PixelPhasors> out;
  std::vector<uint8_t> ok;
  bilateral_filter(in, 3, 3, p, out, ok);
  const double k = 4 * M_PI * 120 / 299792.458, dphi = k * 100;
  const double w = 0.1131098 * std::exp(-1.442695 * 5 * (1 - std::cos(dphi)) / 2);
  const std::complex<double> mean =
      ((1 - 0.1131098) * std::polar(1000.0, k * 700) + w * std::polar(1000.0, k * 800)) / (1 - 0.1131098 + w);
  EXPECT_NEAR(dphi, 0.5031, 1e-4);
  EXPECT_NEAR(out[4].dist_mm[2], (std::arg(mean) + 2 * M_PI) / k, 1e-9);  // 3.52 rad: past pi
  EXPECT_NEAR(out[4].amp[2], std::abs(mean), 1e-9);
  EXPECT_GT(out[4].dist_mm[2], 700.0);
  EXPECT_EQ(ok[4], 1);
  for (int i : {0, 1, 2, 3, 5, 6, 7, 8}) EXPECT_EQ(out[i].dist_mm, in[i].dist_mm) << i;
  in[1].amp = {40, 40, 40};  // dark: left out
  bilateral_filter(in, 3, 3, p, out, ok);
  EXPECT_NEAR(out[4].dist_mm[2], 700, 1e-9);
  EXPECT_NEAR(out[4].amp[2], 1000, 1e-9);
}

// At a 150 mm step the phases differ little (0.75 rad at 120 MHz), so the
// filter blends the edge's pixels; a pixel whose 3x3 window is one surface
// keeps its depth. A pixel 625 mm nearer than all 8 neighbours (half a
// 120 MHz wave: the summed (1 - cos) / 2 is 8 there) fails the max-edge
// test and is dropped with the edge-aware filter, even where the IR (the
// near patch darker) gives that filter no edge to see.
TEST(Sensor, BilateralFilterBlendsAStepAndDropsAPixelFarFromAllItsNeighbours) {
  ToFParams p = ToFParams::exact();
  p.samples_per_pixel = 1;
  p.bilateral_filter.enabled = true;
  const auto scene = box_on_floor();
  const SensorFrame f = ToFSensor(p).capture(*scene, camera_above(1000), 1);
  int blended = 0, kept = 0;
  for (int v = 1; v + 1 < p.camera.height; ++v)
    for (int u = 1; u + 1 < p.camera.width; ++u) {
      const float d = f.frame.depth_mm.at<float>(v, u), e = f.depth_exact_mm.at<float>(v, u);
      bool one_surface = true;
      for (int dv = -1; dv <= 1; ++dv)
        for (int du = -1; du <= 1; ++du) one_surface &= f.depth_exact_mm.at<float>(v + dv, u + du) == e;
      if (one_surface) {
        ASSERT_NEAR(d, e, 0.01) << u << "," << v;
        ++kept;
      } else {
        EXPECT_GT(d, 850.0 - 0.01) << u << "," << v;
        EXPECT_LT(d, 1000.0 + 0.01) << u << "," << v;
        blended += d > 851 && d < 999;
      }
    }
  EXPECT_GT(kept, 100000);
  EXPECT_GT(blended, 500);

  // One pixel on the optical axis sees a 2 mm patch at 1000 mm, the rest a
  // floor at 1625 mm; the patch's albedo (0.5 / 1.625^2) gives it the
  // floor's IR.
  p.camera.k1 = p.camera.k2 = p.camera.k3 = 0;
  p.camera.cx = 256, p.camera.cy = 212;
  p.flying_pixel_filter.enabled = true;
  RayScene speck{{}, {}};
  speck.add_static_mesh(plane_slab(Isometry3::Identity()), 0.5f);
  speck.add_static_mesh(box({-1, -1, 600}, {1, 1, 625}), float(0.5 / (1.625 * 1.625)));
  const auto centre = [&](bool filtered) {
    ToFParams q = p;
    q.bilateral_filter.enabled = filtered;
    const SensorFrame g = ToFSensor(q).capture(speck, camera_above(1625), 1);
    EXPECT_NEAR(g.depth_exact_mm.at<float>(212, 256), 1000, 0.01);
    EXPECT_NEAR(g.frame.depth_mm.at<float>(212, 258), 1625, 0.01);  // the speck is outside its window
    return g.frame.depth_mm.at<float>(212, 256);
  };
  EXPECT_NEAR(centre(false), 1000, 0.01);  // the edge-aware filter alone keeps it
  EXPECT_EQ(centre(true), 0.0f);
}

// assets/sensors/kinect_v2_bilateral.yaml raises the noise before the
// filter so that its output matches kinect_v2.yaml's on a plane at 700 mm
// (a paper pile's top), and its neighbouring pixels' noise is shared.
TEST(Sensor, TheBilateralProfileGivesTheDefaultProfilesFlatNoise) {
  PlaneRig rig(700, 0, 0.55f);
  const auto flat = [&](const char* profile) {
    return flat_noise(ToFSensor(load_sensor_profile(std::string(BINPICK_SOURCE_DIR) + "/assets/sensors/" + profile)), rig, 6);
  };
  const FlatNoise plain = flat("kinect_v2.yaml"), filtered = flat("kinect_v2_bilateral.yaml");
  std::printf("plane at 700 mm: kinect_v2 sd %.3f mm (neighbours %.3f), kinect_v2_bilateral %.3f mm (%.3f)\n", plain.sd,
              plain.neighbours, filtered.sd, filtered.neighbours);
  EXPECT_NEAR(filtered.sd / plain.sd, 1.0, 0.05);
  EXPECT_NEAR(plain.neighbours, 0.0, 0.03);
  EXPECT_GT(filtered.neighbours, 0.55);
}

TEST(Sensor, SameSeedSameFrameDifferentSeedDifferentNoise) {
  PlaneRig rig(900, 20, 0.5f);
  ToFSensor sensor{ToFParams{}};
  const SensorFrame a = sensor.capture(rig.scene, rig.T_world_cam, 7), b = sensor.capture(rig.scene, rig.T_world_cam, 7),
                    c = sensor.capture(rig.scene, rig.T_world_cam, 8);
  EXPECT_EQ(cv::norm(a.frame.depth_mm, b.frame.depth_mm, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a.frame.ir, b.frame.ir, cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm(a.frame.depth_mm, c.frame.depth_mm, cv::NORM_INF), 0.0);
}

// A sensor with other noise on another's ray table (a dataset scene's
// randomized noise) gives the frames a sensor built on its own gives; a
// table of another camera or sample count is refused.
TEST(Sensor, ASensorOnAnothersRayTableGivesTheSameFrames) {
  const auto scene = box_on_floor();
  const ToFSensor base{ToFParams{}};
  ToFParams noisier;
  noisier.scale_noise(1.7);
  EXPECT_DOUBLE_EQ(noisier.lateral_noise.scale, 1.7);
  EXPECT_DOUBLE_EQ(noisier.multipath.scale, 1.0);  // not a random draw's size
  const SensorFrame a = ToFSensor(noisier, base).capture(*scene, camera_above(1000), 3),
                    b = ToFSensor(noisier).capture(*scene, camera_above(1000), 3),
                    c = base.capture(*scene, camera_above(1000), 3);
  EXPECT_EQ(cv::norm(a.frame.depth_mm, b.frame.depth_mm, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a.frame.ir, b.frame.ir, cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm(a.frame.depth_mm, c.frame.depth_mm, cv::NORM_INF), 0.0);
  ToFParams other = noisier;
  other.samples_per_pixel = 2;
  EXPECT_THROW(ToFSensor(other, base), binpick::Error);
  other = noisier;
  other.camera.fx += 1;
  EXPECT_THROW(ToFSensor(other, base), binpick::Error);
}

TEST(Sensor, UnknownKeyInProfileIsAnError) {
  try {
    parse_sensor_profile("axial_noise:\n  enabled: true\n  sclae: 2\n", "kinect.yaml");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("kinect.yaml:3:3: axial_noise.sclae: unknown key"), std::string::npos) << e.what();
  }
}

TEST(Sensor, ProfileReadsTheMultipathRays) {
  const ToFParams p = parse_sensor_profile("multipath:\n  enabled: true\n  rays: 8\n  static: true\n", "kinect.yaml");
  EXPECT_EQ(p.multipath_rays, 8);
  EXPECT_TRUE(p.multipath_static);
  for (const char* bad : {"multipath:\n  rays: 0\n", "multipath:\n  rays: 65\n", "multipath:\n  static: 2\n"}) {
    try {
      parse_sensor_profile(bad, "kinect.yaml");
      ADD_FAILURE() << "no error for " << bad;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("kinect.yaml:2:"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("multipath."), std::string::npos) << e.what();
    }
  }
}

// Values the renderer cannot take are refused when the profile is read, with
// its file named, before any command writes output. Before, a huge lateral
// jitter or tangential distortion aborted inside Embree on a non-finite ray.
TEST(Sensor, ProfileRefusesWhatTheRendererCannotTake) {
  const std::pair<const char*, const char*> cases[] = {
      {"lateral_noise:\n  sigma_px: 60\n", "kinect.yaml: sensor: lateral jitter of 60 px is past 50 px"},
      {"lateral_noise:\n  scale: 40\n", "kinect.yaml: sensor: lateral jitter of 64 px is past 50 px"},
      {"camera:\n  p1: 1e300\n", "no finite ray"},
      {"camera:\n  cx: 1e300\n", "kinect.yaml:2:7: camera.cx: must be >= 0 and <= 512"},
      {"axial_noise:\n  scale: 1e9\n", "kinect.yaml:2:10: axial_noise.scale: must be >= 0 and <= 100"},
      {"range_limits:\n  min_mm: 5000\n", "kinect.yaml:2:11: range_limits.min_mm: must be smaller than max_mm"},
  };
  for (const auto& [yaml, expected] : cases) {
    try {
      parse_sensor_profile(yaml, "kinect.yaml");
      ADD_FAILURE() << "no error for " << yaml;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
    }
  }
  // The bounds themselves are accepted.
  EXPECT_NO_THROW(parse_sensor_profile("lateral_noise:\n  sigma_px: 50\n", "kinect.yaml"));
  EXPECT_NO_THROW(parse_sensor_profile("axial_noise:\n  scale: 100\n", "kinect.yaml"));
}

TEST(Sensor, CommittedProfileEqualsTheBuiltInDefaults) {
  const ToFParams file = load_sensor_profile(std::string(BINPICK_SOURCE_DIR) + "/assets/sensors/kinect_v2.yaml");
  EXPECT_EQ(sensor_profile_to_json(file), sensor_profile_to_json(ToFParams{}));
}

// sensor_profile_to_yaml (`binpick noise --fit`'s sensor_fit.yaml) reads
// back to the same profile, every key included: the shipped ones, and one
// whose every number is off its default.
TEST(Sensor, AProfileWrittenAsYamlReadsBackTheSame) {
  for (const char* name : {"kinect_v2.yaml", "kinect_v2_bilateral.yaml"}) {
    const ToFParams p = load_sensor_profile(std::string(BINPICK_SOURCE_DIR) + "/assets/sensors/" + name);
    EXPECT_EQ(sensor_profile_to_yaml(parse_sensor_profile(sensor_profile_to_yaml(p), "back.yaml")),
              sensor_profile_to_yaml(p)) << name;
  }
  ToFParams p;
  p.lateral_sigma_px = 2.0963907453012291;  // as a fit writes it: the full double
  p.edge_close_delta_mm = 41.5, p.edge_avg_delta_mm = 0.25, p.edge_ab_std_dev_threshold = 0.07;
  p.multipath_static = true, p.bilateral_filter.enabled = true, p.axial_noise.scale = 1.3;
  const ToFParams back = parse_sensor_profile(sensor_profile_to_yaml(p), "back.yaml");
  EXPECT_EQ(back.lateral_sigma_px, p.lateral_sigma_px);
  EXPECT_EQ(back.edge_close_delta_mm, 41.5);
  EXPECT_EQ(back.edge_avg_delta_mm, 0.25);
  EXPECT_EQ(back.edge_ab_std_dev_threshold, 0.07);
  EXPECT_TRUE(back.multipath_static);
  EXPECT_TRUE(back.bilateral_filter.enabled);
  EXPECT_EQ(back.axial_noise.scale, 1.3);
  EXPECT_EQ(sensor_profile_to_json(back), sensor_profile_to_json(p));
}

// Ground truth with real rings.
const ToFSensor& exact_sensor() {
  static const ToFSensor s(ToFParams::exact());
  return s;
}

class GroundTruthTest : public ::testing::Test {
 protected:
  std::vector<ObjectModel> models{make_ring_model("hex_ring", RingParams{45, 30, 5, 6, 0})};
};

TEST_F(GroundTruthTest, LoneRingIsFullyVisibleAndTopmost) {
  physics::Pile pile(physics::BinSpec{}, physics::PhysicsParams{}, models);
  Isometry3 T = Isometry3::Identity();
  T.translation() = Eigen::Vector3d(20, -10, 2.5);
  pile.place(0, T);
  scene::SimWorld world(pile, exact_sensor(), scene::default_T_world_cam(CameraModel{}, 280, 220, 100), 0.3);
  const scene::RenderedFrame f = world.render(1);
  ASSERT_EQ(f.gt.objects.size(), 1u);
  const auto& o = f.gt.objects[0];
  EXPECT_GT(o.px_count_all, 100);
  EXPECT_EQ(o.px_count_visib, o.px_count_all);
  EXPECT_DOUBLE_EQ(o.visib_fract, 1.0);
  EXPECT_TRUE(o.topmost);
  EXPECT_EQ(o.px_count_valid, o.px_count_all);  // noise off: every pixel valid
  // The visible mask is exactly the pixels whose noise-free ray hits the ring.
  for (int v = 0; v < f.gt.instance_ids.rows; ++v)
    for (int u = 0; u < f.gt.instance_ids.cols; ++u)
      ASSERT_EQ(o.mask_visib.at<uchar>(v, u) != 0, f.gt.instance_ids.at<int>(v, u) == o.id);
  // T_cam_obj maps the ring centre to where the camera sees it.
  const Eigen::Vector3d c = (world.T_world_cam().inverse() * T).translation();
  EXPECT_TRUE(o.T_cam_obj.translation().isApprox(c, 1e-9));
  // The mask's bounding box contains the projected centre of the ring.
  const Eigen::Vector2d px = CameraModel{}.project(c);
  EXPECT_TRUE(o.bbox_obj.contains(cv::Point(int(px.x()), int(px.y()))));
}

TEST_F(GroundTruthTest, RingUnderAnotherIsPartlyVisibleAndNotTopmost) {
  physics::Pile pile(physics::BinSpec{}, physics::PhysicsParams{}, models);
  Isometry3 below = Isometry3::Identity(), above = Isometry3::Identity();
  below.translation() = Eigen::Vector3d(0, 0, 2.5);
  above.translation() = Eigen::Vector3d(18, 0, 7.5);  // overlaps half of the lower ring
  const int id_below = pile.place(0, below), id_above = pile.place(0, above);
  scene::SimWorld world(pile, exact_sensor(), scene::default_T_world_cam(CameraModel{}, 280, 220, 100), 0.3);
  const scene::RenderedFrame f = world.render(1);
  const auto& lo = f.gt.objects[id_below];
  const auto& hi = f.gt.objects[id_above];
  EXPECT_LT(lo.visib_fract, 0.95);
  EXPECT_GT(lo.visib_fract, 0.2);
  EXPECT_FALSE(lo.topmost);
  EXPECT_DOUBLE_EQ(hi.visib_fract, 1.0);
  EXPECT_TRUE(hi.topmost);
}

TEST_F(GroundTruthTest, CameraLookingAwayFromTheBinIsAnError) {
  physics::Pile pile(physics::BinSpec{}, physics::PhysicsParams{}, models);
  EXPECT_THROW(scene::SimWorld(pile, exact_sensor(), scene::look_at({0, 0, 800}, {0, 0, 2000}), 0.3), Error);
  EXPECT_THROW(scene::SimWorld(pile, exact_sensor(), scene::look_at({0, 0, 800}, {3000, 0, 0}), 0.3), Error);
}

TEST_F(GroundTruthTest, InstancesUpdateOnlyWhatMoved) {
  physics::Pile pile(physics::BinSpec{}, physics::PhysicsParams{}, models);
  pile.drop({0, 0, 0, 0}, 2);
  scene::SimWorld world(pile, exact_sensor(), scene::default_T_world_cam(CameraModel{}, 280, 220, 100), 0.3);
  world.render(1);
  const int commits = world.ray_scene().commits();
  world.render(2);  // nothing moved: no rebuild
  EXPECT_EQ(world.ray_scene().commits(), commits);
  pile.remove(pile.objects().front().id);
  const scene::RenderedFrame f = world.render(3);
  EXPECT_EQ(world.ray_scene().commits(), commits + 1);
  EXPECT_EQ(world.ray_scene().instance_count(), 3);
  EXPECT_EQ(f.gt.objects.size(), 3u);
}

// Temporal fusion (pipeline/sources/temporal_fusion.hpp): known medians, then
// seeded statistics of the sensor model.
TEST(TemporalFusion, PerPixelMedianOfKnownFrames) {
  std::vector<Frame> frames(3);
  const float depth[3][3] = {{1000, 0, 0}, {1010, 0, 1000}, {990, 1000, 1020}};  // pixels (0,0), (1,0), (0,1)
  for (int i = 0; i < 3; ++i) {
    Frame& f = frames[i];
    f.depth_mm = cv::Mat(2, 2, CV_32F, cv::Scalar(500));
    f.ir = cv::Mat(2, 2, CV_32F, cv::Scalar(100 * (i + 1)));
    f.depth_mm.at<float>(0, 0) = depth[i][0];
    f.depth_mm.at<float>(0, 1) = depth[i][1];
    f.depth_mm.at<float>(1, 0) = depth[i][2];
    f.source_id = "frame" + std::to_string(i);
  }
  const Frame fused = fuse_frames(frames);
  EXPECT_EQ(fused.depth_mm.at<float>(0, 0), 1000.0f);  // median of 1000, 1010, 990
  EXPECT_EQ(fused.depth_mm.at<float>(0, 1), 0.0f);     // valid in 1 frame of 3: invalid
  EXPECT_EQ(fused.depth_mm.at<float>(1, 0), 1010.0f);  // valid in 2 of 3: the mean of the two
  EXPECT_EQ(fused.depth_mm.at<float>(1, 1), 500.0f);
  EXPECT_EQ(fused.ir.at<float>(1, 1), 200.0f);
  EXPECT_EQ(fused.source_id, "frame0");
  // One frame is returned as it is.
  EXPECT_EQ(cv::countNonZero(fuse_frames({frames[1]}).depth_mm != frames[1].depth_mm), 0);
  // Bad input: no frames, a frame of another size.
  EXPECT_THROW(fuse_frames({}), Error);
  frames[2].depth_mm = cv::Mat(3, 2, CV_32F, cv::Scalar(1));
  try {
    fuse_frames(frames);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("frame 2"), std::string::npos) << e.what();
  }
}

// One pixel's depths over the frames (0: invalid), fused alone.
float fuse_pixel(const std::vector<float>& samples, float surface_tol_mm = 3.5f) {
  std::vector<Frame> frames(samples.size());
  for (size_t i = 0; i < samples.size(); ++i) frames[i].depth_mm = cv::Mat(1, 1, CV_32F, cv::Scalar(samples[i]));
  return fuse_frames(frames, surface_tol_mm).depth_mm.at<float>(0, 0);
}

TEST(TemporalFusion, AnEdgePixelTakesTheSurfaceMostFramesSee) {
  // A face at 700 mm seen in 3 frames, the floor 5 mm below in 2: the face's
  // median (the plain median, 700.8, is its deepest sample).
  EXPECT_FLOAT_EQ(fuse_pixel({705.0f, 700.0f, 705.2f, 700.8f, 700.4f}), 700.4f);
  // The floor in 3 frames: the floor's.
  EXPECT_FLOAT_EQ(fuse_pixel({700.0f, 704.6f, 700.4f, 705.2f, 705.0f}), 705.0f);
  // A spike in one frame (multipath) is left out: the mean of the middle two of the other four.
  EXPECT_FLOAT_EQ(fuse_pixel({700.0f, 700.2f, 708.0f, 700.4f, 700.6f}), 700.3f);
  // One surface, noise within the tolerance: the median of all, as before.
  EXPECT_FLOAT_EQ(fuse_pixel({701.0f, 699.0f, 700.0f, 702.0f, 698.5f}), 700.0f);
  // Scattered samples, none a majority's surface: the median of all.
  EXPECT_FLOAT_EQ(fuse_pixel({990.0f, 1010.0f, 1000.0f}), 1000.0f);
  // Valid in 3 of 5 frames: the surface of those 3.
  EXPECT_FLOAT_EQ(fuse_pixel({0.0f, 700.0f, 0.0f, 700.6f, 700.2f}), 700.2f);
  EXPECT_THROW(fuse_pixel({700.0f, 701.0f}, -1.0f), Error);

  // Seeded statistics: 4000 edge pixels, each frame sees the face (700 mm)
  // with probability 0.6 or the floor 5 mm below, under the Kinect v2's
  // axial noise at 700 mm (1.2 mm). Of the pixels fused onto the face, the
  // plain median lies deep on average; the fused depth does not.
  std::mt19937_64 rng(7);
  std::bernoulli_distribution sees_face(0.6);
  std::normal_distribution<float> noise(0.0f, 1.2f);
  double fused_sum = 0, median_sum = 0;
  int fused_n = 0, median_n = 0;
  for (int k = 0; k < 4000; ++k) {
    std::vector<float> z(5);
    for (float& x : z) x = (sees_face(rng) ? 700.0f : 705.0f) + noise(rng);
    const float fused = fuse_pixel(z);
    std::vector<float> sorted = z;
    std::sort(sorted.begin(), sorted.end());
    if (fused < 702.5f) fused_sum += fused - 700.0, ++fused_n;
    if (sorted[2] < 702.5f) median_sum += sorted[2] - 700.0, ++median_n;
  }
  const double fused_bias = fused_sum / fused_n, median_bias = median_sum / median_n;
  std::printf("face pixels: fused %d, bias %+.3f mm; plain median %d, bias %+.3f mm\n", fused_n, fused_bias,
              median_n, median_bias);
  EXPECT_GT(fused_n, 2000);
  EXPECT_LT(std::abs(fused_bias), 0.15);
  EXPECT_GT(median_bias, 0.3);
}

TEST(TemporalFusion, MedianOfFiveFramesCutsDepthNoiseAndEdgeJitter) {
  // Depth noise on a plane at 1 m: the plain median of 5 frames has about
  // sqrt(pi / 10) = 0.56 of one frame's spread (0.531 here); the fused
  // depth, which leaves out samples past 3.5 mm of the surface, 0.566.
  PlaneRig rig(1000, 0, 1.0f);
  const ToFSensor noisy(only({&ToFParams::axial_noise, &ToFParams::amplitude_noise}));
  std::vector<Frame> frames;
  cv::Mat exact;
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    const SensorFrame f = noisy.capture(rig.scene, rig.T_world_cam, seed);
    frames.push_back(f.frame);
    exact = f.depth_exact_mm;
  }
  const auto spread = [&](const cv::Mat& d) {
    double s2 = 0;
    int n = 0;
    for (int v = 150; v < 270; ++v)
      for (int u = 200; u < 310; ++u, ++n) s2 += std::pow(d.at<float>(v, u) - exact.at<float>(v, u), 2);
    return std::sqrt(s2 / n);
  };
  const double ratio = spread(fuse_frames(frames).depth_mm) / spread(frames[0].depth_mm);
  EXPECT_GT(ratio, 0.45);
  EXPECT_LT(ratio, 0.65);
  // Lateral jitter at a box edge (one ray per pixel, so each pixel sees the
  // box top or the floor): the median sees the wrong surface far less often.
  // (the box an object of its own: jitter swaps surfaces between objects only)
  const Mesh cube = box({-100, -100, 0}, {100, 100, 150});
  RayScene scene({&cube}, {0.5f});
  scene.add_static_mesh(plane_slab(Isometry3::Identity()), 0.5f);
  scene.set_instances({{0, 0, Isometry3::Identity()}});
  ToFParams p = only({&ToFParams::lateral_noise});
  p.samples_per_pixel = 1;
  const ToFSensor jitter(p);
  std::vector<Frame> edge;
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    const SensorFrame f = jitter.capture(scene, camera_above(1000), seed);
    edge.push_back(f.frame);
    exact = f.depth_exact_mm;
  }
  const auto wrong = [&](const cv::Mat& d) {
    int n = 0;
    for (int v = 0; v < d.rows; ++v)
      for (int u = 0; u < d.cols; ++u) n += std::abs(d.at<float>(v, u) - exact.at<float>(v, u)) > 50;
    return n;
  };
  const int single = wrong(edge[0].depth_mm), fused = wrong(fuse_frames(edge).depth_mm);
  EXPECT_GT(single, 100);
  EXPECT_LT(fused, 0.7 * single);
  std::printf("depth spread ratio %.3f; wrong-surface pixels: one frame %d, median of 5 %d\n", ratio, single, fused);
}
