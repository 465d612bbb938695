#pragma once
// The sensor contract: a pinhole camera with Brown distortion (OpenCV's
// model: k1 k2 p1 p2 k3) and the frames it gives. Camera frame: x right,
// y down, z forward; depth is Z, not the distance along the ray.
#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <optional>
#include <string>

#include "pipeline/types/pose.hpp"

namespace binpick {

struct CameraModel {
  // Kinect v2 depth camera defaults (libfreenect2 factory values, TOOLCHAIN.md).
  int width = 512;
  int height = 424;
  double fx = 365.456, fy = 365.456, cx = 254.878, cy = 205.395;
  double k1 = 0.0905474, k2 = -0.26819, k3 = 0.0950862, p1 = 0, p2 = 0;

  // Normalized undistorted coords (x/z, y/z) -> distorted pixel.
  Eigen::Vector2d distort_to_pixel(const Eigen::Vector2d& xy) const;
  // Distorted pixel -> normalized undistorted coords (x/z, y/z); iterative.
  Eigen::Vector2d pixel_to_normalized(const Eigen::Vector2d& uv) const;
  // Camera-frame point (mm) -> distorted pixel; z must be > 0.
  Eigen::Vector2d project(const Eigen::Vector3d& p_cam) const;
  // Distorted pixel + depth Z (mm) -> camera-frame point (mm).
  Eigen::Vector3d back_project(const Eigen::Vector2d& uv, double depth_mm) const;
  Eigen::Matrix3d K() const;
  // The first pixel of the image's border whose undistorted ray is not
  // finite, if any. A distortion that diverges does so first where the radius
  // is largest, and a ray that is not finite aborts inside Embree or poisons
  // a fit, so sources and the simulator refuse such a camera up front.
  std::optional<Eigen::Vector2i> border_pixel_without_finite_ray() const;
  bool has_distortion() const { return k1 != 0 || k2 != 0 || k3 != 0 || p1 != 0 || p2 != 0; }
};

// One frame from any source (simulation, recording, live Kinect).
struct Frame {
  cv::Mat depth_mm;  // CV_32F, millimetres, 0 = invalid (libfreenect2's convention)
  cv::Mat ir;        // CV_32F amplitude in [0, 65535], as libfreenect2 gives it
  CameraModel camera;
  double timestamp_s = 0;
  std::string source_id;
};

}  // namespace binpick
