#pragma once
// Recorded frames in the BOP scene layout: scene_camera.json (cam_K,
// depth_scale, optional cam_dist = OpenCV k1 k2 p1 p2 k3), depth/IIIIII.png
// (uint16 x depth_scale = mm) and ir/IIIIII.png (uint16) when the scene has
// ir/ (then one per frame; without ir/ the IR is zeros). binpick's own
// datasets and any recording saved in that layout replay through it.
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/types/camera.hpp"

namespace binpick {

class FileSource {
 public:
  // Throws binpick::Error if the folder or its scene_camera.json is missing or
  // malformed: no images, an id that is not a whole number, fx or fy <= 0,
  // depth_scale <= 0.
  explicit FileSource(const std::filesystem::path& scene_dir);
  // The next frame in image-id order; false when all frames were read.
  // Throws binpick::Error naming the file for a missing or malformed image.
  bool next(Frame& frame);
  const std::vector<int>& image_ids() const { return ids_; }
  Frame read(int im_id) const;

 private:
  struct Cam {
    CameraModel camera;
    double depth_scale = 1;
  };
  std::filesystem::path dir_;
  std::vector<int> ids_;
  std::vector<Cam> cams_;  // parallel to ids_
  bool has_ir_ = false;    // ir/ holds images: every frame needs its own
  size_t next_ = 0;
};

// A depth image (CV_32F mm, 0 = invalid) as a BOP depth PNG's pixels:
// uint16 = mm / depth_scale, rounded, saturated at 65535.
cv::Mat bop_depth16(const cv::Mat& depth_mm, double depth_scale);

// `frames` as the files FileSource reads, image ids 0, 1, ...:
// scene_camera.json (cam_K, cam_dist, depth_scale per image), depth/IIIIII.png
// (bop_depth16) and ir/IIIIII.png (uint16, rounded). Paths are relative to
// the scene folder; the caller writes them (atomically). Throws
// binpick::Error for no frames, or a frame without CV_32F depth and IR of
// one size.
std::vector<std::pair<std::string, std::vector<unsigned char>>> bop_scene_files(const std::vector<Frame>& frames,
                                                                                 double depth_scale = 0.1);

}  // namespace binpick
