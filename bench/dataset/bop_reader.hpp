#pragma once
// Reads one frame of a BOP scene folder back (binpick's own sets, or any set
// in that layout): cam_K, depth with depth_scale, ground truth and masks.
#include <Eigen/Core>
#include <filesystem>
#include <opencv2/core.hpp>
#include <vector>

namespace binpick {

struct BopObjectGt {
  int obj_id = 0;
  Eigen::Matrix3d R_cam_obj = Eigen::Matrix3d::Identity();  // cam_R_m2c
  Eigen::Vector3d t_cam_obj_mm = Eigen::Vector3d::Zero();    // cam_t_m2c
  cv::Rect bbox_obj, bbox_visib;
  int px_count_all = 0, px_count_valid = 0, px_count_visib = 0;
  double visib_fract = 0;
  cv::Mat mask_visib;  // CV_8U, empty if the file is missing
};

struct BopFrame {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  double depth_scale = 1;
  cv::Mat depth_mm;  // CV_32F, 0 = invalid
  cv::Mat ir;        // CV_32F, zeros when the set has no ir/
  std::vector<BopObjectGt> objects;
};

// Throws binpick::Error naming the missing or malformed file.
BopFrame read_bop_frame(const std::filesystem::path& scene_dir, int im_id);

}  // namespace binpick
