#include "pipeline/verify/verify.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "pipeline/detect/detector.hpp"
#include "pipeline/types/error.hpp"

namespace binpick {
namespace {

// 10-20 points per pixel for the paper's rings at 0.7 m: no pinholes in their faces.
constexpr size_t kMaxPoints = 30000;
// A model point on a flat face (top or bottom): its normal within 25 deg of the axis.
constexpr double kFlatFaceNormalZ = 0.9;

}  // namespace

double bounds_used(const VerifyResult& r, const VerifyParams& p) {
  const auto share = [](double x, double bound) { return bound > 0 ? x / bound : 0.0; };
  return share(r.occluded_frac, p.max_occluded_frac) + share(r.rim_occluded_frac, p.max_rim_occluded_frac) +
         share(1 - r.support_frac, 1 - p.min_support_frac) + share(r.behind_patch_frac, p.max_behind_patch_frac);
}

cv::Mat model_depth(const ModelCloud& model, const CameraModel& cam, const Isometry3& T_cam_obj, const cv::Rect& box,
                    cv::Mat* flat_face) {
  cv::Mat z(box.size(), CV_32F, cv::Scalar(0));
  if (flat_face) *flat_face = cv::Mat(box.size(), CV_8U, cv::Scalar(0));
  if (box.area() == 0) return z;
  const size_t step = std::max<size_t>(1, model.points.size() / kMaxPoints);
  const Eigen::Matrix3d R = T_cam_obj.linear();
  const Eigen::Vector3d t = T_cam_obj.translation();
  for (size_t i = 0; i < model.points.size(); i += step) {
    const Eigen::Vector3d p = R * model.points[i].cast<double>() + t;
    if (!(p.z() > 1)) continue;
    const Eigen::Vector2d uv = cam.project(p);
    const int u = static_cast<int>(std::floor(uv.x())) - box.x, v = static_cast<int>(std::floor(uv.y())) - box.y;
    if (u < 0 || v < 0 || u >= box.width || v >= box.height) continue;
    float& d = z.at<float>(v, u);
    if (d == 0 || p.z() < d) {
      d = static_cast<float>(p.z());
      if (flat_face && i < model.normals.size())
        flat_face->at<uint8_t>(v, u) = std::abs(model.normals[i].z()) > kFlatFaceNormalZ ? 255 : 0;
    }
  }
  return z;
}

VerifyResult verify_pose(const cv::Mat& depth_mm, const CameraModel& cam, const ModelCloud& model,
                         const Isometry3& T_cam_obj, const cv::Rect& detection_box, const cv::Rect& model_box,
                         const VerifyParams& p, double in_plane_spread_deg) {
  if (depth_mm.type() != CV_32F)
    throw make_error("verify", "depth image must be CV_32F millimetres", "Pass Frame::depth_mm");
  VerifyResult r;
  r.checked = true;
  r.box_iou = box_iou(detection_box, model_box);
  const cv::Rect box = model_box & cv::Rect(0, 0, depth_mm.cols, depth_mm.rows);
  cv::Mat flat;
  const cv::Mat z = model_depth(model, cam, T_cam_obj, box, &flat);
  // Interior pixels only: at the projection's edge a pixel may see the
  // neighbour beside the object, and a small pose error moves the edge.
  // The 3x3 nearest depth of the interior fills any pinhole between model
  // points (which would show the far face) and errs towards "not occluded".
  cv::Mat mask = z > 0, interior, nearest;
  cv::erode(mask, interior, cv::Mat::ones(3, 3, CV_8U), cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, 0);
  cv::Mat far = z.clone();
  far.setTo(1e9f, ~mask);
  cv::erode(far, nearest, cv::Mat::ones(3, 3, CV_8U));  // erosion = 3x3 minimum
  int occluded = 0, supported = 0, rim = 0, rim_occluded = 0;  // rim: mask minus interior
  cv::Mat behind(box.size(), CV_8U, cv::Scalar(0));  // 255: the face is measured behind (max_behind_patch_frac)
  const double rim_occluder_mm = std::max(p.occluder_mm, p.rim_occluder_height_frac * (model.top_z_mm - model.bottom_z_mm));
  for (int v = 0; v < box.height; ++v)
    for (int u = 0; u < box.width; ++u) {
      if (mask.at<uint8_t>(v, u) && !interior.at<uint8_t>(v, u)) {
        const float d = depth_mm.at<float>(box.y + v, box.x + u);
        if (d > 0) {
          ++rim;
          rim_occluded += d < z.at<float>(v, u) - rim_occluder_mm;
        }
      }
      if (!interior.at<uint8_t>(v, u)) continue;
      const float d = depth_mm.at<float>(box.y + v, box.x + u);
      if (!(d > 0)) continue;
      const float zm = nearest.at<float>(v, u);
      ++r.model_px;
      occluded += d < zm - p.occluder_mm;
      supported += std::abs(d - zm) <= p.support_mm;
      if (d > zm + p.support_mm && flat.at<uint8_t>(v, u)) behind.at<uint8_t>(v, u) = 255;
    }
  if (r.model_px > 0) {
    r.occluded_frac = double(occluded) / r.model_px;
    r.support_frac = double(supported) / r.model_px;
    cv::Mat labels, stats, centroids;
    const int n = cv::connectedComponentsWithStats(behind, labels, stats, centroids, 8, CV_32S);
    int largest = 0;
    for (int i = 1; i < n; ++i) largest = std::max(largest, stats.at<int>(i, cv::CC_STAT_AREA));
    r.behind_patch_frac = double(largest) / r.model_px;
  }
  if (rim > 0) r.rim_occluded_frac = double(rim_occluded) / rim;
  if (r.box_iou < p.min_box_iou) r.reason = "box";
  else if (r.model_px == 0 || r.occluded_frac > p.max_occluded_frac) r.reason = "occluded";
  else if (r.rim_occluded_frac > p.max_rim_occluded_frac) r.reason = "rim";
  else if (r.support_frac < p.min_support_frac) r.reason = "support";
  else if (r.behind_patch_frac > p.max_behind_patch_frac) r.reason = "behind";
  else if (in_plane_spread_deg > p.max_in_plane_spread_deg) r.reason = "angle";
  r.bounds_used = bounds_used(r, p);
  if (r.reason.empty() && r.bounds_used > p.max_bounds_used) r.reason = "bounds";
  r.pass = r.reason.empty();
  return r;
}

}  // namespace binpick
