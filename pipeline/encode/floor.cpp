#include "pipeline/encode/floor.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "pipeline/types/error.hpp"

namespace binpick {
namespace {

// The deepest surface that a share of these pixels shows: the deepest
// residual (1 mm bins, 3 bins wide) that at least kPeakShare of the most
// common one's pixels have, then the most common bin up to 3 mm shallower,
// and the mean of the residuals around it.
// Rings lying on the floor make a surface of their own, their height above
// it; a lone deeper pixel (a multipath spike) is too few.
double deepest_peak(const std::vector<float>& r, double max_shift) {
  const int n = 2 * static_cast<int>(std::ceil(max_shift)) + 1, mid = n / 2;
  std::vector<int> h(n, 0);
  for (const float x : r) ++h[std::clamp(static_cast<int>(std::lround(x)) + mid, 0, n - 1)];
  const auto window = [&](int b) { return h[b] + (b > 0 ? h[b - 1] : 0) + (b + 1 < n ? h[b + 1] : 0); };
  int top = 0;
  for (int b = 0; b < n; ++b) top = std::max(top, window(b));
  constexpr double kPeakShare = 0.1;
  int deep = n - 1;
  while (deep > 0 && window(deep) < kPeakShare * top) --deep;
  int best = deep;
  for (int b = std::max(0, deep - 3); b <= deep; ++b)
    if (h[b] > h[best]) best = b;
  // Its centre: the mean of the residuals within 1.5 mm of it, moved there
  // until it stays (a mean shift: the mode of whole-mm depths is often a
  // bin off the centre of their spread).
  double c = best - mid;
  for (int it = 0; it < 20; ++it) {
    double sum = 0;
    int count = 0;
    for (const float x : r)
      if (std::abs(x - c) <= 1.5) sum += x, ++count;
    if (count == 0) break;
    const double next = sum / count;
    const bool settled = std::abs(next - c) < 1e-3;
    c = next;
    if (settled) break;
  }
  return c;
}

// Least squares r = a + b x + c y over the points that keep(point, plane) of the last plane.
template <class Point, class Keep>
Eigen::Vector3d fit_plane(const std::vector<Point>& pts, Eigen::Vector3d plane, int iterations, Keep keep, int* used) {
  for (int it = 0; it < iterations; ++it) {
    Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    int n = 0;
    for (const Point& q : pts) {
      if (!keep(q, plane)) continue;
      const Eigen::Vector3d x(1, q.x, q.y);
      A += x * x.transpose();
      b += q.r * x;
      ++n;
    }
    *used = n;
    if (n < 3) break;
    const Eigen::Vector3d next = A.ldlt().solve(b);
    if (!next.allFinite()) break;
    const bool settled = (next - plane).norm() < 1e-4;
    plane = next;
    if (settled) break;
  }
  return plane;
}

}  // namespace

namespace {

// A pixel whose ray from the config's camera meets the floor: where, its
// normalized coordinates and the floor's depth there.
struct FloorRay {
  int32_t at;
  float x, y;
  double z;
};

bool same_camera(const CameraModel& a, const CameraModel& b) {
  return a.width == b.width && a.height == b.height && a.fx == b.fx && a.fy == b.fy && a.cx == b.cx && a.cy == b.cy &&
         a.k1 == b.k1 && a.k2 == b.k2 && a.k3 == b.k3 && a.p1 == b.p1 && a.p2 == b.p2;
}

std::vector<FloorRay> trace_floor_rays(const CameraModel& cam, const FloorParams& p) {
  const Isometry3 T_bin_cam = p.T_cam_bin.inverse();
  const Eigen::Vector3d o = T_bin_cam.translation();
  const Eigen::Matrix3d R = T_bin_cam.linear();
  const double hx = p.half_x_mm - p.edge_mm, hy = p.half_y_mm - p.edge_mm;
  // Only the pixels within the floor's projected box (grown for the lens's
  // distortion) can see it.
  double u0 = cam.width, v0 = cam.height, u1 = -1, v1 = -1;
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector3d c = p.T_cam_bin * Eigen::Vector3d(k & 1 ? hx : -hx, k & 2 ? hy : -hy, 0);
    if (!(c.z() > 0)) return {};
    const Eigen::Vector2d uv = cam.project(c);
    u0 = std::min(u0, uv.x()), v0 = std::min(v0, uv.y()), u1 = std::max(u1, uv.x()), v1 = std::max(v1, uv.y());
  }
  constexpr int kMargin = 8;
  const cv::Rect box = cv::Rect(cv::Point(int(std::floor(u0)) - kMargin, int(std::floor(v0)) - kMargin),
                                cv::Point(int(std::ceil(u1)) + kMargin + 1, int(std::ceil(v1)) + kMargin + 1)) &
                       cv::Rect(0, 0, cam.width, cam.height);
  std::vector<FloorRay> rays;
  for (int v = box.y; v < box.y + box.height; ++v)
    for (int u = box.x; u < box.x + box.width; ++u) {
      const Eigen::Vector2d xy = cam.pixel_to_normalized({u, v});
      const Eigen::Vector3d dir = R * Eigen::Vector3d(xy.x(), xy.y(), 1);
      if (!(dir.z() < 0)) continue;
      const double z = -o.z() / dir.z();  // the floor point's depth: the ray has z = 1 in the camera
      const Eigen::Vector3d f = o + z * dir;
      if (!(z > 0) || std::abs(f.x()) > hx || std::abs(f.y()) > hy) continue;
      rays.push_back({v * cam.width + u, static_cast<float>(xy.x()), static_cast<float>(xy.y()), z});
    }
  return rays;
}

// The rays depend on the camera and the floor, not the frame: each thread
// keeps the last ones it traced (undistorting every pixel was 2 ms a frame).
const std::vector<FloorRay>& floor_rays(const CameraModel& cam, const FloorParams& p) {
  struct Cache {
    bool valid = false;
    CameraModel cam;
    Isometry3 T_cam_bin;
    double half_x = 0, half_y = 0, edge = 0;
    std::vector<FloorRay> rays;
  };
  thread_local Cache c;
  if (!c.valid || !same_camera(c.cam, cam) || c.T_cam_bin.matrix() != p.T_cam_bin.matrix() ||
      c.half_x != p.half_x_mm || c.half_y != p.half_y_mm || c.edge != p.edge_mm) {
    c.rays = trace_floor_rays(cam, p);
    c.cam = cam, c.T_cam_bin = p.T_cam_bin, c.half_x = p.half_x_mm, c.half_y = p.half_y_mm, c.edge = p.edge_mm;
    c.valid = true;
  }
  return c.rays;
}

}  // namespace

std::vector<FloorPixel> floor_pixels(const cv::Mat& depth, const CameraModel& cam, const FloorParams& p) {
  if (depth.type() != CV_32F || depth.cols != cam.width || depth.rows != cam.height)
    throw make_error("floor", "depth must be a CV_32F image of the camera's size", "Pass a binpick Frame");
  if (!(p.half_x_mm - p.edge_mm > 0) || !(p.half_y_mm - p.edge_mm > 0) || !(p.max_shift_mm > 0))
    throw make_error("floor", "the floor's half sizes must exceed edge_mm, and max_shift_mm must be > 0",
                     "Pass the bin's inner half sizes (FloorParams)");
  std::vector<FloorPixel> out;
  const cv::Mat whole = depth.isContinuous() ? depth : depth.clone();  // FloorRay::at indexes it row after row
  const float* d = whole.ptr<float>(0);
  for (const FloorRay& ray : floor_rays(cam, p)) {
    if (!(d[ray.at] > 0)) continue;
    const double r = d[ray.at] - ray.z;
    if (std::abs(r) <= p.max_shift_mm) out.push_back({ray.x, ray.y, static_cast<float>(r), ray.at});
  }
  return out;
}

FloorShift measure_floor_shift(const cv::Mat& depth, const cv::Mat& ir, const CameraModel& cam, const FloorParams& p) {
  FloorShift s;
  if (!p.follow) return s;
  if (!ir.empty() && (ir.type() != CV_32F || ir.size() != depth.size()))
    throw make_error("floor", "IR must be a CV_32F image of the depth's size", "Pass a binpick Frame");
  const std::vector<FloorPixel> px = floor_pixels(depth, cam, p);
  s.pixels = static_cast<int>(px.size());
  if (px.empty()) return s;
  // A camera turned a little sees the floor as a plane in (x/z, y/z, r):
  // at 3 degrees the paper's floor lies 14 mm deeper at one wall than at
  // the other, more than the rings lying on it are high. So the floor is
  // first found in cells small enough to be flat, each's deepest surface,
  // then the plane through those.
  constexpr int kCells = 6;
  constexpr double kBand = 3.0, kCellBand = 2.5;
  float x0 = px[0].x, x1 = x0, y0 = px[0].y, y1 = y0;
  for (const FloorPixel& q : px) x0 = std::min(x0, q.x), x1 = std::max(x1, q.x), y0 = std::min(y0, q.y), y1 = std::max(y1, q.y);
  std::vector<std::vector<float>> cell_r(kCells * kCells);
  std::vector<Eigen::Vector2d> cell_xy(kCells * kCells, Eigen::Vector2d::Zero());
  const auto cell_of = [&](float v, float lo, float hi) {
    return std::clamp(static_cast<int>((v - lo) / (hi - lo + 1e-9f) * kCells), 0, kCells - 1);
  };
  for (const FloorPixel& q : px) {
    const int c = cell_of(q.y, y0, y1) * kCells + cell_of(q.x, x0, x1);
    cell_r[c].push_back(q.r);
    cell_xy[c] += Eigen::Vector2d(q.x, q.y);
  }
  const size_t min_cell_px = px.size() / (4 * kCells * kCells) + 1;
  std::vector<FloorPixel> cells;  // x, y: the cell's centre; r: its deepest surface; at: none
  for (size_t c = 0; c < cell_r.size(); ++c)
    if (cell_r[c].size() >= min_cell_px) {
      const Eigen::Vector2d m = cell_xy[c] / static_cast<double>(cell_r[c].size());
      cells.push_back({static_cast<float>(m.x()), static_cast<float>(m.y()), static_cast<float>(deepest_peak(cell_r[c], p.max_shift_mm)), -1});
    }
  if (cells.size() < 3) return s;
  // Every plane through three cells; the one that most cells lie on, of
  // those that at most kDeeperShare of the cells lie deeper than: the
  // floor is the deepest surface, but a cell now and then reads deeper (two
  // cells next to a wall, 14 mm deeper, in one randomized frame: the
  // sensor's multipath). Then refitted to the cells on it.
  constexpr double kDeeperShare = 0.1;
  const auto res = [](const FloorPixel& q, const Eigen::Vector3d& pl) { return q.r - pl.dot(Eigen::Vector3d(1, q.x, q.y)); };
  Eigen::Vector3d plane = Eigen::Vector3d::Zero();
  int best_on = 0;
  double best_depth = 0;
  const size_t nc = cells.size();
  const int max_deeper = static_cast<int>(kDeeperShare * nc);
  Eigen::Vector3d centre(1, 0, 0);
  for (const FloorPixel& q : cells) centre += Eigen::Vector3d(0, q.x, q.y) / static_cast<double>(nc);
  std::vector<double> cx(nc), cy(nc), cr(nc);
  for (size_t m = 0; m < nc; ++m) cx[m] = cells[m].x, cy[m] = cells[m].y, cr[m] = cells[m].r;
  for (size_t i = 0; i < nc; ++i)
    for (size_t j = i + 1; j < nc; ++j)
      for (size_t k = j + 1; k < nc; ++k) {
        Eigen::Matrix3d A;
        Eigen::Vector3d b;
        const FloorPixel* c3[3] = {&cells[i], &cells[j], &cells[k]};
        for (int m = 0; m < 3; ++m) A.row(m) << 1, c3[m]->x, c3[m]->y, b[m] = c3[m]->r;
        if (std::abs(A.determinant()) < 1e-6) continue;  // (nearly) in a line
        const Eigen::Vector3d pl = A.partialPivLu().solve(b);
        int on = 0, deeper = 0;
        for (size_t m = 0; m < nc; ++m) {  // res(cells[m], pl), without branches: 7140 planes of 36 cells
          const double e = cr[m] - ((pl[0] + pl[1] * cx[m]) + pl[2] * cy[m]);
          on += std::abs(e) <= kCellBand;
          deeper += e > kCellBand;
        }
        if (deeper > max_deeper) continue;
        const double depth = pl.dot(centre);  // the plane's mean over the cells
        if (on > best_on || (on == best_on && depth > best_depth)) best_on = on, best_depth = depth, plane = pl;
      }
  if (best_on < 3) return s;
  int used = 0;
  plane = fit_plane(cells, plane, 20, [&](const FloorPixel& q, const Eigen::Vector3d& pl) { return std::abs(res(q, pl)) <= kCellBand; }, &used);
  // Refitted to the pixels within kFitBand of it: two passes, not until it
  // settles, as the rings' noisiest pixels within the band would pull it up
  // and then let more of them in.
  constexpr double kFitBand = 2.0;
  plane = fit_plane(px, plane, 2, [&](const FloorPixel& q, const Eigen::Vector3d& pl) { return std::abs(res(q, pl)) <= kFitBand; }, &used);
  // Its pixels: within kBand of it.
  std::vector<float> floor_ir;
  for (const FloorPixel& q : px)
    if (std::abs(res(q, plane)) <= kBand && !ir.empty()) floor_ir.push_back(ir.at<float>(q.at / ir.cols, q.at % ir.cols));
  int inliers = 0;
  for (const FloorPixel& q : px) inliers += std::abs(res(q, plane)) <= kBand;
  s.floor_pixels = inliers;
  if (inliers < p.min_share * px.size()) return s;
  if (!floor_ir.empty()) {
    std::nth_element(floor_ir.begin(), floor_ir.begin() + floor_ir.size() / 2, floor_ir.end());
    s.floor_ir = floor_ir[floor_ir.size() / 2];
    s.ir_threshold_min = p.ir_over_floor > 0 ? p.ir_over_floor * s.floor_ir : 0;
  }
  // The shift: the fitted floor's mean over the floor's pixels.
  double mean = 0;
  for (const FloorPixel& q : px) mean += plane.dot(Eigen::Vector3d(1, q.x, q.y));
  // In whole millimetres (the depth's own resolution and the filter's
  // step), and none under min_shift_mm: that is the sensor's, not the
  // camera's (FloorParams::min_shift_mm).
  const double shift = std::round(mean / px.size());
  s.shift_mm = std::abs(shift) < p.min_shift_mm ? 0.0 : std::clamp(shift, -p.max_shift_mm, p.max_shift_mm);
  s.measured = true;
  return s;
}

EncodeParams shifted(const EncodeParams& e, const FloorShift& s) {
  EncodeParams out = e;
  out.depth_min_mm += s.shift_mm;
  out.depth_max_mm += s.shift_mm;
  out.ir_threshold = std::max(out.ir_threshold, s.ir_threshold_min);
  return out;
}

}  // namespace binpick
