#include "bench/experiments/sensor_fit.hpp"

#include <cmath>
#include <cstdio>

#include "pipeline/types/error.hpp"
#include "pipeline/types/rng.hpp"
#include "sim/scene/world.hpp"

namespace binpick {
namespace {

// The profile with one setting for the edge jitter and one factor on the
// flat-surface noise. Both effects are switched on: a fit of them needs them.
sensor::ToFParams with_settings(const sensor::ToFParams& base, double sigma_px, double noise_scale) {
  sensor::ToFParams p = base;
  p.lateral_noise.enabled = true;
  p.lateral_noise.scale = 1;  // sigma_px is then the jitter drawn
  p.lateral_sigma_px = sigma_px;
  p.axial_noise.enabled = p.amplitude_noise.enabled = true;
  p.axial_noise.scale = base.axial_noise.scale * noise_scale;
  p.amplitude_noise.scale = base.amplitude_noise.scale * noise_scale;
  return p;
}

// x in [lo, hi] where f(x) = goal, for f increasing in x: bisection, then
// the line through the last bracket's ends. Out of reach: the nearer end,
// and *out = -1 (below f(lo)) or +1 (above f(hi)).
template <class F>
double solve_increasing(const F& f, double lo, double hi, double goal, int iterations, int* out) {
  double f_lo = f(lo), f_hi = f(hi);
  *out = goal < f_lo ? -1 : goal > f_hi ? 1 : 0;
  if (*out < 0) return lo;
  if (*out > 0) return hi;
  for (int i = 0; i < iterations; ++i) {
    const double mid = 0.5 * (lo + hi), f_mid = f(mid);
    if (f_mid < goal) lo = mid, f_lo = f_mid;
    else hi = mid, f_hi = f_mid;
  }
  return f_hi > f_lo ? lo + (goal - f_lo) / (f_hi - f_lo) * (hi - lo) : 0.5 * (lo + hi);
}

std::string fmt(const char* format, double a, double b = 0, double c = 0) {
  char buf[320];
  std::snprintf(buf, sizeof(buf), format, a, b, c);
  return buf;
}

}  // namespace

SensorFit fit_sensor(const ExperimentSpec& spec, const ExperimentModels& models, const NoiseStats& target,
                     const PixelRect& roi, const NoiseParams& params) {
  if (!target.straight_edge)
    throw make_error("--fit", "needs the recording's straight edge", "Give --edge-roi U0,V0,U1,V1 over one edge");
  if (!std::isfinite(target.flat_median_std_mm) || !std::isfinite(target.straight_edge->spread_px))
    throw make_error("--fit", "the recording shows no flat pixels (or no edge) to measure its noise on",
                     "Record a still scene with flat surfaces, as the config's plate in its bin");
  SensorFit fit;
  fit.target.flat_std_mm = target.flat_median_std_mm;
  fit.target.spread_px = target.straight_edge->spread_px;
  fit.target.slope_deg = target.straight_edge->slope_deg;
  // CFG's first pile, as `binpick noise --source sim:CFG` renders it; it
  // stays still while the settings change.
  scene::check_camera_sees_bin(spec.sensor.camera, experiment_T_world_cam(spec), spec.bin);
  physics::Pile pile(spec.bin, spec.physics, models.models);
  const uint64_t scene_seed = mix_seed(spec.seed, 0);
  pile.drop(models.drop_order, scene_seed);
  double near_mm = 0, flat_corr = 0;
  const auto measure = [&](double sigma_px, double noise_scale) {
    const sensor::ToFSensor sensor(with_settings(spec.sensor, sigma_px, noise_scale));
    scene::SimWorld world(pile, sensor, experiment_T_world_cam(spec), spec.bin_ir_albedo);
    std::vector<Frame> frames;
    for (int k = 0; k < target.frames; ++k)
      frames.push_back(world.render(mix_seed(scene_seed, static_cast<uint64_t>(k) + 1)).sensor.frame);
    const EdgeSpread e = straight_edge_spread(frames, roi);
    near_mm = e.near_mm;
    const NoiseStats n = still_scene_noise(frames, params);
    flat_corr = 0.5 * (n.flat.right + n.flat.down);
    SensorFitStep s{sigma_px, noise_scale, e.spread_px, n.flat_median_std_mm, e.slope_deg};
    fit.steps.push_back(s);
    return s;
  };
  const double sigma0 = spec.sensor.lateral_noise.enabled ? spec.sensor.lateral_noise.scale * spec.sensor.lateral_sigma_px : 0;
  fit.base = measure(sigma0, 1);
  fit.base.noise_scale = 1;
  // Flat noise first (the edge jitter hardly reaches flat pixels), then the
  // jitter with that noise.
  constexpr double kMaxScale = 6, kMaxSigmaPx = 6;
  constexpr int kIterations = 7;
  int out = 0;
  const double scale = solve_increasing([&](double k) { return measure(sigma0, k).flat_std_mm; }, 0, kMaxScale,
                                        fit.target.flat_std_mm, kIterations, &out);
  if (out < 0)
    fit.warnings.push_back(fmt("the recording's flat noise, %.3f mm, is below the simulator's without axial and "
                               "amplitude noise (%.3f mm: quantisation and IR alone); noise scale 0 kept",
                               fit.target.flat_std_mm, fit.steps[1].flat_std_mm));
  if (out > 0)
    fit.warnings.push_back(fmt("the recording's flat noise, %.3f mm, is above the simulator's at %.0f x the profile's "
                               "axial and amplitude noise; that factor kept",
                               fit.target.flat_std_mm, kMaxScale));
  const double sigma = solve_increasing([&](double s) { return measure(s, scale).spread_px; }, 0, kMaxSigmaPx,
                                        fit.target.spread_px, kIterations, &out);
  if (out < 0)
    fit.warnings.push_back(fmt("the recording's edge spread, %.3f px, is below the pixel grid's own in the simulator "
                               "(%.3f px without jitter); sigma_px 0 kept",
                               fit.target.spread_px, fit.steps[fit.steps.size() - 2].spread_px));
  if (out > 0)
    fit.warnings.push_back(fmt("the recording's edge spread, %.3f px, is above the simulator's at sigma_px %.0f; "
                               "that kept", fit.target.spread_px, kMaxSigmaPx));
  fit.fitted = measure(sigma, scale);
  fit.profile = with_settings(spec.sensor, sigma, scale);
  // The spread grows with the edge's angle to the pixel grid, so the two
  // edges must lie alike; and the scene must be the recorded one.
  if (std::abs(fit.fitted.slope_deg - fit.target.slope_deg) > 5)
    fit.warnings.push_back(fmt("the simulated edge lies at %.1f deg to the scan lines, the recording's at %.1f deg; the "
                               "spread depends on that angle: lay the part as the config does, or fit on a config "
                               "that lays it as recorded",
                               fit.fitted.slope_deg, fit.target.slope_deg));
  // Neighbouring pixels whose noise is shared (a filter, as libfreenect2's
  // bilateral one) are another noise than the profile's: its two numbers
  // can be matched and the frames still differ.
  const double target_corr = 0.5 * (target.flat.right + target.flat.down);
  if (std::abs(target_corr - flat_corr) > 0.2)
    fit.warnings.push_back(fmt("neighbouring flat pixels' noise is correlated %.2f in the recording and %.2f in the "
                               "simulator: the profile draws another kind of noise (for a filtered one, "
                               "assets/sensors/kinect_v2_bilateral.yaml as the config's sensor)",
                               target_corr, flat_corr));
  if (std::abs(near_mm - target.straight_edge->near_mm) > 20)
    fit.warnings.push_back(fmt("the simulated edge's near side is at %.0f mm, the recording's at %.0f mm: is the "
                               "recording of the config's scene?",
                               near_mm, target.straight_edge->near_mm));
  return fit;
}

}  // namespace binpick
