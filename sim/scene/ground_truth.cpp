#include "sim/scene/ground_truth.hpp"

#include <algorithm>
#include <cmath>

namespace binpick::scene {
namespace {

cv::Rect mask_bbox(const cv::Mat& m) {
  int x0 = m.cols, y0 = m.rows, x1 = -1, y1 = -1;
  for (int v = 0; v < m.rows; ++v)
    for (int u = 0; u < m.cols; ++u)
      if (m.at<uchar>(v, u)) {
        x0 = std::min(x0, u);
        y0 = std::min(y0, v);
        x1 = std::max(x1, u);
        y1 = std::max(y1, v);
      }
  if (x1 < 0) return {-1, -1, -1, -1};
  return {x0, y0, x1 - x0 + 1, y1 - y0 + 1};
}

}  // namespace

FrameGroundTruth compute_ground_truth(const render::RayScene& scene, const sensor::ToFSensor& sensor,
                                      const Isometry3& T_world_cam, const std::vector<GtObjectInput>& objects,
                                      const cv::Mat& ids, const cv::Mat& depth_mm) {
  const CameraModel& cam = sensor.params().camera;
  FrameGroundTruth gt;
  gt.T_world_cam = T_world_cam;
  gt.instance_ids = ids.clone();
  const Isometry3 T_cam_world = T_world_cam.inverse();
  const Eigen::Vector3f org = T_world_cam.translation().cast<float>();
  const Eigen::Matrix3f R = T_world_cam.linear().cast<float>();
  for (const auto& o : objects) {
    ObjectGroundTruth g;
    g.id = o.id;
    g.model_index = o.model_index;
    g.class_name = o.class_name;
    g.T_cam_obj = T_cam_world * o.T_world_obj;
    g.mask = cv::Mat(cam.height, cam.width, CV_8U, cv::Scalar(0));
    g.mask_visib = cv::Mat(cam.height, cam.width, CV_8U, cv::Scalar(0));
    // Pixels that can see the object: project its bounding sphere's box.
    const Eigen::Vector3d c = g.T_cam_obj.translation();
    int u0 = 0, u1 = cam.width - 1, v0 = 0, v1 = cam.height - 1;
    if (c.z() - o.bound_radius_mm > 1.0) {
      double umin = 1e9, umax = -1e9, vmin = 1e9, vmax = -1e9;
      for (int k = 0; k < 8; ++k) {
        const Eigen::Vector3d q = c + o.bound_radius_mm * Eigen::Vector3d(k & 1 ? 1 : -1, k & 2 ? 1 : -1, k & 4 ? 1 : -1);
        const Eigen::Vector2d px = cam.project(q);
        umin = std::min(umin, px.x()); umax = std::max(umax, px.x());
        vmin = std::min(vmin, px.y()); vmax = std::max(vmax, px.y());
      }
      u0 = std::max(0, int(std::floor(umin)) - 2); u1 = std::min(cam.width - 1, int(std::ceil(umax)) + 2);
      v0 = std::max(0, int(std::floor(vmin)) - 2); v1 = std::min(cam.height - 1, int(std::ceil(vmax)) + 2);
    }
    for (int v = v0; v <= v1; ++v)
      for (int u = u0; u <= u1; ++u) {
        const Eigen::Vector3f d = R * sensor.centre_dir_cam(u, v);
        if (scene.cast_object(o.id, org, d).object_id != o.id) continue;
        g.mask.at<uchar>(v, u) = 255;
        ++g.px_count_all;
        const int seen = ids.at<int>(v, u);
        if (seen == o.id) {
          g.mask_visib.at<uchar>(v, u) = 255;
          ++g.px_count_visib;
        } else if (seen >= 0) {
          ++g.px_occluded_by_objects;
        }
        if (depth_mm.at<float>(v, u) > 0) ++g.px_count_valid;
      }
    g.visib_fract = g.px_count_all > 0 ? double(g.px_count_visib) / g.px_count_all : 0.0;
    g.bbox_obj = mask_bbox(g.mask);
    g.bbox_visib = mask_bbox(g.mask_visib);
    g.topmost = g.px_count_visib > 0 &&
                g.px_occluded_by_objects <= std::max(2, int(std::floor(0.005 * g.px_count_all)));
    gt.objects.push_back(std::move(g));
  }
  return gt;
}

Isometry3 look_at(const Eigen::Vector3d& position, const Eigen::Vector3d& target) {
  const Eigen::Vector3d z = (target - position).normalized();
  Eigen::Vector3d y_hint = -Eigen::Vector3d::UnitY();
  if (std::abs(z.dot(y_hint)) > 0.99) y_hint = Eigen::Vector3d::UnitX();
  const Eigen::Vector3d x = y_hint.cross(z).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Isometry3 T = Isometry3::Identity();
  T.linear().col(0) = x;
  T.linear().col(1) = y;
  T.linear().col(2) = z;
  T.translation() = position;
  return T;
}

Isometry3 default_T_world_cam(const CameraModel& cam, double outer_x, double outer_y, double wall_h,
                              double min_clearance_mm) {
  // Half field of view from the undistorted image border (10 % margin).
  const Eigen::Vector2d left = cam.pixel_to_normalized({0, cam.cy}), right = cam.pixel_to_normalized({cam.width - 1.0, cam.cy});
  const Eigen::Vector2d top = cam.pixel_to_normalized({cam.cx, 0}), bottom = cam.pixel_to_normalized({cam.cx, cam.height - 1.0});
  const double tan_x = 0.9 * std::min(-left.x(), right.x()), tan_y = 0.9 * std::min(-top.y(), bottom.y());
  const double d = std::max({outer_x / 2 / tan_x, outer_y / 2 / tan_y, min_clearance_mm});
  return look_at({0, 0, wall_h + d}, {0, 0, 0});
}

}  // namespace binpick::scene
