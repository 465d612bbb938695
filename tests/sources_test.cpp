// Live and recorded frame sources: libfreenect2's buffers become binpick
// frames of the true (unmirrored) view, recordings replay through
// FileSource, a missing device or library is a clear error; and the noise
// statistics of a still scene (binpick noise) give known answers.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <vector>

#include <nlohmann/json.hpp>

#include "bench/experiments/capture_job.hpp"
#include "bench/config/sensor_profile.hpp"
#include "bench/experiments/noise_job.hpp"
#include "bench/experiments/sensor_fit.hpp"
#include "bench/experiments/sim_source.hpp"
#include "pipeline/sources/file_source.hpp"
#include "pipeline/sources/freenect2_source.hpp"
#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"
#include "pipeline/types/rng.hpp"
#include "tests/scratch_dir.hpp"

using namespace binpick;
namespace fs = std::filesystem;

namespace {

fs::path temp(const std::string& name) {
  const fs::path d = binpick::test::scratch_root("sources_test") / name;
  fs::remove_all(d);
  return d;
}

// The Kinect v2 defaults, with a tangential term, so that its sign is tested.
CameraModel true_camera() {
  CameraModel c;
  c.p1 = 0.002;
  c.p2 = -0.003;
  return c;
}

// The tilted plane z = 800 + 0.25 x (mm, camera frame) seen by `c`, and an
// IR image that grows left to right.
void plane_view(const CameraModel& c, cv::Mat& depth, cv::Mat& ir) {
  depth.create(c.height, c.width, CV_32F);
  ir.create(c.height, c.width, CV_32F);
  for (int v = 0; v < c.height; ++v)
    for (int u = 0; u < c.width; ++u) {
      const Eigen::Vector2d n = c.pixel_to_normalized(Eigen::Vector2d(u, v));
      depth.at<float>(v, u) = static_cast<float>(800.0 / (1.0 - 0.25 * n.x()));
      ir.at<float>(v, u) = static_cast<float>(100 * u);
    }
}

// libfreenect2's view of the same scene: mirrored left to right, with the
// calibration of the mirrored image (cx from the right edge, p2 negated).
Freenect2IrParams mirrored_params(const CameraModel& c) {
  Freenect2IrParams p;
  p.fx = static_cast<float>(c.fx);
  p.fy = static_cast<float>(c.fy);
  p.cx = static_cast<float>((c.width - 1) - c.cx);
  p.cy = static_cast<float>(c.cy);
  p.k1 = static_cast<float>(c.k1);
  p.k2 = static_cast<float>(c.k2);
  p.k3 = static_cast<float>(c.k3);
  p.p1 = static_cast<float>(c.p1);
  p.p2 = static_cast<float>(-c.p2);
  return p;
}

// The largest distance (mm, along z) of the frame's back-projected points
// from the true plane, over a grid of pixels.
double worst_plane_error(const Frame& f) {
  double worst = 0;
  for (int v = 10; v < f.camera.height; v += 40)
    for (int u = 10; u < f.camera.width; u += 40) {
      const Eigen::Vector3d p = f.camera.back_project(Eigen::Vector2d(u, v), f.depth_mm.at<float>(v, u));
      worst = std::max(worst, std::abs(p.z() - (800 + 0.25 * p.x())));
    }
  return worst;
}

}  // namespace

TEST(Freenect2, UnmirroredFrameIsTheTrueView) {
  const CameraModel truth = true_camera();
  cv::Mat depth, ir;
  plane_view(truth, depth, ir);
  cv::Mat depth_m, ir_m;  // what libfreenect2 hands over
  cv::flip(depth, depth_m, 1);
  cv::flip(ir, ir_m, 1);

  const CameraModel cam = camera_from_freenect2(mirrored_params(truth), truth.width, truth.height, true);
  EXPECT_NEAR(cam.cx, truth.cx, 1e-4);  // float calibration
  EXPECT_NEAR(cam.p2, truth.p2, 1e-9);
  EXPECT_NEAR(cam.p1, truth.p1, 1e-9);
  const Frame f = frame_from_freenect2(depth_m.ptr<float>(), ir_m.ptr<float>(), truth.width, truth.height, cam, true);
  EXPECT_EQ(cv::norm(f.depth_mm, depth, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(f.ir, ir, cv::NORM_INF), 0.0);
  EXPECT_LT(worst_plane_error(f), 0.05);  // the plane comes back where it is, tilted the right way

  // Kept mirrored (with the mirrored calibration), the same pixels give the
  // mirror image of the bin: the plane tilts the other way.
  const CameraModel cam_m = camera_from_freenect2(mirrored_params(truth), truth.width, truth.height, false);
  const Frame fm = frame_from_freenect2(depth_m.ptr<float>(), ir_m.ptr<float>(), truth.width, truth.height, cam_m, false);
  EXPECT_EQ(cv::norm(fm.depth_mm, depth_m, cv::NORM_INF), 0.0);
  EXPECT_GT(worst_plane_error(fm), 50.0);
}

TEST(Freenect2, InvalidDepthBecomesZeroAndBadBuffersAreClearErrors) {
  CameraModel c;
  c.width = 4;
  c.height = 1;
  const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
  const std::vector<float> depth = {nan, -inf, -3.0f, 812.5f}, ir = {nan, 70000.0f, -5.0f, 1234.0f};
  const Frame f = frame_from_freenect2(depth.data(), ir.data(), 4, 1, c, false);
  EXPECT_EQ(f.depth_mm.at<float>(0, 0), 0.0f);
  EXPECT_EQ(f.depth_mm.at<float>(0, 1), 0.0f);
  EXPECT_EQ(f.depth_mm.at<float>(0, 2), 0.0f);
  EXPECT_EQ(f.depth_mm.at<float>(0, 3), 812.5f);
  EXPECT_EQ(f.ir.at<float>(0, 0), 0.0f);
  EXPECT_EQ(f.ir.at<float>(0, 1), 65535.0f);
  EXPECT_EQ(f.ir.at<float>(0, 2), 0.0f);
  EXPECT_EQ(f.ir.at<float>(0, 3), 1234.0f);
  const Frame u = frame_from_freenect2(depth.data(), ir.data(), 4, 1, c, true);
  EXPECT_EQ(u.depth_mm.at<float>(0, 0), 812.5f);  // flipped

  EXPECT_THROW(frame_from_freenect2(nullptr, ir.data(), 4, 1, c, false), Error);
  EXPECT_THROW(frame_from_freenect2(depth.data(), ir.data(), 2, 2, c, false), Error);
  EXPECT_THROW(camera_from_freenect2(Freenect2IrParams{}, 512, 424, true), Error);  // no calibration
}

TEST(Freenect2, NoDeviceOrNoLibraryIsAClearError) {
  try {
    const Freenect2Source source{Freenect2Params{}};
    GTEST_SKIP() << "a Kinect v2 is connected (serial " << source.serial() << ")";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind("Kinect v2", 0), 0u) << m;
    if (freenect2_available()) {
      EXPECT_NE(m.find("no device found"), std::string::npos) << m;
    } else {
      EXPECT_NE(m.find("-Dfreenect2_DIR="), std::string::npos) << m;
    }
  }
}

TEST(Recording, ReplaysThroughFileSourceFrameForFrame) {
  const CameraModel cam = true_camera();
  std::vector<Frame> frames(2);
  for (int k = 0; k < 2; ++k) {
    plane_view(cam, frames[k].depth_mm, frames[k].ir);
    frames[k].depth_mm += 10.0 * k;
    frames[k].depth_mm.at<float>(3, 5) = 0;  // an invalid pixel
    frames[k].camera = cam;
  }
  const fs::path dir = temp("rec");
  write_recording(dir, frames);
  FileSource src(dir);
  ASSERT_EQ(src.image_ids(), (std::vector<int>{0, 1}));
  Frame f;
  for (int k = 0; src.next(f); ++k) {
    EXPECT_LE(cv::norm(f.depth_mm, frames[k].depth_mm, cv::NORM_INF), 0.05 + 1e-3);  // BOP depth_scale 0.1 mm
    EXPECT_EQ(f.depth_mm.at<float>(3, 5), 0.0f);
    EXPECT_EQ(cv::norm(f.ir, frames[k].ir, cv::NORM_INF), 0.0);
    EXPECT_DOUBLE_EQ(f.camera.cx, cam.cx);
    EXPECT_DOUBLE_EQ(f.camera.p2, cam.p2);
    EXPECT_DOUBLE_EQ(f.camera.k3, cam.k3);
    if (k == 0) {
      EXPECT_LT(worst_plane_error(f), 0.1);
    }
  }
}

// A scene_camera.json whose distortion gives no finite ray, or whose depth
// scale overflows a float, is refused with the file and image named. Before,
// both ran, on rays and depths that were not finite.
TEST(Recording, ACameraWithoutFiniteRaysOrAHugeDepthScaleIsRefused) {
  CameraModel cam = true_camera();
  EXPECT_FALSE(cam.border_pixel_without_finite_ray());
  std::vector<Frame> frames(1);
  plane_view(cam, frames[0].depth_mm, frames[0].ir);
  frames[0].camera = cam;
  auto message = [&](const std::string& name, const std::function<void(nlohmann::json&)>& edit) {
    const fs::path dir = temp(name);
    write_recording(dir, frames);
    nlohmann::json j = nlohmann::json::parse(std::ifstream(dir / "scene_camera.json"));
    edit(j["0"]);
    std::ofstream(dir / "scene_camera.json") << j.dump();
    try {
      FileSource(dir).read(0);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const std::string dist = message("dist", [](nlohmann::json& e) { e["cam_dist"] = {0, 0, 1e300, 0, 0}; });
  EXPECT_NE(dist.find("scene_camera.json: image 0: cam_dist gives pixel (0, 0) no finite ray"), std::string::npos)
      << dist;
  const std::string scale = message("scale", [](nlohmann::json& e) { e["depth_scale"] = 1e300; });
  EXPECT_NE(scale.find("image 0: depth_scale must be > 0 and <= 100"), std::string::npos) << scale;
  EXPECT_EQ(message("fine", [](nlohmann::json&) {}), "no error");
  cam.p1 = 1e300;
  ASSERT_TRUE(cam.border_pixel_without_finite_ray());
  EXPECT_EQ(*cam.border_pixel_without_finite_ray(), Eigen::Vector2i(0, 0));
}

TEST(Recording, BadOutputOrFramesWriteNothing) {
  std::vector<Frame> frames(1);
  plane_view(true_camera(), frames[0].depth_mm, frames[0].ir);
  // A folder that is not empty is left as it was.
  const fs::path full = temp("full");
  fs::create_directories(full);
  std::ofstream(full / "keep.txt") << "mine";
  EXPECT_THROW(write_recording(full, frames), Error);
  EXPECT_EQ(std::distance(fs::directory_iterator(full), fs::directory_iterator()), 1);
  // A frame without IR, or no frames: nothing is made.
  const fs::path out = temp("out");
  std::vector<Frame> bad = frames;
  bad[0].ir = cv::Mat();
  EXPECT_THROW(write_recording(out, bad), Error);
  EXPECT_THROW(write_recording(out, {}), Error);
  EXPECT_FALSE(fs::exists(out));
  // Under a file.
  std::ofstream(temp("file")) << "x";
  EXPECT_THROW(write_recording(binpick::test::scratch_root("sources_test") / "file" / "rec", frames), Error);
}

namespace {

// N frames of a 64 x 48 plane at 1050 mm: per frame and pixel, iid noise of
// sd `pixel_sd`, plus one value per frame and row (sd `row_sd`).
std::vector<Frame> noisy_plane(int n, double pixel_sd, double row_sd, uint64_t seed) {
  PixelRng rng(seed);
  std::vector<Frame> frames(static_cast<size_t>(n));
  for (Frame& f : frames) {
    f.depth_mm.create(48, 64, CV_32F);
    f.ir.create(48, 64, CV_32F);
    for (int v = 0; v < 48; ++v) {
      const double row = row_sd * rng.normal();
      for (int u = 0; u < 64; ++u) {
        f.depth_mm.at<float>(v, u) = static_cast<float>(1050 + row + pixel_sd * rng.normal());
        f.ir.at<float>(v, u) = static_cast<float>(10000 + 100 * rng.normal());
      }
    }
  }
  return frames;
}

}  // namespace

TEST(Noise, IidNoiseOnAPlaneGivesItsSdAndNoCorrelation) {
  const NoiseStats s = still_scene_noise(noisy_plane(30, 1.0, 0.0, 7));
  EXPECT_EQ(s.frames, 30);
  EXPECT_EQ(s.valid_pixels, 64 * 48);
  EXPECT_EQ(s.flat_pixels, 62 * 46);  // the border has no full 3x3
  EXPECT_EQ(s.edge_pixels, 0);
  EXPECT_NEAR(s.flat_median_std_mm, 1.0, 0.03);  // the median of 30-frame sample sds sits just under sd
  EXPECT_NEAR(s.flat_ir_rel_std, 0.01, 0.0005);
  EXPECT_LT(std::abs(s.flat.right), 0.03);
  EXPECT_LT(std::abs(s.flat.down), 0.03);
  EXPECT_TRUE(std::isnan(s.edge.right));  // no edge pairs
  ASSERT_EQ(s.by_depth.size(), 1u);
  EXPECT_EQ(s.by_depth[0].from_mm, 1000);
  EXPECT_EQ(s.invalid_frac, 0.0);
}

TEST(Noise, RowsThatMoveTogetherAreCorrelatedAlongThemOnly) {
  const NoiseStats s = still_scene_noise(noisy_plane(30, 0.2, 0.8, 8));
  // Correlation along a row: 0.8^2 / (0.8^2 + 0.2^2) = 0.94.
  EXPECT_NEAR(s.flat.right, 0.94, 0.03);
  EXPECT_LT(std::abs(s.flat.down), 0.05);
}

namespace {
// A step 20 mm deep between columns 31 and 32, whose edge column 32 shows
// either side at random: per pixel (edge jitter drawn per pixel, as the
// simulator does) or per frame (the whole edge moves at once).
std::vector<Frame> stepped(bool whole_edge) {
  std::vector<Frame> frames = noisy_plane(20, 0.5, 0.0, 9);
  PixelRng rng(10);
  for (Frame& f : frames) {
    const bool frame_far = rng.uniform() < 0.5;
    for (int v = 0; v < 48; ++v) {
      const bool far = whole_edge ? frame_far : rng.uniform() < 0.5;
      for (int u = 32; u < 64; ++u)
        if (u > 32 || far) f.depth_mm.at<float>(v, u) += 20;
    }
  }
  return frames;
}
}  // namespace

TEST(Noise, AnEdgeThatMovesAsAWholeIsCorrelatedAlongIt) {
  const NoiseStats each = still_scene_noise(stepped(false)), whole = still_scene_noise(stepped(true));
  for (const NoiseStats* s : {&each, &whole}) {
    // Column 32 and one of 31 / 33 (whichever sees half the step's mean).
    EXPECT_GE(s->edge_pixels, 2 * 46);
    EXPECT_LE(s->edge_pixels, 3 * 46);
  }
  EXPECT_LT(std::abs(each.edge.down), 0.15);
  EXPECT_GT(whole.edge.down, 0.9);
  EXPECT_LT(std::abs(whole.flat.down), 0.05);
}

TEST(Noise, InvalidPixelsAreCounted) {
  std::vector<Frame> frames = noisy_plane(4, 0.5, 0.0, 11);
  frames[0].depth_mm.at<float>(5, 5) = 0;  // invalid in the first frame only
  frames[1].depth_mm.at<float>(7, 9) = 0;
  frames[2].depth_mm.at<float>(7, 9) = 0;
  const NoiseStats s = still_scene_noise(frames);
  EXPECT_EQ(s.valid_pixels, 64 * 48 - 2);
  EXPECT_DOUBLE_EQ(s.flicker_frac, 2.0 / (64 * 48));
  EXPECT_DOUBLE_EQ(s.invalid_frac, 3.0 / (4 * 64 * 48));
  EXPECT_EQ(s.flat_pixels, 62 * 46 - 2 * 9);  // each invalid pixel takes its 3x3 out
}

TEST(Noise, BadInputIsAClearError) {
  EXPECT_THROW(still_scene_noise(noisy_plane(1, 1, 0, 1)), Error);
  std::vector<Frame> frames = noisy_plane(3, 1, 0, 1);
  frames[2].ir = cv::Mat();
  EXPECT_THROW(still_scene_noise(frames), Error);
  NoiseOptions o;
  o.source = "camera:0";
  o.out = temp("noise_bad");
  EXPECT_THROW(run_noise(o, ""), Error);
  o.source = "kinect";  // no Kinect v2 here (or no libfreenect2)
  EXPECT_THROW(run_noise(o, ""), Error);
  o.source = "sim:" + std::string(BINPICK_SOURCE_DIR) + "/assets/experiments/paper_hex.yaml";
  o.frames = 1;
  EXPECT_THROW(run_noise(o, ""), Error);
  EXPECT_FALSE(fs::exists(o.out));
}

// A near surface (800 mm) left of the edge u = edge(v), a far one (900 mm,
// or no return) right of it.
Frame edge_frame(const std::function<int(int)>& edge, float far_mm = 900) {
  Frame f;
  f.depth_mm.create(48, 64, CV_32F);
  f.ir = cv::Mat(48, 64, CV_32F, cv::Scalar(10000));
  for (int v = 0; v < 48; ++v)
    for (int u = 0; u < 64; ++u) f.depth_mm.at<float>(v, u) = u <= edge(v) ? 800.0f : far_mm;
  return f;
}

TEST(Noise, StraightEdgeSpreadKnownAnswers) {
  // A straight vertical edge: every row's edge pixel on the line.
  EdgeSpread e = straight_edge_spread({edge_frame([](int) { return 20; })}, {0, 0, 64, 48});
  EXPECT_TRUE(e.along_rows);
  EXPECT_EQ(e.lines, 48);
  EXPECT_NEAR(e.spread_px, 0, 1e-9);
  EXPECT_NEAR(e.slope_deg, 0, 1e-9);
  EXPECT_EQ(e.near_mm, 800);
  EXPECT_EQ(e.far_mm, 900);
  // Edge pixels alternating 1 px either side of u = 21: a spread of 1 px
  // (the fitted line's slope is under 0.01).
  e = straight_edge_spread({edge_frame([](int v) { return v % 2 ? 22 : 20; })}, {0, 0, 64, 48});
  EXPECT_NEAR(e.spread_px, 1.0, 0.01);
  // A slanted line of pixels (slope 0.3, rounded): the pixel grid's
  // 1 / sqrt(12) along the rows, x cos(atan 0.3) across the line.
  e = straight_edge_spread({edge_frame([](int v) { return static_cast<int>(std::floor(10 + 0.3 * v)); })},
                           {0, 0, 64, 48});
  EXPECT_NEAR(e.spread_px, 1 / std::sqrt(12.0) / std::sqrt(1 + 0.3 * 0.3), 0.02);
  EXPECT_NEAR(e.slope_deg, std::atan(0.3) * 180 / M_PI, 0.5);
  // The far side may be no return at all.
  e = straight_edge_spread({edge_frame([](int) { return 20; }, 0)}, {0, 0, 64, 48});
  EXPECT_EQ(e.lines, 48);
  EXPECT_EQ(e.far_mm, 0);
  // A horizontal edge (the near surface above row 30) is scanned by columns.
  Frame h = edge_frame([](int) { return 63; });
  h.depth_mm.rowRange(30, 48).setTo(900);
  e = straight_edge_spread({h, h}, {0, 0, 64, 48});
  EXPECT_FALSE(e.along_rows);
  EXPECT_EQ(e.lines, 2 * 64);
  EXPECT_NEAR(e.spread_px, 0, 1e-9);
}

TEST(Noise, StraightEdgeBadRegionsAreClearErrors) {
  const std::vector<Frame> frames = {edge_frame([](int) { return 20; })};
  const auto message = [&](const PixelRect& r) {
    try {
      straight_edge_spread(frames, r);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message({0, 0, 65, 48}).find("reaches outside the 64x48 frame"), std::string::npos);
  EXPECT_NE(message({10, 10, 10, 20}).find("is empty"), std::string::npos);
  EXPECT_NE(message({30, 0, 64, 48}).find("holds no depth edge"), std::string::npos);     // the far side only
  EXPECT_NE(message({0, 0, 64, 5}).find("only 5 scan lines cross the edge"), std::string::npos);
  // Through run_noise: the error comes before anything is written.
  NoiseOptions o;
  o.source = "sim:" + std::string(BINPICK_SOURCE_DIR) + "/assets/experiments/paper_hex.yaml";
  o.frames = 2;
  o.edge_roi = PixelRect{500, 400, 600, 500};  // outside the 512x424 frame: known only once it is rendered
  o.out = temp("noise_bad_roi");
  EXPECT_THROW(run_noise(o, ""), Error);
  EXPECT_FALSE(fs::exists(o.out));
  o.edge_roi = PixelRect{10, 10, 10, 20};  // empty: an error before any work, not a region ignored
  EXPECT_THROW(run_noise(o, ""), Error);
  EXPECT_FALSE(fs::exists(o.out));
}

// The simulator draws its edge jitter per pixel, so along an edge the
// residuals are independent; a recording of a real Kinect v2 through
// `binpick noise` tells whether its edges move as a whole.
TEST(Noise, SimulatedKinectEdgeNoiseIsIndependentPerPixel) {
  NoiseOptions o;
  o.source = "sim:" + std::string(BINPICK_SOURCE_DIR) + "/assets/experiments/paper_hex.yaml";
  o.frames = 6;
  o.out = temp("noise_sim");
  const NoiseStats s = run_noise(o, "binpick noise");
  EXPECT_GT(s.edge_pixels, 2000);
  EXPECT_LT(std::abs(s.edge.right), 0.1);
  EXPECT_LT(std::abs(s.edge.down), 0.1);
  // Fankhauser's axial sd at 0.7-0.8 m, with the amplitude floor (1.2 mm) and 1 mm steps.
  EXPECT_GT(s.flat_median_std_mm, 1.0);
  EXPECT_LT(s.flat_median_std_mm, 1.6);
  EXPECT_TRUE(fs::exists(o.out / "noise.json"));
  EXPECT_NE(read_file(o.out / "noise.md").find("binpick noise"), std::string::npos);
}

// Known answer for `binpick noise --fit`: a recording of lateral_plate.yaml's
// plate made under an edge jitter of 2.1 px and 1.3 x the profile's axial
// and amplitude noise, with noise draws of its own (not the fit's seeds),
// gives those settings back. 16 frames x 26 scan lines: the spread is known
// to about 3.5 %, sigma_px to about 0.09 px.
TEST(SensorFit, ARecordingsEdgeJitterAndFlatNoiseAreFoundAgain) {
  const fs::path cfg = fs::path(BINPICK_SOURCE_DIR) / "assets/experiments/lateral_plate.yaml";
  ExperimentSpec spec = load_experiment(cfg);
  spec.sensor.lateral_sigma_px = 2.1;
  spec.sensor.axial_noise.scale = spec.sensor.amplitude_noise.scale = 1.3;
  const ExperimentModels models = load_models(spec);
  SimSource src(spec, models, 1, 1);
  src.start_scene(0);
  std::vector<Frame> frames;
  for (int k = 0; k < 16; ++k) frames.push_back(src.render(mix_seed(777, static_cast<uint64_t>(k))).sensor.frame);
  const fs::path rec = temp("fit_recording");
  write_recording(rec, frames);
  NoiseOptions o;
  o.source = "file:" + rec.string();
  o.frames = 0;
  o.edge_roi = PixelRect{232, 212, 268, 238};
  o.fit = cfg;
  o.out = temp("fit_out");
  SensorFit fit;
  run_noise(o, "binpick noise", &fit);
  EXPECT_NEAR(fit.fitted.sigma_px, 2.1, 0.25);
  EXPECT_NEAR(fit.fitted.noise_scale, 1.3, 0.08);
  EXPECT_NEAR(fit.fitted.spread_px, fit.target.spread_px, 0.02);
  EXPECT_NEAR(fit.fitted.flat_std_mm, fit.target.flat_std_mm, 0.02);
  EXPECT_DOUBLE_EQ(fit.base.sigma_px, 1.6);  // the config's own profile
  EXPECT_LT(fit.base.spread_px, fit.target.spread_px - 0.1);
  EXPECT_TRUE(fit.warnings.empty()) << fit.warnings.front();
  // The profile written reads back as the fit's, every key included.
  const sensor::ToFParams back = load_sensor_profile(o.out / "sensor_fit.yaml");
  EXPECT_EQ(sensor_profile_to_yaml(back), sensor_profile_to_yaml(fit.profile));
  EXPECT_DOUBLE_EQ(back.lateral_sigma_px, fit.fitted.sigma_px);
  EXPECT_DOUBLE_EQ(back.axial_noise.scale, fit.fitted.noise_scale);
  EXPECT_NE(read_file(o.out / "noise.md").find("## The sensor profile fitted to it"), std::string::npos);
}

// The fit needs an edge and a config that loads; either is refused before
// any work, and nothing is written.
TEST(SensorFit, BadInputIsRefusedBeforeAnyWork) {
  NoiseOptions o;
  o.source = "sim:" + std::string(BINPICK_SOURCE_DIR) + "/assets/experiments/lateral_plate.yaml";
  o.frames = 2;
  o.fit = fs::path(BINPICK_SOURCE_DIR) / "assets/experiments/lateral_plate.yaml";
  o.out = temp("fit_bad");
  const auto error = [&] { return binpick::test::error_of([&] { run_noise(o, ""); }); };
  EXPECT_NE(error().find("Give --edge-roi"), std::string::npos) << error();
  EXPECT_FALSE(fs::exists(o.out));
  o.edge_roi = PixelRect{232, 212, 268, 238};
  o.fit = temp("none") / "missing.yaml";
  EXPECT_NE(error().find("missing.yaml"), std::string::npos) << error();
  EXPECT_FALSE(fs::exists(o.out));
}

// A recording whose neighbouring pixels share their noise (here the
// simulator's libfreenect2 bilateral filter) is another kind of noise than
// the profile draws: the fit matches its two numbers and says so.
TEST(SensorFit, ARecordingOfAnotherKindOfNoiseIsNamed) {
  NoiseOptions o;
  o.source = "sim:" + std::string(BINPICK_SOURCE_DIR) + "/assets/experiments/lateral_plate.yaml";
  o.sensor = fs::path(BINPICK_SOURCE_DIR) / "assets/sensors/kinect_v2_bilateral.yaml";
  o.frames = 4;
  o.edge_roi = PixelRect{232, 212, 268, 238};
  o.fit = fs::path(BINPICK_SOURCE_DIR) / "assets/experiments/lateral_plate.yaml";
  o.out = temp("fit_filtered");
  SensorFit fit;
  run_noise(o, "binpick noise", &fit);
  ASSERT_EQ(fit.warnings.size(), 1u);
  EXPECT_NE(fit.warnings[0].find("neighbouring flat pixels' noise is correlated 0.6"), std::string::npos)
      << fit.warnings[0];
  EXPECT_NE(read_file(o.out / "sensor_fit.yaml").find("# warning: neighbouring flat pixels"), std::string::npos);
  EXPECT_NEAR(fit.fitted.spread_px, fit.target.spread_px, 0.03);
}
