#pragma once
// Rigid transforms are named T_a_b: they map points in frame b to frame a,
// e.g. T_cam_obj = T_cam_world * T_world_obj. Translations are in mm.
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>

namespace binpick {

using Isometry3 = Eigen::Isometry3d;

// Row-major 4x4 as 16 numbers (BOP and scene.json use this layout).
inline std::array<double, 16> to_row_major(const Isometry3& T) {
  std::array<double, 16> out{};
  const Eigen::Matrix4d M = T.matrix();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) out[r * 4 + c] = M(r, c);
  return out;
}

inline Isometry3 from_row_major(const std::array<double, 16>& v) {
  Eigen::Matrix4d M;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) M(r, c) = v[r * 4 + c];
  Isometry3 T;
  T.matrix() = M;
  return T;
}

// Largest |(R^T R - I)_ij|: 0 for a rotation, ~1e-5 for one printed to 6
// decimals as BOP's files are, far more for a garbled or scaled matrix.
// With det(R) > 0 it tells a rotation read from a file from anything else.
inline double orthonormality_error(const Eigen::Matrix3d& R) {
  return (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
}

// Angle (rad) between the z axes of two rotations: the tilt of an object.
inline double z_axis_angle(const Eigen::Matrix3d& R_a, const Eigen::Matrix3d& R_b) {
  const double c = R_a.col(2).normalized().dot(R_b.col(2).normalized());
  return std::acos(std::clamp(c, -1.0, 1.0));
}

}  // namespace binpick
