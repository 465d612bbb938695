#pragma once
// A detector that needs no training: the baseline beside YOLO.
//
// In the depth-filtered encoded image the top layer of the pile is what is
// left in ch3. The detector
//   1. estimates the filter level t as the deepest ch3 pixel left, and takes
//      as foreground the bright pixels (median IR >= ch3's threshold) whose
//      median-filtered depth is at most t: a ring is above t once its
//      surface is, not once every pixel's noise is. A 3x3 closing follows;
//   2. cuts the foreground along depth jumps larger than edge_mm between
//      neighbouring pixels (the deeper pixel goes), so that rings stacked at
//      different heights separate;
//   3. labels connected regions (8-connected) and, for each one, takes its
//      median depth z to know how large a ring would appear there
//      (D_px = fx * D_mm / z);
//   4. accepts a region as a ring of a class when
//        - its outer contour's longest side (min-area rectangle) is within
//          tolerance of the class's footprint (across flats .. across corners),
//        - its short / long side ratio is at least min_axis_ratio (a ring
//          tilted by up to acos(min_axis_ratio)),
//        - its area matches the ring's projected annulus within the fill
//          bounds,
//        - it shows the ring's opening: its holes (inner contours) cover at
//          least min_hole_fraction of the projected hole, or, when the outline
//          is open (part of the ring hidden), its convex hull has the ring's
//          projected outer area and it fills no more of the hull than a ring,
//        - it is whole: at most max_open_boundary of its boundary is a reveal
//          front (next to hidden bright pixels of the same surface whose
//          median depth lies beyond t), and
//        - it is not under another object: at most max_occluded_boundary of
//          its boundary lies within two pixels of something nearer by more
//          than edge_mm (and bright enough to be an object, not a wall);
//   5. scores it 1 - the mean relative deviation of size, area and hull area.
// A region too large for any ring is eroded by a pixel and its parts tested
// again (rings that touch in the image). Regions that fail are not reported,
// so the depth filter keeps raising t until a whole ring is clear.
// Known weakness: a ring crossed by a steeply tilted ring that rests on it
// (no depth jump where they touch) can pass as whole and topmost.
// It knows rings only (ObjectModel::ring); other CAD needs YOLO.
#include <string>
#include <vector>

#include "pipeline/detect/detector.hpp"
#include "pipeline/encode/encode.hpp"
#include "pipeline/model/object_model.hpp"

namespace binpick {

struct RingClass {
  int class_id = 0;
  std::string name;
  double outer_min_mm = 0;  // footprint across flats (= diameter when round)
  double outer_max_mm = 0;  // across corners
  double inner_mm = 0;      // hole diameter
  double height_mm = 0;
  double outer_area_mm2 = 0;  // of the outer boundary (hole not subtracted)
};
// Throws binpick::Error if the model is not a generated ring.
RingClass ring_class(const ObjectModel& model, int class_id);

struct GeometricParams {
  double edge_mm = 4.5;             // depth jump that separates regions (a 60 deg tilt gives ~3.2 mm/px)
  double size_tolerance = 0.15;     // on the footprint, relative
  double min_axis_ratio = 0.4;      // tilt up to ~66 degrees
  double min_fill = 0.6, max_fill = 1.8;  // region area / projected annulus area
  double min_hole_fraction = 0.3;   // hole area / projected hole area
  // Or, for a ring whose outline is open: convex hull area / projected outer
  // area within these bounds, and area / hull area at most the flat ring's
  // (1 - hole / outer area) plus this margin.
  double min_hull_fill = 0.7, max_hull_fill = 1.4;
  double solidity_margin = 0.2;
  int min_area_px = 30;
  int split_depth = 2;
  // A region is whole when at most this fraction of its boundary is a reveal
  // front (next to hidden pixels of the same surface, within continue_mm).
  double max_open_boundary = 0.15;
  double continue_mm = 3.0;
  // and at most this fraction lies next to something nearer (under another object).
  double max_occluded_boundary = 0.05;
  double occluder_ir_fraction = 0.5;  // of ch3's IR threshold: tilted rings count, grazing walls do not              // erode-and-split tries for regions too large for one ring
};

class GeometricDetector : public Detector {
 public:
  // `encode` tells which pixels could be foreground (its IR threshold).
  GeometricDetector(std::vector<RingClass> classes, const EncodeParams& encode, GeometricParams params = {});
  std::vector<Detection> detect(const cv::Mat& encoded, const Frame& frame) override;
  std::string name() const override { return "geometric"; }

 private:
  struct Views {
    const cv::Mat& depth_raw;  // CV_32F
    const cv::Mat& depth;      // median-filtered
    const cv::Mat& fg;         // filtered ch3 foreground, closed
    const cv::Mat& ir;         // ch2
    float t_est;               // the filter level: deepest foreground depth
  };
  void test_region(const cv::Mat& mask, cv::Point tl, const Views& im, double fx, int splits,
                   std::vector<Detection>& out) const;
  struct Boundary {
    double open, occluded;
  };
  Boundary boundary(const cv::Mat& mask, cv::Point tl, const Views& im) const;
  std::vector<RingClass> classes_;
  GeometricParams p_;
  int ir_min_u8_;
};

}  // namespace binpick
