#pragma once
// Exact ground truth per frame and object, as BOP defines it (bop_toolkit
// scene_gt.json / scene_gt_info.json), plus `topmost`.
//
// topmost: no other object occludes any part of the object as seen from the
// camera. Exactly: count the pixels of its amodal mask whose centre ray hits
// another object first; the object is topmost if that count is at most
// max(2, 0.5 % of px_count_all). The tolerance absorbs silhouette pixels of
// objects that merely touch in the image; a real overlap covers far more.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "pipeline/types/camera.hpp"
#include "sim/render/ray_scene.hpp"
#include "sim/sensor/tof_sensor.hpp"

namespace binpick::scene {

struct ObjectGroundTruth {
  int id = -1;
  int model_index = -1;
  std::string class_name;
  Isometry3 T_cam_obj = Isometry3::Identity();
  int px_count_all = 0;    // amodal mask (the object rendered alone)
  int px_count_valid = 0;  // amodal pixels with valid depth in the sensor frame
  int px_count_visib = 0;  // visible mask (from the ray ids)
  double visib_fract = 0;  // px_count_visib / px_count_all
  cv::Rect bbox_obj;       // of the amodal mask; (-1, -1, -1, -1) when empty, as BOP
  cv::Rect bbox_visib;
  int px_occluded_by_objects = 0;
  bool topmost = false;
  cv::Mat mask;        // CV_8U amodal mask (255 = object)
  cv::Mat mask_visib;  // CV_8U visible mask
};

struct FrameGroundTruth {
  Isometry3 T_world_cam = Isometry3::Identity();
  cv::Mat instance_ids;  // CV_32S, object id per pixel, render::kStaticHit / kNoHit elsewhere
  std::vector<ObjectGroundTruth> objects;  // every object of the pile, in id order
};

struct GtObjectInput {
  int id;
  int model_index;
  std::string class_name;
  Isometry3 T_world_obj;
  double bound_radius_mm;  // bounds the pixels to cast for the amodal mask
};

// `ids` is the noise-free centre-ray id image of the frame; `depth_mm` the
// sensor's depth (for px_count_valid).
FrameGroundTruth compute_ground_truth(const render::RayScene& scene, const sensor::ToFSensor& sensor,
                                      const Isometry3& T_world_cam, const std::vector<GtObjectInput>& objects,
                                      const cv::Mat& ids, const cv::Mat& depth_mm);

// Default viewpoint: straight down at the bin centre, from the lowest height
// at which the whole bin (walls included) is in view and the wall tops are
// at least `min_clearance_mm` away (the Kinect's 500 mm minimum range + margin).
Isometry3 default_T_world_cam(const CameraModel& camera, double bin_outer_x_mm, double bin_outer_y_mm,
                              double wall_height_mm, double min_clearance_mm = 600);

// A camera at `position` looking at `target`, image y pointing towards -world y
// where possible (x right, y down, z forward).
Isometry3 look_at(const Eigen::Vector3d& position, const Eigen::Vector3d& target);

}  // namespace binpick::scene
