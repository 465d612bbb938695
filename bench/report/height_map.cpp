#include "bench/report/height_map.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace binpick {

HeightMap render_height_map(const std::vector<PlacedMesh>& meshes, double x0, double x1, double y0, double y1,
                            double s, double floor_z_mm) {
  HeightMap hm;
  const int w = static_cast<int>(std::ceil((x1 - x0) * s)), h = static_cast<int>(std::ceil((y1 - y0) * s));
  hm.height_mm = cv::Mat(h, w, CV_32F, cv::Scalar(floor_z_mm));
  hm.id = cv::Mat(h, w, CV_32S, cv::Scalar(-1));
  hm.origin_x_mm = x0;
  hm.origin_y_mm = y1;
  hm.px_per_mm = s;
  for (const auto& pm : meshes) {
    for (const auto& f : pm.mesh->faces) {
      Eigen::Vector3d p[3];
      for (int k = 0; k < 3; ++k) {
        const Eigen::Vector3d q = pm.T_world_obj * pm.mesh->vertices[f[k]];
        p[k] = {(q.x() - x0) * s, (y1 - q.y()) * s, q.z()};  // pixel coords + height
      }
      const double area = (p[1].x() - p[0].x()) * (p[2].y() - p[0].y()) - (p[2].x() - p[0].x()) * (p[1].y() - p[0].y());
      if (std::abs(area) < 1e-12) continue;  // vertical face: seen edge-on from above
      const int u0 = std::max(0, static_cast<int>(std::floor(std::min({p[0].x(), p[1].x(), p[2].x()}))));
      const int u1 = std::min(w - 1, static_cast<int>(std::ceil(std::max({p[0].x(), p[1].x(), p[2].x()}))));
      const int v0 = std::max(0, static_cast<int>(std::floor(std::min({p[0].y(), p[1].y(), p[2].y()}))));
      const int v1 = std::min(h - 1, static_cast<int>(std::ceil(std::max({p[0].y(), p[1].y(), p[2].y()}))));
      for (int v = v0; v <= v1; ++v)
        for (int u = u0; u <= u1; ++u) {
          const double px = u + 0.5, py = v + 0.5;  // pixel centre
          const double b1 = ((px - p[0].x()) * (p[2].y() - p[0].y()) - (p[2].x() - p[0].x()) * (py - p[0].y())) / area;
          const double b2 = ((p[1].x() - p[0].x()) * (py - p[0].y()) - (px - p[0].x()) * (p[1].y() - p[0].y())) / area;
          const double b0 = 1 - b1 - b2;
          if (b0 < 0 || b1 < 0 || b2 < 0) continue;
          const float z = static_cast<float>(b0 * p[0].z() + b1 * p[1].z() + b2 * p[2].z());
          if (z > hm.height_mm.at<float>(v, u)) {
            hm.height_mm.at<float>(v, u) = z;
            hm.id.at<int>(v, u) = pm.id;
          }
        }
    }
  }
  return hm;
}

std::vector<unsigned char> height_map_png(const HeightMap& map, double z_min, double z_max) {
  cv::Mat norm;
  map.height_mm.convertTo(norm, CV_8U, 255.0 / (z_max - z_min), -255.0 * z_min / (z_max - z_min));
  cv::Mat color;
  cv::applyColorMap(norm, color, cv::COLORMAP_TURBO);
  // Dark outlines where the top-most object id changes: makes single rings legible.
  for (int v = 1; v < map.id.rows; ++v)
    for (int u = 1; u < map.id.cols; ++u) {
      const int a = map.id.at<int>(v, u);
      if (a != map.id.at<int>(v - 1, u) || a != map.id.at<int>(v, u - 1)) color.at<cv::Vec3b>(v, u) = {20, 20, 20};
    }
  std::vector<unsigned char> png;
  cv::imencode(".png", color, png);
  return png;
}

}  // namespace binpick
