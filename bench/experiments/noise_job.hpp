#pragma once
// `binpick noise`: the sensor's noise as N frames of a still scene show it,
// for simulated frames (sim:CFG, one pile rendered N times with new noise),
// recorded ones (file:DIR, e.g. `binpick capture --frames 30` of a still
// bin) and live ones (kinect[:SERIAL]) alike, so that the ToF model can be set beside a real
// Kinect v2 number for number. Among them: is the noise at an edge
// independent from pixel to pixel (the simulator draws it so), or does an
// edge move as a whole?
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/types/camera.hpp"

namespace binpick {

struct NoiseParams {
  // A pixel is at an edge when its 3x3 neighbourhood's mean depths span at
  // least this (a ring's face against what lies below), flat when they
  // span less than flat_span_mm.
  double edge_span_mm = 10;
  double flat_span_mm = 3;
  double depth_bin_mm = 100;  // temporal std by mean depth, in bins this wide
};

struct DepthBin {
  double from_mm = 0, to_mm = 0;
  int pixels = 0;
  double median_std_mm = 0;
};

// Correlation of the temporal residuals (depth - its mean over the frames)
// of neighbouring pixels: 0 for noise drawn per pixel, 1 for pixels that
// move together. Pearson over all pairs and frames; NaN without pairs.
struct NeighbourCorrelation {
  long pairs = 0;
  double right = 0, down = 0;  // neighbour one pixel to the right / below
};

// Lateral noise as it is usually measured on a real sensor: in one frame,
// how far a straight edge's outermost pixels lie from a line fitted through
// them (px). The region holds one straight edge of a nearer surface against
// a farther one (or no return): near = valid depth under the midpoint of
// the region's 10th and 90th depth percentiles. Rows are scanned if the
// edge runs closer to vertical, columns otherwise, from the far side; each
// line's first near pixel is its edge pixel, and its distance is measured
// across the fitted line. Without noise, an edge at an angle a to the scan
// lines' normal gives the pixel grid's 1 / sqrt(12) x cos a = 0.289 cos a px.
struct PixelRect {
  int u0 = 0, v0 = 0, u1 = 0, v1 = 0;  // [u0, u1) x [v0, v1)
  bool empty() const { return u1 <= u0 || v1 <= v0; }
};
struct EdgeSpread {
  int frames = 0;
  int lines = 0;                 // scan lines with an edge pixel, over all frames
  bool along_rows = true;        // the edge runs closer to vertical: one edge pixel per row
  double near_mm = 0, far_mm = 0;  // the two sides' median depths (far: 0 if no return)
  double spread_px = 0;          // RMS distance of the edge pixels from each frame's fitted line, across it
  double slope_deg = 0;          // the fitted line's angle to the scan lines' normal (mean over frames)
};

struct NoiseStats {
  int frames = 0, width = 0, height = 0;
  double invalid_frac = 0;      // mean over frames of the share of invalid pixels
  double flicker_frac = 0;      // share of pixels valid in some frames but not all
  int valid_pixels = 0;         // valid in every frame (the rest of the numbers are over these)
  int flat_pixels = 0, edge_pixels = 0;
  double flat_median_std_mm = 0;     // temporal std of depth, flat pixels
  double edge_median_std_mm = 0;     // the same at edges (edge jitter shows here)
  double flat_ir_rel_std = 0;        // temporal std / mean of IR, flat pixels (shot noise)
  std::vector<DepthBin> by_depth;    // flat pixels
  NeighbourCorrelation flat, edge;   // pairs of flat pixels; pairs of edge pixels
  std::optional<EdgeSpread> straight_edge;  // run_noise with an --edge-roi
};

// Throws binpick::Error for fewer than 2 frames or frames of different sizes.
NoiseStats still_scene_noise(const std::vector<Frame>& frames, const NoiseParams& params = {});

// Throws binpick::Error for a region outside the frames, without a depth
// edge (sides less than 20 mm apart) or with fewer than 8 scan lines that
// cross it.
EdgeSpread straight_edge_spread(const std::vector<Frame>& frames, const PixelRect& roi);

struct NoiseOptions {
  std::string source;  // sim:CFG | file:DIR (one BOP scene folder of a still scene) | kinect[:SERIAL] (live)
  int frames = 10;     // sim: renders of the first pile; kinect: consecutive frames; file: the first N (0: all)
  std::filesystem::path out;
  std::filesystem::path sensor;  // sim: a sensor profile instead of the config's (--sensor)
  NoiseParams params;
  std::optional<PixelRect> edge_roi;  // also straight_edge_spread over it (--edge-roi)
  // --fit CFG: also the sensor profile under which CFG's scene shows these
  // numbers (bench/experiments/sensor_fit.hpp), as sensor_fit.yaml. Needs
  // edge_roi.
  std::filesystem::path fit;
};

struct SensorFit;

// Checks --out, reads or renders the frames, writes noise.json and
// noise.md (with the command) atomically, and with options.fit
// sensor_fit.yaml (then *fit, if given, holds the fit). Throws
// binpick::Error.
NoiseStats run_noise(const NoiseOptions& options, const std::string& command, SensorFit* fit = nullptr);

}  // namespace binpick
