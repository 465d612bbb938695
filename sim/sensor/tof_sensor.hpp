#pragma once
// A Kinect v2-like time-of-flight sensor: ray-cast sub-pixel samples turned
// into depth and IR with the effects of a real ToF camera. Every effect has
// an on/off switch and a scale; with all of them off the depth is exact.
// Defaults and their sources: assets/sensors/kinect_v2.yaml.
#include <array>
#include <cstdint>
#include <memory>
#include <vector>
#include <opencv2/core.hpp>

#include "pipeline/types/camera.hpp"
#include "sim/render/ray_scene.hpp"

namespace binpick::sensor {

struct Effect {
  bool enabled = true;
  double scale = 1.0;
  double factor() const { return enabled ? scale : 0.0; }
};

struct ToFParams {
  CameraModel camera;
  int samples_per_pixel = 4;                       // S sub-pixel rays per pixel
  double ir_at_1m = 20000;                         // IR of albedo 1 at 1 m, normal incidence
  std::array<double, 3> modulation_mhz{80, 16, 120};
  Effect ir_shot_noise;       double ir_shot_gain = 16;  // IR units per photo-electron
  Effect axial_noise;                                    // Fankhauser et al. 2015
  Effect amplitude_noise;     double amplitude_noise_k = 53.7, amplitude_noise_floor_mm = 1.2;
  Effect lateral_noise;       double lateral_sigma_px = 1.6;
  Effect mixed_pixels;                                   // phasor sum of the sub-samples
  Effect multipath;                                      // one-bounce estimate
  // Bounce rays per pixel, each 1/K of the estimate, and whether their
  // directions stay the same from frame to frame. Static (`multipath_static`): the
  // directions depend on the pixel alone, so a still bin shows the same
  // multipath in every frame, as a real sensor does; many rays make it the
  // smooth expected bounce. The defaults (1 ray, drawn with each frame's
  // seed) turn it into per-frame depth spikes, which fused frames average
  // into a bias (bench/experiments/NOTES.md, "Fused captures").
  int multipath_rays = 1;
  bool multipath_static = false;
  Effect low_amplitude;       double ab_threshold = 10;  // raw amplitude (IR / 16)
  Effect range_limits;        double min_range_mm = 500, max_range_mm = 4500;
  // libfreenect2's joint bilateral filter (filterPixelStage1, on by default
  // in libfreenect2): each pixel's phasor, per modulation frequency, becomes
  // a weighted mean over its 3x3 window, weights kernel x exp(-exp * ln 2 *
  // (1 - cos dphase) / 2), before depth is computed; a pixel whose summed
  // (1 - cos) / 2 over its 8 neighbours reaches max_edge at any frequency is
  // dropped with the edge-aware filter. Off by default: the noise figures
  // of the other effects are those of libfreenect2's output, so a profile
  // that turns it on raises them (assets/sensors/kinect_v2_bilateral.yaml).
  // `scale` multiplies the exponent (0: a plain 3x3 kernel).
  Effect bilateral_filter{false, 1.0};
  double bilateral_exp = 5, bilateral_ab_threshold = 3, bilateral_max_edge = 2.5;
  Effect flying_pixel_filter;                            // libfreenect2's edge-aware filter
  double edge_ab_avg_min_value = 50, edge_ab_std_dev_threshold = 0.05, edge_close_delta_mm = 50,
         edge_far_delta_mm = 30, edge_max_delta_mm = 100, edge_avg_delta_mm = 0;
  Effect quantization;        double quantization_mm = 1;
  Effect depth_offset;        double depth_offset_mm = 0;

  // Every effect off: depth is the exact Z of each pixel's centre ray.
  static ToFParams exact();
  // The random effects (IR shot, axial, amplitude and lateral noise) x s:
  // `binpick bench --noise-scale` and a config's `randomize: noise_scale`.
  void scale_noise(double s);
};

struct SensorFrame {
  Frame frame;    // depth (mm, 0 = invalid) and IR, as a Kinect gives them
  cv::Mat ids;    // CV_32S: object id hit by each pixel's noise-free centre ray (render::kStaticHit / kNoHit)
  cv::Mat depth_exact_mm;  // CV_32F: noise-free Z of the centre ray, 0 where nothing is hit
};

// One pixel's measurement per modulation frequency, as the bilateral
// filter takes it: distance (mm, noise included; the phase is 4 pi f d / c)
// and amplitude (IR units), and the pixel's IR.
struct PixelPhasors {
  std::array<double, 3> dist_mm{}, amp{};
  double ir = 0;
};

// libfreenect2's filterPixelStage1 on a W x H image of them, row-major:
// `out` holds the filtered phasors (distance within one wave, amplitude),
// `max_edge_ok` whether each pixel passed the max-edge test. The 1 px
// border is left as it is.
void bilateral_filter(const std::vector<PixelPhasors>& in, int W, int H, const ToFParams& p,
                      std::vector<PixelPhasors>& out, std::vector<uint8_t>& max_edge_ok);

class ToFSensor {
 public:
  explicit ToFSensor(const ToFParams& params);
  // The same, sharing `same_rays`' per-pixel ray table instead of building
  // one (its undistortion is the costly part): a sensor per scene with other
  // noise. Throws binpick::Error unless the camera and samples per pixel
  // are `same_rays`' own.
  ToFSensor(const ToFParams& params, const ToFSensor& same_rays);
  // Throws binpick::Error for parameters the constructor cannot take (a
  // lateral jitter past 50 px, a distortion that gives no finite ray), so
  // that a config loader can refuse them before any output is written.
  static void check(const ToFParams& params);
  // One frame. `seed` drives every noise draw; the same seed gives the same
  // frame whatever the thread count.
  SensorFrame capture(const render::RayScene& scene, const Isometry3& T_world_cam, uint64_t seed) const;
  const ToFParams& params() const { return params_; }
  // Camera-frame direction (x/z, y/z, 1) of pixel (u, v)'s centre ray (undistorted).
  const Eigen::Vector3f& centre_dir_cam(int u, int v) const {
    return (*dirs_cam_)[(static_cast<size_t>(v) * params_.camera.width + u) * params_.samples_per_pixel];
  }

  // Fankhauser et al. 2015 axial noise (mm) at depth z (mm) and incidence theta (rad).
  static double axial_sigma_mm(double z_mm, double theta_rad);

 private:
  ToFParams params_;
  // (x/z, y/z, 1) per pixel and sample, row-major; shared by the sensors of one camera.
  std::shared_ptr<const std::vector<Eigen::Vector3f>> dirs_cam_;
  std::vector<Eigen::Vector2f> offsets_px_;
};

}  // namespace binpick::sensor
