#pragma once
// Orthographic top view of a pile: the height (mm above the bin floor) of the
// highest surface under each pixel, rasterised from the meshes. Enough to look
// at a pile until the Kinect sensor model exists.
#include <opencv2/core.hpp>
#include <vector>

#include "pipeline/model/mesh.hpp"
#include "pipeline/types/pose.hpp"

namespace binpick {

struct PlacedMesh {
  const Mesh* mesh;
  Isometry3 T_world_obj;
  int id;
};

struct HeightMap {
  cv::Mat height_mm;  // CV_32F, NaN where nothing is hit
  cv::Mat id;         // CV_32S, -1 where no object (bin or nothing)
  double origin_x_mm, origin_y_mm, px_per_mm;  // pixel (u, v) <-> x = origin_x + u / s, y = origin_y - v / s
};

// Covers [x0, x1] x [y0, y1] (world mm) at px_per_mm; `floor_z_mm` fills the
// background (the bin floor).
HeightMap render_height_map(const std::vector<PlacedMesh>& meshes, double x0, double x1, double y0, double y1,
                            double px_per_mm, double floor_z_mm);

// Colour PNG bytes: turbo colour map over [z_min, z_max], object outlines.
std::vector<unsigned char> height_map_png(const HeightMap& map, double z_min_mm, double z_max_mm);

}  // namespace binpick
