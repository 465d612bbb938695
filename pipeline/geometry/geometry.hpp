#pragma once
// Section 3.1 of the paper: back-project a detection region, fit its top
// plane, shift it, and keep the object's points. PCL appears only in the .cpp.
#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "pipeline/types/camera.hpp"

namespace binpick {

using PointCloud = std::vector<Eigen::Vector3f>;  // camera frame, mm

// Back-projects the valid depth pixels inside `region` (and, if given, inside
// `mask`, CV_8U non-zero), undistorting with the camera model.
PointCloud back_project(const cv::Mat& depth_mm, const CameraModel& camera, const cv::Rect& region,
                        const cv::Mat& mask = cv::Mat());

struct PlaneFitParams {
  // Off (ablation): every region point is kept (subsampled to K) and the
  // initial plane faces the camera through their centroid.
  bool enabled = true;
  double ransac_threshold_mm = 1.5;  // inlier distance for the RANSAC plane
  int ransac_iterations = 200;
  // Eq. 5: keep points up to delta beyond the plane (object side). Less than
  // the thinnest ring (5 mm), so the floor seen through a lone ring's hole is
  // not taken for the ring. The Pipeline can set it per model
  // (PipelineParams::delta_height_frac).
  double delta_mm = 3.0;
  double above_mm = 3.0;             // and this far in front of it (noise on the top face)
  int max_points = 400;              // K: uniform subsample of the kept points
  uint64_t seed = 1;                 // the subsample
  // RANSAC's inlier count on a contiguous copy of the points, the same as
  // PCL's count bit for bit (geometry.cpp); false: pcl::SACSegmentation as is.
  bool fast_inlier_count = true;
};

struct PlaneFitResult {
  bool ok = false;
  // Eq. 3-4: n . x + d = 0 with n = (a, b, c), |n| = 1, c >= 0 (n points away
  // from the camera, into the scene).
  Eigen::Vector3f normal = Eigen::Vector3f::UnitZ();
  float d = 0;
  int inliers = 0;
  PointCloud selected;  // the region points kept by Eq. 5, subsampled to K
  PointCloud beyond;    // region points deeper than delta (floor, lower rings), subsampled to K:
                        // free-space evidence for registration (their rays pass the top face)
  Eigen::Vector3f centroid = Eigen::Vector3f::Zero();  // of the plane inliers
};

// Eq. 3-5. Reading of Eq. 5: with n pointing away from the camera, a point x
// lies on the object side of the top plane when -above <= n . x + d <= delta:
// the top face and whatever of the object lies within delta below it. Points
// deeper than that belong to other rings or the bin. K of them are kept,
// drawn uniformly without replacement (k ~ U{1, K} in the paper).
PlaneFitResult fit_plane_and_select(const PointCloud& points, const PlaneFitParams& params);

// RANSAC's inlier count for the plane (a, b, c, d): points with
// |a x + b y + c z + d| < threshold, by binpick's count (fast) or by PCL's
// SampleConsensusModelPlane::countWithinDistance. For the test that they agree.
size_t count_plane_inliers(const PointCloud& points, const Eigen::Vector4f& coef, double threshold, bool fast);

}  // namespace binpick
