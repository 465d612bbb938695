#include "sim/sensor/tof_sensor.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <opencv2/imgproc.hpp>

#include <array>
#include <cmath>
#include <complex>

#include "pipeline/types/error.hpp"
#include "pipeline/types/rng.hpp"

namespace binpick::sensor {
namespace {

constexpr double kSpeedOfLightMmPerUs = 299792.458;  // mm per microsecond

// Sub-pixel sample offsets in [-0.5, 0.5)^2: the R2 low-discrepancy sequence,
// which starts at the pixel centre (offset 0) for any S.
std::vector<Eigen::Vector2f> sample_offsets(int S) {
  const double a1 = 0.7548776662466927, a2 = 0.5698402909980532;
  std::vector<Eigen::Vector2f> out;
  for (int i = 0; i < S; ++i) {
    const double x = std::fmod(0.5 + a1 * i, 1.0) - 0.5, y = std::fmod(0.5 + a2 * i, 1.0) - 0.5;
    out.emplace_back(static_cast<float>(x), static_cast<float>(y));
  }
  return out;
}

// The seed of static multipath's bounce rays (ToFParams::multipath_static).
constexpr uint64_t kStaticMultipathSeed = 0x6d756c7469706174ULL;

// Cosine-weighted direction about n.
Eigen::Vector3f cosine_sample(const Eigen::Vector3f& n, PixelRng& rng) {
  const double u1 = rng.uniform(), u2 = rng.uniform();
  const double r = std::sqrt(u1), phi = 2 * M_PI * u2;
  const Eigen::Vector3f t = (std::abs(n.x()) < 0.9f ? Eigen::Vector3f::UnitX() : Eigen::Vector3f::UnitY()).cross(n).normalized();
  const Eigen::Vector3f b = n.cross(t);
  return (static_cast<float>(r * std::cos(phi)) * t + static_cast<float>(r * std::sin(phi)) * b +
          static_cast<float>(std::sqrt(std::max(0.0, 1 - u1))) * n)
      .normalized();
}

Error no_finite_ray(int u, int v) {
  return make_error("sensor",
                    "the camera's distortion gives pixel (" + std::to_string(u) + ", " + std::to_string(v) +
                        ") no finite ray",
                    "Fix camera.k1-k3, p1, p2, cx or cy in the sensor profile");
}

}  // namespace

void bilateral_filter(const std::vector<PixelPhasors>& in, int W, int H, const ToFParams& p,
                      std::vector<PixelPhasors>& out, std::vector<uint8_t>& max_edge_ok) {
  static constexpr double kKernel[9] = {0.1069973, 0.1131098, 0.1069973, 0.1131098, 0.1195716,
                                        0.1131098, 0.1069973, 0.1131098, 0.1069973};
  out = in;
  max_edge_ok.assign(in.size(), 1);
  tbb::parallel_for(1, H - 1, [&](int v) {  // the 1 px border is left as it is, as there
    for (int u = 1; u < W - 1; ++u) {
      const PixelPhasors& c = in[static_cast<size_t>(v) * W + u];
      PixelPhasors& r = out[static_cast<size_t>(v) * W + u];
      bool edge_ok = true;
      for (int f = 0; f < 3; ++f) {
        const double k = 4 * M_PI * p.modulation_mhz[f] / kSpeedOfLightMmPerUs;  // rad per mm
        // A dark pixel takes its neighbours by the kernel alone; a dark
        // neighbour is left out of a bright pixel's mean.
        const bool dark = c.amp[f] / 16.0 < p.bilateral_ab_threshold;
        const double expo = dark ? 0 : p.bilateral_exp * p.bilateral_filter.scale;
        std::complex<double> acc = kKernel[4] * std::polar(c.amp[f], k * c.dist_mm[f]);
        double w_acc = kKernel[4], d_acc = 0;
        for (int dv = -1, j = 0; dv <= 1; ++dv)
          for (int du = -1; du <= 1; ++du, ++j) {
            if (!dv && !du) continue;
            const PixelPhasors& o = in[static_cast<size_t>(v + dv) * W + (u + du)];
            if (!dark && o.amp[f] / 16.0 < p.bilateral_ab_threshold) continue;
            const double d = (1 - std::cos(k * (o.dist_mm[f] - c.dist_mm[f]))) / 2;
            const double w = kKernel[j] * std::exp(-1.442695 * expo * d);
            acc += w * std::polar(o.amp[f], k * o.dist_mm[f]);
            w_acc += w;
            d_acc += d;
          }
        edge_ok = edge_ok && d_acc < p.bilateral_max_edge;
        acc /= w_acc;
        double phase = std::arg(acc);
        if (phase < 0) phase += 2 * M_PI;
        r.dist_mm[f] = phase / k;
        r.amp[f] = std::abs(acc);
      }
      max_edge_ok[static_cast<size_t>(v) * W + u] = edge_ok;
    }
  });
}

ToFParams ToFParams::exact() {
  ToFParams p;
  for (Effect* e : {&p.ir_shot_noise, &p.axial_noise, &p.amplitude_noise, &p.lateral_noise, &p.mixed_pixels,
                    &p.multipath, &p.low_amplitude, &p.range_limits, &p.bilateral_filter, &p.flying_pixel_filter,
                    &p.quantization, &p.depth_offset})
    e->enabled = false;
  return p;
}

double ToFSensor::axial_sigma_mm(double z_mm, double theta) {
  const double z = z_mm / 1000.0;
  theta = std::min(theta, M_PI / 2 - 1e-3);
  return 1.5 - 0.5 * z + 0.3 * z * z + 0.1 * std::pow(z, 1.5) * theta * theta / ((M_PI / 2 - theta) * (M_PI / 2 - theta));
}

void ToFSensor::check(const ToFParams& p) {
  if (p.multipath_rays < 1 || p.multipath_rays > 64)
    throw make_error("sensor", "multipath rays must be 1..64", "Fix the sensor profile (multipath.rays)");
  if (p.samples_per_pixel < 1 || p.samples_per_pixel > 64)
    throw make_error("sensor", "samples_per_pixel must be 1..64", "Fix the sensor profile");
  if (p.camera.width < 1 || p.camera.height < 1 || p.camera.fx <= 0 || p.camera.fy <= 0)
    throw make_error("sensor", "camera size and focal lengths must be positive", "Fix the sensor profile");
  const double lateral = p.lateral_noise.factor() * p.lateral_sigma_px;
  if (!(lateral <= 50))
    throw make_error("sensor", "lateral jitter of " + std::to_string(static_cast<long long>(std::min(lateral, 1e18))) +
                                   " px is past 50 px",
                     "Lower lateral_noise.sigma_px x its scale x --noise-scale (the Kinect v2's is 1.6 px)");
  // The constructor checks every ray; the border is where a diverging
  // distortion fails first, and cheap to check when a profile is read.
  if (const auto px = p.camera.border_pixel_without_finite_ray()) throw no_finite_ray(px->x(), px->y());
}

ToFSensor::ToFSensor(const ToFParams& p) : params_(p) {
  check(p);
  offsets_px_ = sample_offsets(p.samples_per_pixel);
  const int W = p.camera.width, H = p.camera.height, S = p.samples_per_pixel;
  auto dirs = std::make_shared<std::vector<Eigen::Vector3f>>(static_cast<size_t>(W) * H * S);
  // Undistortion is iterative: do it once per camera, not per frame.
  tbb::parallel_for(tbb::blocked_range<int>(0, H), [&](const tbb::blocked_range<int>& rows) {
    for (int v = rows.begin(); v < rows.end(); ++v)
      for (int u = 0; u < W; ++u)
        for (int s = 0; s < S; ++s) {
          const Eigen::Vector2d n = p.camera.pixel_to_normalized(
              Eigen::Vector2d(u + offsets_px_[s].x(), v + offsets_px_[s].y()));
          (*dirs)[(static_cast<size_t>(v) * W + u) * S + s] = Eigen::Vector3f(float(n.x()), float(n.y()), 1.f);
        }
  });
  for (size_t i = 0; i < dirs->size(); ++i)
    if (!(*dirs)[i].allFinite()) throw no_finite_ray(static_cast<int>(i / S % W), static_cast<int>(i / S / W));
  dirs_cam_ = std::move(dirs);
}

ToFSensor::ToFSensor(const ToFParams& p, const ToFSensor& same_rays)
    : params_(p), dirs_cam_(same_rays.dirs_cam_), offsets_px_(same_rays.offsets_px_) {
  check(p);
  const CameraModel &a = p.camera, &b = same_rays.params_.camera;
  const bool same = a.width == b.width && a.height == b.height && a.fx == b.fx && a.fy == b.fy && a.cx == b.cx &&
                    a.cy == b.cy && a.k1 == b.k1 && a.k2 == b.k2 && a.k3 == b.k3 && a.p1 == b.p1 && a.p2 == b.p2 &&
                    p.samples_per_pixel == same_rays.params_.samples_per_pixel;
  if (!same)
    throw make_error("sensor", "a sensor can share the ray table of a sensor with the same camera and samples per pixel only",
                     "Build it on its own (internal use: please report it)");
}

void ToFParams::scale_noise(double s) {
  for (Effect* e : {&ir_shot_noise, &axial_noise, &amplitude_noise, &lateral_noise}) e->scale *= s;
}

SensorFrame ToFSensor::capture(const render::RayScene& scene, const Isometry3& T_world_cam, uint64_t seed) const {
  const ToFParams& p = params_;
  const std::vector<Eigen::Vector3f>& dirs_cam = *dirs_cam_;
  const int W = p.camera.width, H = p.camera.height, S = p.samples_per_pixel;
  SensorFrame out;
  out.frame.camera = p.camera;
  out.frame.source_id = "sim";
  cv::Mat depth(H, W, CV_32F, cv::Scalar(0)), ir(H, W, CV_32F, cv::Scalar(0));
  out.ids = cv::Mat(H, W, CV_32S, cv::Scalar(render::kNoHit));
  out.depth_exact_mm = cv::Mat(H, W, CV_32F, cv::Scalar(0));
  const Eigen::Matrix3f R = T_world_cam.linear().cast<float>();
  const Eigen::Vector3f org = T_world_cam.translation().cast<float>();
  const int S_used = p.mixed_pixels.enabled ? S : 1;  // sample 0 is the pixel centre
  const double lateral = p.lateral_noise.factor() * p.lateral_sigma_px;

  // Pass 1: the noise-free sub-sample rays of every pixel.
  const size_t row_len = static_cast<size_t>(W) * S_used;
  std::vector<render::Hit> all_hits(row_len * H);
  auto row_dirs = [&](int v, std::vector<Eigen::Vector3f>& dirs) {
    dirs.resize(row_len);
    for (int u = 0; u < W; ++u)
      for (int s = 0; s < S_used; ++s) dirs[u * S_used + s] = R * dirs_cam[(static_cast<size_t>(v) * W + u) * S + s];
  };
  tbb::parallel_for(tbb::blocked_range<int>(0, H), [&](const tbb::blocked_range<int>& rows) {
    std::vector<Eigen::Vector3f> dirs;
    std::vector<render::Hit> hits;
    for (int v = rows.begin(); v < rows.end(); ++v) {
      row_dirs(v, dirs);
      scene.cast_many(org, dirs, hits);
      std::copy(hits.begin(), hits.end(), all_hits.begin() + static_cast<std::ptrdiff_t>(row_len * v));
      for (int u = 0; u < W; ++u) {  // noise-free centre ray: ground truth
        const render::Hit& c = hits[u * S_used];
        out.ids.at<int>(v, u) = c.object_id;
        if (c.object_id != render::kNoHit) out.depth_exact_mm.at<float>(v, u) = c.t;
      }
    }
  });
  // Lateral noise moves a pixel's footprint by a random sub-pixel shift. It
  // changes which surface a sample sees (edges jitter) but not the depth of a
  // smooth surface, so a shifted sample is used only where it lands on another
  // object, and only pixels within 3.5 sigma of an id edge can change: only
  // those cast shifted rays.
  cv::Mat band;
  if (lateral > 0) {
    cv::Mat edge(H, W, CV_8U, cv::Scalar(0));
    for (int v = 0; v < H; ++v)
      for (int u = 0; u < W; ++u) {
        const int id = out.ids.at<int>(v, u);
        if ((u + 1 < W && out.ids.at<int>(v, u + 1) != id) || (v + 1 < H && out.ids.at<int>(v + 1, u) != id)) {
          edge.at<uchar>(v, u) = 255;
          if (u + 1 < W) edge.at<uchar>(v, u + 1) = 255;
          if (v + 1 < H) edge.at<uchar>(v + 1, u) = 255;
        }
      }
    const int r = static_cast<int>(std::ceil(3.5 * lateral)) + 1;
    cv::dilate(edge, band, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * r + 1, 2 * r + 1)));
  }

  // Depth from a pixel's noisy range: the Z of its centre ray, then the
  // validity rules and the whole-mm output.
  const auto finish = [&](double r_mm, double ir_v, const Eigen::Vector3f& d0) {
    double z = r_mm / d0.norm() + p.depth_offset.factor() * p.depth_offset_mm;
    if (p.low_amplitude.enabled && ir_v / 16.0 < p.ab_threshold * p.low_amplitude.scale) z = 0;
    if (p.range_limits.enabled && (z < p.min_range_mm || z > p.max_range_mm)) z = 0;
    if (p.quantization.enabled && z > 0) {
      const double q = p.quantization_mm * p.quantization.scale;
      z = std::round(z / q) * q;
    }
    return static_cast<float>(z);
  };
  // With the bilateral filter, pass 2 keeps each pixel's phasors (distance
  // per frequency, its noise included, and amplitude) and pass 3 filters
  // them before the depth is computed.
  const bool bilateral = p.bilateral_filter.enabled;
  std::vector<PixelPhasors> phasors(bilateral ? static_cast<size_t>(W) * H : 0);

  // Pass 2: per pixel, the measurement.
  tbb::parallel_for(tbb::blocked_range<int>(0, H), [&](const tbb::blocked_range<int>& rows) {
    std::vector<Eigen::Vector3f> dirs, shifted;
    std::vector<render::Hit> hits, shifted_hits;
    for (int v = rows.begin(); v < rows.end(); ++v) {
      std::vector<PixelRng> rngs;
      rngs.reserve(W);
      for (int u = 0; u < W; ++u) rngs.emplace_back(mix_seed(seed, static_cast<uint64_t>(v) * W + u));
      row_dirs(v, dirs);
      hits.assign(all_hits.begin() + static_cast<std::ptrdiff_t>(row_len * v),
                  all_hits.begin() + static_cast<std::ptrdiff_t>(row_len * (v + 1)));
      if (lateral > 0) {
        shifted.clear();
        std::vector<int> shifted_px;
        for (int u = 0; u < W; ++u) {
          // Every pixel draws its shift, band or not, so noise streams stay aligned.
          const float dx = float(lateral * rngs[u].normal() / p.camera.fx);
          const float dy = float(lateral * rngs[u].normal() / p.camera.fy);
          if (!band.at<uchar>(v, u)) continue;
          shifted_px.push_back(u);
          for (int s = 0; s < S_used; ++s) {
            Eigen::Vector3f d = dirs_cam[(static_cast<size_t>(v) * W + u) * S + s];
            d.x() += dx;
            d.y() += dy;
            shifted.push_back(R * d);
          }
        }
        if (!shifted.empty()) {
          scene.cast_many(org, shifted, shifted_hits);
          for (size_t k = 0; k < shifted_px.size(); ++k)
            for (int s = 0; s < S_used; ++s) {
              const render::Hit& sh = shifted_hits[k * S_used + s];
              render::Hit& h = hits[static_cast<size_t>(shifted_px[k]) * S_used + s];
              if (sh.object_id != h.object_id) {
                h = sh;
                dirs[static_cast<size_t>(shifted_px[k]) * S_used + s] = shifted[k * S_used + s];
              }
            }
        }
      }
      for (int u = 0; u < W; ++u) {
        PixelRng& rng = rngs[u];
        const Eigen::Vector3f& d0 = dirs_cam[(static_cast<size_t>(v) * W + u) * S];

        // ToF measurement: each return path adds a phasor (amplitude, phase
        // 4 pi f d / c) per modulation frequency; the sensor sees their sum.
        // Direct returns of one pixel that span < 20 mm sum, to within
        // 0.03 mm, to a single phasor at their amplitude-weighted mean
        // distance (equal phases to second order), so only pixels on a depth
        // edge pay for the full per-sample sum (the mixed / flying pixels).
        double a_direct = 0, r_direct = 0, r_lo = 1e30, r_hi = 0, theta_sum = 0;
        int n_hit = 0;
        double sample_a[64], sample_r[64];
        for (int s = 0; s < S_used; ++s) {
          const render::Hit& h = hits[u * S_used + s];
          if (h.object_id == render::kNoHit) {
            sample_a[s] = 0;
            continue;
          }
          const Eigen::Vector3f dn = dirs[u * S_used + s].normalized();
          const double cos_t = std::max(0.0, double(-h.normal_world.dot(dn)));
          const double r_m = h.dist_mm / 1000.0;
          sample_a[s] = p.ir_at_1m * h.albedo * cos_t / (r_m * r_m) / S_used;
          sample_r[s] = h.dist_mm;
          a_direct += sample_a[s];
          r_direct += sample_a[s] * h.dist_mm;
          r_lo = std::min(r_lo, double(h.dist_mm));
          r_hi = std::max(r_hi, double(h.dist_mm));
          theta_sum += std::acos(std::min(1.0, cos_t));
          ++n_hit;
        }
        if (n_hit == 0) continue;  // nothing in range: no return, depth 0
        r_direct = a_direct > 0 ? r_direct / a_direct : 0.5 * (r_lo + r_hi);
        // One-bounce multipath from the centre sample's surface: K
        // cosine-weighted bounce rays, each 1/K of the estimate.
        struct Path {
          double a, r;
        };
        Path mp[64];
        int n_mp = 0;
        double a_mp = 0;
        const render::Hit& h0 = hits[u * S_used];
        if (p.multipath.enabled && h0.object_id != render::kNoHit) {
          // One ray drawn with the frame's seed is the default stream; any
          // other setting draws from its own, and the frame's stream still
          // takes the default's two draws, so every other effect's noise
          // stays where it was.
          const bool frame_stream = !p.multipath_static && p.multipath_rays == 1;
          PixelRng own(mix_seed(p.multipath_static ? kStaticMultipathSeed : mix_seed(seed, kStaticMultipathSeed),
                                static_cast<uint64_t>(v) * W + u));
          if (!frame_stream) rng.uniform(), rng.uniform();
          PixelRng& mp_rng = frame_stream ? rng : own;
          const Eigen::Vector3f P = org + h0.t * dirs[u * S_used];
          for (int k = 0; k < p.multipath_rays; ++k) {
            const Eigen::Vector3f wi = cosine_sample(h0.normal_world, mp_rng);
            const render::Hit q = scene.cast(P + 0.01f * h0.normal_world, wi, 0.01f);
            if (q.object_id == render::kNoHit) continue;
            const Eigen::Vector3f Q = P + 0.01f * h0.normal_world + q.t * wi;
            const Eigen::Vector3f to_cam = org - Q;
            const float r_q = to_cam.norm();
            const render::Hit back = scene.cast(org, -to_cam / r_q);
            if (back.object_id == render::kNoHit || std::abs(back.dist_mm - r_q) >= 0.5f) continue;  // Q is not lit
            const double cos_q = std::max(0.0f, q.normal_world.dot(to_cam / r_q));
            const double a = p.multipath.scale * p.ir_at_1m * h0.albedo * q.albedo * cos_q / (r_q * r_q / 1e6) /
                             p.multipath_rays;
            if (a <= 0) continue;
            mp[n_mp++] = {a, (h0.dist_mm + q.dist_mm + r_q) / 2};
            a_mp += a;
          }
        }
        const bool single_path = r_hi - r_lo < 20.0 && a_mp <= 0;
        std::array<double, 3> dist{}, amp{};
        double r_mm = r_direct;
        if (single_path) {
          amp = {a_direct, a_direct, a_direct};
        } else {
          std::array<std::complex<double>, 3> phasor{};
          auto add_path = [&](double amplitude, double one_way_mm) {
            for (int f = 0; f < 3; ++f) {
              const double k = 4 * M_PI * p.modulation_mhz[f] / kSpeedOfLightMmPerUs;  // rad per mm
              phasor[f] += std::polar(amplitude, k * one_way_mm);
            }
          };
          if (r_hi - r_lo < 20.0) {
            add_path(a_direct, r_direct);
          } else {
            for (int s = 0; s < S_used; ++s)
              if (sample_a[s] > 0) add_path(sample_a[s], sample_r[s]);
          }
          for (int k = 0; k < n_mp; ++k) add_path(mp[k].a, mp[k].r);
          // Distance per frequency, unwrapped against the 16 MHz estimate
          // (unambiguous over 9.4 m), then averaged weighted by amplitude x frequency.
          for (int f = 0; f < 3; ++f) {
            const double k = 4 * M_PI * p.modulation_mhz[f] / kSpeedOfLightMmPerUs;
            double phase = std::arg(phasor[f]);
            if (phase < 0) phase += 2 * M_PI;
            dist[f] = phase / k;
            amp[f] = std::abs(phasor[f]);
          }
          double wsum = 0;
          r_mm = 0;
          for (int f = 0; f < 3; ++f) {
            const double unambiguous = 2 * M_PI / (4 * M_PI * p.modulation_mhz[f] / kSpeedOfLightMmPerUs);
            dist[f] += unambiguous * std::round((dist[1] - dist[f]) / unambiguous);
            const double w = amp[f] * p.modulation_mhz[f];
            r_mm += w * dist[f];
            wsum += w;
          }
          r_mm = wsum > 0 ? r_mm / wsum : r_direct;
        }
        double ir_v = (amp[0] + amp[1] + amp[2]) / 3;
        const double z0 = r_mm / d0.norm();
        // Axial and amplitude noise: two models of the same phase noise; the
        // amplitude term takes over on dark or distant surfaces.
        const double sigma = std::max(p.axial_noise.factor() * axial_sigma_mm(z0, theta_sum / n_hit),
                                      p.amplitude_noise.factor() *
                                          std::max(p.amplitude_noise_floor_mm, p.amplitude_noise_k / std::sqrt(std::max(ir_v, 1.0))));
        const double r_clean = r_mm;
        if (sigma > 0) r_mm += sigma * rng.normal();
        if (p.ir_shot_noise.enabled) ir_v += p.ir_shot_noise.scale * std::sqrt(p.ir_shot_gain * ir_v) * rng.normal();
        ir_v = std::clamp(ir_v, 0.0, 65535.0);
        ir.at<float>(v, u) = static_cast<float>(ir_v);
        if (bilateral) {
          PixelPhasors& ph = phasors[static_cast<size_t>(v) * W + u];
          for (int f = 0; f < 3; ++f) {
            ph.dist_mm[f] = (single_path ? r_direct : dist[f]) + (r_mm - r_clean);
            ph.amp[f] = amp[f];
          }
          ph.ir = ir_v;
        } else {
          depth.at<float>(v, u) = finish(r_mm, ir_v, d0);
        }
      }
    }
  });

  // Pass 3, with the bilateral filter: the filtered phasors, then the range
  // they give.
  std::vector<uint8_t> max_edge_ok(static_cast<size_t>(W) * H, 1);
  if (bilateral) {
    std::vector<PixelPhasors> filtered;
    bilateral_filter(phasors, W, H, p, filtered, max_edge_ok);
    tbb::parallel_for(0, H, [&](int v) {
      for (int u = 0; u < W; ++u) {
        const size_t i = static_cast<size_t>(v) * W + u;
        if (phasors[i].amp[0] <= 0) continue;  // no return: depth 0
        // Unwrapped against the 16 MHz range and averaged by amplitude x
        // frequency, as pass 2 does for a pixel's own paths.
        std::array<double, 3> dist = filtered[i].dist_mm;
        double r_mm = 0, wsum = 0;
        for (int f = 0; f < 3; ++f) {
          const double unambiguous = 2 * M_PI / (4 * M_PI * p.modulation_mhz[f] / kSpeedOfLightMmPerUs);
          dist[f] += unambiguous * std::round((dist[1] - dist[f]) / unambiguous);
          r_mm += filtered[i].amp[f] * p.modulation_mhz[f] * dist[f];
          wsum += filtered[i].amp[f] * p.modulation_mhz[f];
        }
        if (wsum > 0) depth.at<float>(v, u) = finish(r_mm / wsum, phasors[i].ir, dirs_cam[i * S]);
      }
    });
  }

  if (p.flying_pixel_filter.enabled) {
    // libfreenect2 CpuDepthPacketProcessor::filterPixelStage2 on a 3x3 window:
    // drop a pixel whose depth is far from both its nearest and farthest
    // neighbour where the IR varies (an edge).
    cv::Mat filtered = depth.clone();
    const double sc = p.flying_pixel_filter.scale;
    tbb::parallel_for(1, H - 1, [&](int v) {
      for (int u = 1; u < W - 1; ++u) {
        const float d = depth.at<float>(v, u);
        if (d <= 0) continue;
        double ab_sum = 0, ab_sq = 0;
        float dmin = d, dmax = d;
        for (int dv = -1; dv <= 1; ++dv)
          for (int du = -1; du <= 1; ++du) {
            const double ab = ir.at<float>(v + dv, u + du) / 16.0;
            ab_sum += ab;
            ab_sq += ab * ab;
            const float o = depth.at<float>(v + dv, u + du);
            if ((dv || du) && o > 0 && max_edge_ok[static_cast<size_t>(v + dv) * W + (u + du)]) {
              dmin = std::min(dmin, o);
              dmax = std::max(dmax, o);
            }
          }
        const double stddev = std::sqrt(std::max(0.0, ab_sq * 9 - ab_sum * ab_sum)) / 9;
        const double rel = stddev / std::max(ab_sum / 9, p.edge_ab_avg_min_value);
        const double dmin_abs = std::abs(d - dmin), dmax_abs = std::abs(d - dmax);
        if (rel >= p.edge_ab_std_dev_threshold * sc && dmin_abs > p.edge_close_delta_mm * sc &&
            dmax_abs > p.edge_far_delta_mm * sc && std::max(dmin_abs, dmax_abs) > p.edge_max_delta_mm * sc &&
            (dmin_abs + dmax_abs) / 2 > p.edge_avg_delta_mm * sc)
          filtered.at<float>(v, u) = 0;
        else if (!max_edge_ok[static_cast<size_t>(v) * W + u])  // the bilateral filter's max-edge test
          filtered.at<float>(v, u) = 0;
      }
    });
    depth = filtered;
  }
  out.frame.depth_mm = depth;
  out.frame.ir = ir;
  return out;
}

}  // namespace binpick::sensor
