// Live and recorded frame sources: libfreenect2's buffers become binpick
// frames of the true (unmirrored) view, recordings replay through
// FileSource, and a missing device or library is a clear error.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <vector>

#include "bench/experiments/capture_job.hpp"
#include "pipeline/sources/file_source.hpp"
#include "pipeline/sources/freenect2_source.hpp"
#include "pipeline/types/error.hpp"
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
