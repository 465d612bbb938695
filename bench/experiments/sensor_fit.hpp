#pragma once
// `binpick noise --fit CFG`: the sensor profile under which the simulator's
// frames of CFG's scene show the noise that a recording showed. A real
// Kinect v2 capture of a still bin (`binpick capture --frames 30`) answers
// what the simulator can only assume (bench/experiments/NOTES.md, "What the
// 1.6 px is"); this turns that answer into a profile. Two numbers are
// matched, each by one setting, with the rest of CFG's profile as it is:
//   - the flat pixels' median temporal std of depth, by one factor on the
//     axial and the amplitude noise's scales (both make it);
//   - the spread of a straight edge's pixels about a fitted line
//     (straight_edge_spread over the --edge-roi), by lateral_noise.sigma_px.
// Each simulated measurement renders CFG's first pile (the scene `binpick
// noise --source sim:CFG` renders) as many times as the recording has
// frames, with the same noise seeds for every setting tried, so that each
// number moves smoothly with its setting; each setting is found by
// bisection. The recording must show the scene CFG describes (e.g.
// assets/experiments/lateral_plate.yaml: one 120 mm plate in the bin), and
// the region the same edge. Warnings say when that seems not so (another
// edge angle or depth), when a number is out of reach, and when the
// recording's neighbouring pixels share their noise where the profile's do
// not (a filtered sensor: another kind of noise, whatever the two numbers).
#include <string>
#include <vector>

#include "bench/experiments/noise_job.hpp"
#include "bench/experiments/render_job.hpp"

namespace binpick {

struct SensorFitStep {
  double sigma_px = 0, noise_scale = 1;     // lateral_noise.sigma_px; x the axial and amplitude scales
  double spread_px = 0, flat_std_mm = 0;    // what the simulator's frames show with them
  double slope_deg = 0;                     // the fitted edge line's angle (EdgeSpread::slope_deg)
};

struct SensorFit {
  SensorFitStep target;  // the recording's (sigma_px, noise_scale unused)
  SensorFitStep base;    // the simulator under CFG's own profile
  SensorFitStep fitted;  // ... under the fitted one
  std::vector<SensorFitStep> steps;  // every setting tried, in order
  std::vector<std::string> warnings;  // a number out of reach, an edge at another angle
  sensor::ToFParams profile;          // CFG's profile with the fitted settings
};

// target: the recording's statistics, with straight_edge set (over roi).
// Throws binpick::Error (bad region in the simulated frames, and the like).
SensorFit fit_sensor(const ExperimentSpec& spec, const ExperimentModels& models, const NoiseStats& target,
                     const PixelRect& roi, const NoiseParams& params);

}  // namespace binpick
