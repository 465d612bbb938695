#include "pipeline/types/camera.hpp"

namespace binpick {

Eigen::Vector2d CameraModel::distort_to_pixel(const Eigen::Vector2d& xy) const {
  const double x = xy.x(), y = xy.y(), r2 = x * x + y * y;
  const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
  const double xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
  const double yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
  return {fx * xd + cx, fy * yd + cy};
}

Eigen::Vector2d CameraModel::pixel_to_normalized(const Eigen::Vector2d& uv) const {
  const Eigen::Vector2d d((uv.x() - cx) / fx, (uv.y() - cy) / fy);
  if (!has_distortion()) return d;
  // Fixed-point iteration as cv::undistortPoints does, then Gauss-Newton
  // polish so that distort(undistort(uv)) == uv to ~1e-9 px.
  Eigen::Vector2d p = d;
  for (int i = 0; i < 8; ++i) {
    const double x = p.x(), y = p.y(), r2 = x * x + y * y;
    const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
    const Eigen::Vector2d delta(2 * p1 * x * y + p2 * (r2 + 2 * x * x), p1 * (r2 + 2 * y * y) + 2 * p2 * x * y);
    p = (d - delta) / radial;
  }
  for (int i = 0; i < 5; ++i) {
    const Eigen::Vector2d err = distort_to_pixel(p) - uv;
    if (err.squaredNorm() < 1e-20) break;
    const double h = 1e-7;
    Eigen::Matrix2d J;
    J.col(0) = (distort_to_pixel(p + Eigen::Vector2d(h, 0)) - distort_to_pixel(p)) / h;
    J.col(1) = (distort_to_pixel(p + Eigen::Vector2d(0, h)) - distort_to_pixel(p)) / h;
    p -= J.inverse() * err;
  }
  return p;
}

Eigen::Vector2d CameraModel::project(const Eigen::Vector3d& p) const {
  return distort_to_pixel(Eigen::Vector2d(p.x() / p.z(), p.y() / p.z()));
}

Eigen::Vector3d CameraModel::back_project(const Eigen::Vector2d& uv, double depth_mm) const {
  const Eigen::Vector2d n = pixel_to_normalized(uv);
  return {n.x() * depth_mm, n.y() * depth_mm, depth_mm};
}

std::optional<Eigen::Vector2i> CameraModel::border_pixel_without_finite_ray() const {
  auto bad = [&](int u, int v) { return !pixel_to_normalized(Eigen::Vector2d(u, v)).allFinite(); };
  for (int u = 0; u < width; ++u) {
    if (bad(u, 0)) return Eigen::Vector2i(u, 0);
    if (bad(u, height - 1)) return Eigen::Vector2i(u, height - 1);
  }
  for (int v = 0; v < height; ++v) {
    if (bad(0, v)) return Eigen::Vector2i(0, v);
    if (bad(width - 1, v)) return Eigen::Vector2i(width - 1, v);
  }
  return std::nullopt;
}

Eigen::Matrix3d CameraModel::K() const {
  Eigen::Matrix3d K;
  K << fx, 0, cx, 0, fy, cy, 0, 0, 1;
  return K;
}

}  // namespace binpick
