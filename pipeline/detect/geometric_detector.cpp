#include "pipeline/detect/geometric_detector.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <opencv2/imgproc.hpp>

#include "pipeline/types/error.hpp"

namespace binpick {

RingClass ring_class(const ObjectModel& m, int class_id) {
  if (!m.ring)
    throw make_error(m.yaml_path.string(), "the geometric detector knows rings only, and this model is not one",
                     "Use --detector yolo:MODEL_DIR for other CAD");
  const RingParams& r = *m.ring;
  RingClass c;
  c.class_id = class_id;
  c.name = m.class_name;
  c.inner_mm = r.inner_mm;
  c.height_mm = r.height_mm;
  c.outer_min_mm = r.outer_mm;
  if (r.sides == 0) {
    c.outer_max_mm = r.outer_mm;
    c.outer_area_mm2 = M_PI / 4 * r.outer_mm * r.outer_mm;
  } else {  // regular n-gon with inradius F/2
    const double n = r.sides, a = M_PI / n;
    c.outer_max_mm = r.outer_mm / std::cos(a);
    c.outer_area_mm2 = n * (r.outer_mm / 2) * (r.outer_mm / 2) * std::tan(a);
  }
  return c;
}

GeometricDetector::GeometricDetector(std::vector<RingClass> classes, const EncodeParams& encode,
                                     GeometricParams params)
    : classes_(std::move(classes)), p_(params),
      ir_min_u8_(static_cast<int>(std::floor(255 * std::clamp(encode.ir_threshold / encode.ir_max, 0.0, 1.0)))) {
  if (classes_.empty()) throw make_error("geometric detector", "no ring classes", "Pass at least one ring model");
}

namespace {

struct RingTest {
  bool too_large = false;  // larger than any class: maybe touching rings
  int class_id = -1;
  float score = 0;
};

}  // namespace

// Fractions of the region's boundary pixels
//  - next to a pixel that the filter hid (not in the foreground) but that
//    continues the same surface below t: bright enough for ch3, its median
//    depth beyond t and within continue_mm of the boundary's. Such a
//    boundary is a reveal front, not the ring's edge: the object is not yet
//    whole above t;
//  - within two pixels of a pixel nearer the camera by more than edge_mm
//    and at least occluder_ir_fraction as bright as ch3's threshold (an
//    object, even a steeply tilted one, but not the bin's walls, which the
//    camera sees at grazing angles): the region is partly under another
//    object, so it is not topmost.
GeometricDetector::Boundary GeometricDetector::boundary(const cv::Mat& m, cv::Point tl, const Views& im) const {
  const int W = im.depth.cols, H = im.depth.rows;
  int boundary = 0, open = 0, occluded = 0;
  for (int v = 0; v < m.rows; ++v)
    for (int u = 0; u < m.cols; ++u) {
      if (!m.at<uchar>(v, u)) continue;
      const int x = tl.x + u, y = tl.y + v;
      bool edge = false, opens = false, under = false;
      const float d = im.depth.at<float>(y, x);
      for (int dy = -2; dy <= 2; ++dy)
        for (int dx = -2; dx <= 2; ++dx) {
          const int qu = u + dx, qv = v + dy, qx = x + dx, qy = y + dy;
          if ((qu >= 0 && qv >= 0 && qu < m.cols && qv < m.rows && m.at<uchar>(qv, qu)) || qx < 0 || qy < 0 ||
              qx >= W || qy >= H)
            continue;
          // Two pixels out for the occluder (the jump cut leaves a one-pixel
          // gap); bright, so that the bin's walls do not count.
          const bool valid = im.depth_raw.at<float>(qy, qx) > 0;
          const int ir = im.ir.at<uchar>(qy, qx);
          const bool bright = ir >= ir_min_u8_;
          const float e = im.depth.at<float>(qy, qx);
          if (valid && ir >= p_.occluder_ir_fraction * ir_min_u8_ && e < d - p_.edge_mm) under = true;
          if (std::abs(dx) > 1 || std::abs(dy) > 1) continue;
          edge = true;
          if (!im.fg.at<uchar>(qy, qx) && valid && bright && e > im.t_est && std::abs(e - d) <= p_.continue_mm)
            opens = true;
        }
      if (!edge) under = false;
      boundary += edge;
      open += opens;
      occluded += under;
    }
  if (!boundary) return {1.0, 1.0};
  return {double(open) / boundary, double(occluded) / boundary};
}

// Tests one region (mask `m` placed at `tl` in the image) for ring shape. If
// it fails for being too large, it may be rings touching in the image:
// erode by one pixel, split, and test the parts (grown back inside `m`).
void GeometricDetector::test_region(const cv::Mat& m, cv::Point tl, const Views& im, double fx, int splits,
                                    std::vector<Detection>& out) const {
  const cv::Mat& depth = im.depth_raw;
  const int area = cv::countNonZero(m);
  if (area < p_.min_area_px) return;
  std::vector<float> z;
  z.reserve(area);
  for (int v = 0; v < m.rows; ++v)
    for (int u = 0; u < m.cols; ++u)
      if (m.at<uchar>(v, u)) z.push_back(depth.at<float>(tl.y + v, tl.x + u));
  std::nth_element(z.begin(), z.begin() + z.size() / 2, z.end());
  const double px_per_mm = fx / z[z.size() / 2];
  std::vector<std::vector<cv::Point>> contours;
  std::vector<cv::Vec4i> hierarchy;
  cv::findContours(m.clone(), contours, hierarchy, cv::RETR_CCOMP, cv::CHAIN_APPROX_NONE);
  int outer = -1;
  double outer_area = -1;
  for (size_t c = 0; c < contours.size(); ++c)
    if (hierarchy[c][3] < 0 && cv::contourArea(contours[c]) > outer_area) {
      outer = static_cast<int>(c);
      outer_area = cv::contourArea(contours[c]);
    }
  if (outer < 0 || contours[outer].size() < 5) return;
  double hole_px = 0;
  for (int c = hierarchy[outer][2]; c >= 0; c = hierarchy[c][0]) hole_px += cv::contourArea(contours[c]);
  const cv::RotatedRect rr = cv::minAreaRect(contours[outer]);
  const double long_mm = std::max(rr.size.width, rr.size.height) / px_per_mm;
  const double ratio = std::min(rr.size.width, rr.size.height) / std::max(1.0f, std::max(rr.size.width, rr.size.height));
  const double sin_tilt = std::sqrt(std::max(0.0, 1 - ratio * ratio));
  const double area_mm2 = area / (px_per_mm * px_per_mm);
  std::vector<cv::Point> hull;
  cv::convexHull(contours[outer], hull);
  const double hull_mm2 = cv::contourArea(hull) / (px_per_mm * px_per_mm);
  const Boundary edge = boundary(m, tl, im);
  RingTest best;
  bool too_large = true;
  for (const RingClass& c : classes_) {
    const double lo = c.outer_min_mm * (1 - p_.size_tolerance), hi = c.outer_max_mm * (1 + p_.size_tolerance);
    const double hole_mm2 = M_PI / 4 * c.inner_mm * c.inner_mm;
    const double expect = (c.outer_area_mm2 - hole_mm2) * ratio + c.height_mm * c.outer_min_mm * sin_tilt;
    const double fill = area_mm2 / expect;
    if (long_mm <= hi && fill <= p_.max_fill) too_large = false;
    if (long_mm < lo || long_mm > hi || ratio < p_.min_axis_ratio) continue;
    if (fill < p_.min_fill || fill > p_.max_fill) continue;
    // The ring's opening: a closed hole, or (a ring partly hidden or cut
    // open by the depth filter) the concavity its convex hull reveals.
    const double hole_fraction = hole_px / (px_per_mm * px_per_mm) / (hole_mm2 * ratio);
    const double hull_fill = hull_mm2 / (c.outer_area_mm2 * ratio + c.height_mm * c.outer_min_mm * sin_tilt);
    const double solidity = area_mm2 / std::max(hull_mm2, 1e-9);
    const double solidity_flat = 1 - hole_mm2 / c.outer_area_mm2;
    const bool opening = hole_fraction >= p_.min_hole_fraction ||
                         (hull_fill >= p_.min_hull_fill && hull_fill <= p_.max_hull_fill &&
                          solidity <= solidity_flat + p_.solidity_margin);
    if (!opening || edge.open > p_.max_open_boundary || edge.occluded > p_.max_occluded_boundary) continue;
    const double mid = (c.outer_min_mm + c.outer_max_mm) / 2, half = (c.outer_max_mm - c.outer_min_mm) / 2;
    const double size_dev = std::max(0.0, std::abs(long_mm - mid) - half) / mid;
    const double dev = (size_dev + std::abs(fill - 1) + std::abs(hull_fill - 1)) / 3;
    const float score = static_cast<float>(std::clamp(1 - dev, 0.05, 1.0));
    if (score > best.score) {
      best.score = score;
      best.class_id = c.class_id;
    }
  }
  if (best.class_id >= 0) {
    out.push_back({cv::boundingRect(contours[outer]) + tl, best.class_id, best.score});
    return;
  }
  if (!too_large || splits <= 0) return;
  cv::Mat eroded, labels;
  cv::erode(m, eroded, cv::Mat());
  const int n = cv::connectedComponents(eroded, labels, 8, CV_32S);
  if (n <= 2) return;  // erosion did not split it
  for (int i = 1; i < n; ++i) {
    cv::Mat part;
    cv::dilate(labels == i, part, cv::Mat());
    test_region(part & m, tl, im, fx, splits - 1, out);
  }
}

std::vector<Detection> GeometricDetector::detect(const cv::Mat& encoded, const Frame& frame) {
  const cv::Mat& depth_raw = frame.depth_mm;
  cv::Mat depth;
  cv::medianBlur(depth_raw, depth, 3);  // keeps edges, halves the noise in the jump test
  const int W = encoded.cols, H = encoded.rows;
  cv::Mat ch[3], ir;
  cv::split(encoded, ch);
  cv::medianBlur(ch[1], ir, 3);
  // The filter level t, estimated as the deepest ch3 pixel left (the
  // detector sees only the filtered image).
  float t_est = 0;
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u)
      if (ch[2].at<uchar>(v, u)) t_est = std::max(t_est, depth_raw.at<float>(v, u));
  // Foreground: bright surfaces whose median depth is at most t. Near t a
  // noisy surface is revealed pixel by pixel; its median depth decides, so a
  // ring counts as above t once its surface is, not once each pixel's noise
  // is. A 3x3 closing fills what is left; the depth cuts come after it.
  cv::Mat fg(H, W, CV_8U, cv::Scalar(0));
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u) {
      const float d = depth.at<float>(v, u);
      if (depth_raw.at<float>(v, u) > 0 && d > 0 && d <= t_est && ir.at<uchar>(v, u) >= ir_min_u8_)
        fg.at<uchar>(v, u) = 255;
    }
  cv::morphologyEx(fg, fg, cv::MORPH_CLOSE, cv::getStructuringElement(cv::MORPH_RECT, {3, 3}));
  // 1. Cut along depth jumps: of two neighbours more than edge_mm apart, the deeper one goes.
  cv::Mat cut = fg.clone();
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u) {
      if (!fg.at<uchar>(v, u)) continue;
      const float d = depth.at<float>(v, u);
      const int nb[2][2] = {{u + 1, v}, {u, v + 1}};
      for (const auto& q : nb) {
        if (q[0] >= W || q[1] >= H || !fg.at<uchar>(q[1], q[0])) continue;
        const float e = depth.at<float>(q[1], q[0]);
        if (e - d > p_.edge_mm) cut.at<uchar>(q[1], q[0]) = 0;
        if (d - e > p_.edge_mm) cut.at<uchar>(v, u) = 0;
      }
    }
  const Views views{depth_raw, depth, fg, ir, t_est};
  // 2. Regions; 3. ring tests.
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(cut, labels, stats, centroids, 8, CV_32S);
  std::vector<Detection> out;
  for (int i = 1; i < n; ++i) {
    if (stats.at<int>(i, cv::CC_STAT_AREA) < p_.min_area_px) continue;
    const cv::Rect box(stats.at<int>(i, cv::CC_STAT_LEFT), stats.at<int>(i, cv::CC_STAT_TOP),
                       stats.at<int>(i, cv::CC_STAT_WIDTH), stats.at<int>(i, cv::CC_STAT_HEIGHT));
    const cv::Rect pad = cv::Rect(box.x - 2, box.y - 2, box.width + 4, box.height + 4) & cv::Rect(0, 0, W, H);
    test_region(labels(pad) == i, pad.tl(), views, frame.camera.fx, p_.split_depth, out);
  }
  return out;
}

}  // namespace binpick
