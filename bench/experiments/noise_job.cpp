#include "bench/experiments/noise_job.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <nlohmann/json.hpp>
#include <tuple>

#include "bench/config/sensor_profile.hpp"
#include "bench/experiments/sensor_fit.hpp"
#include "bench/experiments/sim_source.hpp"
#include "bench/experiments/source_spec.hpp"
#include "pipeline/sources/file_source.hpp"
#include "pipeline/sources/freenect2_source.hpp"
#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"
#include "pipeline/types/rng.hpp"

namespace binpick {
namespace fs = std::filesystem;
using json = nlohmann::ordered_json;

namespace {

double median(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  const size_t k = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<long>(k), v.end());
  if (v.size() % 2) return v[k];
  return 0.5 * (v[k] + *std::max_element(v.begin(), v.begin() + static_cast<long>(k)));
}

// Pearson correlation of residual pairs, accumulated.
struct Pairs {
  long n = 0;
  double pq = 0, pp = 0, qq = 0;
  double r() const { return n > 0 && pp > 0 && qq > 0 ? pq / std::sqrt(pp * qq) : std::numeric_limits<double>::quiet_NaN(); }
};

json num(double x) { return std::isfinite(x) ? json(x) : json(nullptr); }

std::string fmt3(double x) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.3f", x);
  return buf;
}

std::string edge_roi_name(const PixelRect& r) {
  return "--edge-roi " + std::to_string(r.u0) + "," + std::to_string(r.v0) + "," + std::to_string(r.u1) + "," +
         std::to_string(r.v1);
}

}  // namespace

NoiseStats still_scene_noise(const std::vector<Frame>& frames, const NoiseParams& p) {
  if (frames.size() < 2)
    throw make_error("noise", "needs at least 2 frames of the still scene, got " + std::to_string(frames.size()),
                     "Record or render more frames (--frames)");
  const cv::Size size = frames[0].depth_mm.size();
  for (size_t k = 0; k < frames.size(); ++k)
    if (frames[k].depth_mm.type() != CV_32F || frames[k].depth_mm.size() != size || frames[k].ir.size() != size ||
        frames[k].ir.type() != CV_32F)
      throw make_error("noise frame " + std::to_string(k), "depth and IR must be CV_32F images of the first frame's size",
                       "Pass frames of one camera");
  const int W = size.width, H = size.height, N = static_cast<int>(frames.size());
  NoiseStats s;
  s.frames = N;
  s.width = W;
  s.height = H;
  // Per pixel: valid count, mean and std of depth and IR.
  cv::Mat valid(size, CV_32S, cv::Scalar(0)), mean(size, CV_64F, cv::Scalar(0)), sd(size, CV_64F, cv::Scalar(0));
  cv::Mat ir_mean(size, CV_64F, cv::Scalar(0)), ir_sd(size, CV_64F, cv::Scalar(0));
  long invalid = 0;
  for (const Frame& f : frames)
    for (int v = 0; v < H; ++v)
      for (int u = 0; u < W; ++u) {
        const float z = f.depth_mm.at<float>(v, u);
        if (z > 0) {
          ++valid.at<int>(v, u);
          mean.at<double>(v, u) += z;
          ir_mean.at<double>(v, u) += f.ir.at<float>(v, u);
        } else {
          ++invalid;
        }
      }
  s.invalid_frac = static_cast<double>(invalid) / (static_cast<double>(N) * W * H);
  cv::Mat all(size, CV_8U, cv::Scalar(0));
  int flicker = 0;
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u) {
      const int c = valid.at<int>(v, u);
      flicker += c > 0 && c < N;
      if (c < N) continue;
      all.at<uchar>(v, u) = 1;
      ++s.valid_pixels;
      mean.at<double>(v, u) /= N;
      ir_mean.at<double>(v, u) /= N;
    }
  s.flicker_frac = static_cast<double>(flicker) / (static_cast<double>(W) * H);
  for (const Frame& f : frames)
    for (int v = 0; v < H; ++v)
      for (int u = 0; u < W; ++u) {
        if (!all.at<uchar>(v, u)) continue;
        const double r = f.depth_mm.at<float>(v, u) - mean.at<double>(v, u);
        const double a = f.ir.at<float>(v, u) - ir_mean.at<double>(v, u);
        sd.at<double>(v, u) += r * r;
        ir_sd.at<double>(v, u) += a * a;
      }
  // Flat or edge, by the span of the mean depths over the 3x3 neighbourhood.
  cv::Mat kind(size, CV_8U, cv::Scalar(0));  // 1 flat, 2 edge
  std::vector<double> flat_sd, edge_sd, ir_rel;
  std::vector<std::vector<double>> bins;
  for (int v = 1; v + 1 < H; ++v)
    for (int u = 1; u + 1 < W; ++u) {
      if (!all.at<uchar>(v, u)) continue;
      double lo = 1e18, hi = -1e18;
      bool full = true;
      for (int dv = -1; dv <= 1; ++dv)
        for (int du = -1; du <= 1; ++du) {
          full &= all.at<uchar>(v + dv, u + du) != 0;
          lo = std::min(lo, mean.at<double>(v + dv, u + du));
          hi = std::max(hi, mean.at<double>(v + dv, u + du));
        }
      if (!full) continue;
      const double sdev = std::sqrt(sd.at<double>(v, u) / (N - 1));
      if (hi - lo < p.flat_span_mm) {
        kind.at<uchar>(v, u) = 1;
        flat_sd.push_back(sdev);
        if (ir_mean.at<double>(v, u) > 0) ir_rel.push_back(std::sqrt(ir_sd.at<double>(v, u) / (N - 1)) / ir_mean.at<double>(v, u));
        const int b = static_cast<int>(std::floor(mean.at<double>(v, u) / p.depth_bin_mm));
        if (b >= static_cast<int>(bins.size())) bins.resize(static_cast<size_t>(b) + 1);
        bins[static_cast<size_t>(b)].push_back(sdev);
      } else if (hi - lo >= p.edge_span_mm) {
        kind.at<uchar>(v, u) = 2;
        edge_sd.push_back(sdev);
      }
    }
  s.flat_pixels = static_cast<int>(flat_sd.size());
  s.edge_pixels = static_cast<int>(edge_sd.size());
  s.flat_median_std_mm = median(flat_sd);
  s.edge_median_std_mm = median(edge_sd);
  s.flat_ir_rel_std = median(ir_rel);
  for (size_t b = 0; b < bins.size(); ++b)
    if (!bins[b].empty())
      s.by_depth.push_back({b * p.depth_bin_mm, (b + 1) * p.depth_bin_mm, static_cast<int>(bins[b].size()), median(bins[b])});
  // Neighbour correlations of the residuals, pairs of one kind.
  Pairs fr, fd, er, ed;
  for (const Frame& f : frames)
    for (int v = 0; v + 1 < H; ++v)
      for (int u = 0; u + 1 < W; ++u) {
        const uchar k = kind.at<uchar>(v, u);
        if (!k) continue;
        const double r = f.depth_mm.at<float>(v, u) - mean.at<double>(v, u);
        for (const auto& [du, dv, acc] : {std::tuple<int, int, Pairs*>{1, 0, k == 1 ? &fr : &er},
                                          std::tuple<int, int, Pairs*>{0, 1, k == 1 ? &fd : &ed}}) {
          if (kind.at<uchar>(v + dv, u + du) != k) continue;
          const double q = f.depth_mm.at<float>(v + dv, u + du) - mean.at<double>(v + dv, u + du);
          ++acc->n;
          acc->pq += r * q;
          acc->pp += r * r;
          acc->qq += q * q;
        }
      }
  s.flat = {(fr.n + fd.n) / N, fr.r(), fd.r()};
  s.edge = {(er.n + ed.n) / N, er.r(), ed.r()};
  return s;
}

EdgeSpread straight_edge_spread(const std::vector<Frame>& frames, const PixelRect& r) {
  if (frames.empty()) throw make_error("edge spread", "no frames", "Pass at least one frame");
  const cv::Size size = frames[0].depth_mm.size();
  const std::string where = edge_roi_name(r);
  if (r.empty() || r.u0 < 0 || r.v0 < 0 || r.u1 > size.width || r.v1 > size.height)
    throw make_error(where, "is empty or reaches outside the " + std::to_string(size.width) + "x" +
                                std::to_string(size.height) + " frame",
                     "Give U0,V0,U1,V1 with 0 <= U0 < U1 <= width and 0 <= V0 < V1 <= height");
  for (size_t k = 0; k < frames.size(); ++k)
    if (frames[k].depth_mm.type() != CV_32F || frames[k].depth_mm.size() != size)
      throw make_error("noise frame " + std::to_string(k), "depth must be a CV_32F image of the first frame's size",
                       "Pass frames of one camera");
  // The two sides: valid depths in the region, split at the midpoint of
  // their 10th and 90th percentiles; a region that is part no return has
  // its far side there.
  std::vector<double> z;
  long invalid = 0;
  for (const Frame& f : frames)
    for (int v = r.v0; v < r.v1; ++v)
      for (int u = r.u0; u < r.u1; ++u) {
        const float d = f.depth_mm.at<float>(v, u);
        if (d > 0) z.push_back(d);
        else ++invalid;
      }
  const auto quantile = [&](double q) {
    std::vector<double> c = z;
    const size_t k = std::min(c.size() - 1, static_cast<size_t>(q * static_cast<double>(c.size())));
    std::nth_element(c.begin(), c.begin() + static_cast<long>(k), c.end());
    return c[k];
  };
  const double n_all = static_cast<double>(z.size() + static_cast<size_t>(invalid));
  double threshold = std::numeric_limits<double>::infinity();
  if (z.empty() || (quantile(0.9) - quantile(0.1) < 20 && invalid < 0.2 * n_all))
    throw make_error(where, "holds no depth edge: its two sides are less than 20 mm apart",
                     "Put the region across one straight edge of a nearer surface, such as a plate's "
                     "(assets/experiments/lateral_plate.yaml)");
  if (quantile(0.9) - quantile(0.1) >= 20) threshold = 0.5 * (quantile(0.1) + quantile(0.9));
  const auto is_near = [&](float d) { return d > 0 && d < threshold; };
  // Which way the edge runs: from the near side's centroid to the far side's.
  double nu = 0, nv = 0, fu = 0, fv = 0;
  long nn = 0, nf = 0;
  std::vector<double> near_z, far_z;
  for (const Frame& f : frames)
    for (int v = r.v0; v < r.v1; ++v)
      for (int u = r.u0; u < r.u1; ++u) {
        const float d = f.depth_mm.at<float>(v, u);
        if (is_near(d)) nu += u, nv += v, ++nn, near_z.push_back(d);
        else fu += u, fv += v, ++nf, far_z.push_back(d > 0 ? d : 0);
      }
  if (nn == 0 || nf == 0)
    throw make_error(where, "holds only one side of an edge", "Put the region across one straight edge");
  const double du = fu / nf - nu / nn, dv = fv / nf - nv / nn;
  EdgeSpread e;
  e.frames = static_cast<int>(frames.size());
  e.along_rows = std::abs(du) >= std::abs(dv);
  e.near_mm = median(near_z);
  e.far_mm = median(far_z);
  const bool far_high = e.along_rows ? du > 0 : dv > 0;  // the far side at the larger coordinate
  const int t0 = e.along_rows ? r.v0 : r.u0, t1 = e.along_rows ? r.v1 : r.u1;
  const int x0 = e.along_rows ? r.u0 : r.v0, x1 = e.along_rows ? r.u1 : r.v1;
  double s2 = 0, slope = 0;
  long n = 0;
  for (size_t k = 0; k < frames.size(); ++k) {
    const cv::Mat& d = frames[k].depth_mm;
    const auto at = [&](int t, int x) { return e.along_rows ? d.at<float>(t, x) : d.at<float>(x, t); };
    std::vector<double> ts, xs;
    for (int t = t0; t < t1; ++t) {
      const int first = far_high ? x1 - 1 : x0, step = far_high ? -1 : 1;
      if (is_near(at(t, first))) continue;  // the line does not start on the far side
      for (int x = first; x >= x0 && x < x1; x += step)
        if (is_near(at(t, x))) {
          ts.push_back(t), xs.push_back(x);
          break;
        }
    }
    if (ts.size() < 8)
      throw make_error(where, "frame " + std::to_string(k) + ": only " + std::to_string(ts.size()) +
                                  " scan lines cross the edge (8 or more needed)",
                       "Make the region longer along the edge");
    // Least squares x = a t + b.
    double st = 0, sx = 0, stt = 0, stx = 0;
    const double m = static_cast<double>(ts.size());
    for (size_t i = 0; i < ts.size(); ++i) st += ts[i], sx += xs[i], stt += ts[i] * ts[i], stx += ts[i] * xs[i];
    const double a = (m * stx - st * sx) / (m * stt - st * st), b = (sx - a * st) / m;
    // Each edge pixel's distance from the line, across it (not along the scan line).
    for (size_t i = 0; i < ts.size(); ++i) s2 += std::pow(xs[i] - (a * ts[i] + b), 2) / (1 + a * a);
    n += static_cast<long>(ts.size());
    slope += std::atan(a) * 180 / M_PI;
  }
  e.lines = static_cast<int>(n);
  e.spread_px = std::sqrt(s2 / static_cast<double>(n));
  e.slope_deg = slope / static_cast<double>(frames.size());
  return e;
}

NoiseStats run_noise(const NoiseOptions& o, const std::string& command, SensorFit* fit_out) {
  if (o.out.empty()) throw make_error("--out", "missing", "Pass an output folder");
  const SourceSpec source = parse_source(o.source);
  const bool sim = source.sim, file = source.file, kinect = source.kinect;
  if (o.frames < 0 || (!file && o.frames < 2))
    throw make_error("--frames " + std::to_string(o.frames), file ? "must be >= 0 (0: all)" : "must be >= 2", "");
  if (o.edge_roi && (o.edge_roi->empty() || o.edge_roi->u0 < 0 || o.edge_roi->v0 < 0))
    throw make_error(edge_roi_name(*o.edge_roi), "is empty or negative",
                     "Give U0,V0,U1,V1 with 0 <= U0 < U1 <= width and 0 <= V0 < V1 <= height");
  if (!o.sensor.empty() && !sim)
    throw make_error("--sensor", "is for --source sim:CFG", "A recording's or a live sensor's noise is its own");
  if (!o.fit.empty() && !o.edge_roi)
    throw make_error("--fit " + o.fit.string(), "fits the edge jitter to a straight edge's spread",
                     "Give --edge-roi U0,V0,U1,V1 over one edge of the recorded scene");
  std::optional<ExperimentSpec> fit_spec;
  if (!o.fit.empty()) fit_spec = load_experiment(o.fit);  // a bad config stops before any work
  if (fit_spec && fit_spec->randomize.any())
    throw make_error("--fit " + o.fit.string(), "has a randomize: section, which would move the camera and scale the noise being fitted",
                     "Fit with the config's cell as it is: remove its randomize: section (or use a copy without it)");
  check_new_output_folder(o.out);  // before any work
  std::vector<Frame> frames;
  const fs::path& path = source.path;
  if (kinect) {
    // Consecutive live frames: keep the bin still while they come (30 per second).
    Freenect2Params kp;
    kp.serial = source.serial;
    Freenect2Source src(kp);
    for (int k = 0; k < o.frames; ++k) frames.push_back(src.next());
  } else if (sim) {
    // One pile, still, rendered again and again: only the sensor noise changes.
    const ExperimentSpec spec = load_experiment(path, o.sensor);
    const ExperimentModels models = load_models(spec);
    SimSource src(spec, models, 1, 1);
    src.start_scene(0);
    for (int k = 0; k < o.frames; ++k)
      frames.push_back(src.render(mix_seed(src.scene_seed(), static_cast<uint64_t>(k) + 1)).sensor.frame);
  } else {
    FileSource src(path);
    Frame f;
    while ((o.frames == 0 || static_cast<int>(frames.size()) < o.frames) && src.next(f)) frames.push_back(f);
  }
  NoiseStats s = still_scene_noise(frames, o.params);
  if (o.edge_roi) s.straight_edge = straight_edge_spread(frames, *o.edge_roi);
  std::optional<SensorFit> fit;
  if (fit_spec) fit = fit_sensor(*fit_spec, load_models(*fit_spec), s, *o.edge_roi, o.params);

  json j = {{"source", o.source}, {"frames", s.frames}, {"width", s.width}, {"height", s.height},
            {"invalid_frac", s.invalid_frac}, {"flicker_frac", s.flicker_frac}, {"valid_pixels", s.valid_pixels},
            {"flat_pixels", s.flat_pixels}, {"edge_pixels", s.edge_pixels},
            {"flat_median_std_mm", num(s.flat_median_std_mm)}, {"edge_median_std_mm", num(s.edge_median_std_mm)},
            {"flat_ir_rel_std", num(s.flat_ir_rel_std)},
            {"flat_correlation", {{"pairs", s.flat.pairs}, {"right", num(s.flat.right)}, {"down", num(s.flat.down)}}},
            {"edge_correlation", {{"pairs", s.edge.pairs}, {"right", num(s.edge.right)}, {"down", num(s.edge.down)}}},
            {"params", {{"edge_span_mm", o.params.edge_span_mm}, {"flat_span_mm", o.params.flat_span_mm},
                        {"depth_bin_mm", o.params.depth_bin_mm}}}};
  json bins = json::array();
  for (const DepthBin& b : s.by_depth)
    bins.push_back({{"from_mm", b.from_mm}, {"to_mm", b.to_mm}, {"pixels", b.pixels}, {"median_std_mm", b.median_std_mm}});
  j["flat_std_by_depth"] = bins;
  if (s.straight_edge) {
    const EdgeSpread& e = *s.straight_edge;
    const PixelRect& r = *o.edge_roi;
    j["straight_edge"] = {{"roi", {r.u0, r.v0, r.u1, r.v1}},
                          {"scan", e.along_rows ? "rows" : "columns"}, {"lines", e.lines},
                          {"near_mm", e.near_mm}, {"far_mm", e.far_mm}, {"slope_deg", e.slope_deg},
                          {"spread_px", e.spread_px}};
  }

  char buf[256];
  std::string md = "# binpick noise: " + o.source + "\n\nRegenerate with:\n\n```\n" + command + "\n```\n\n";
  md += "Statistics of " + std::to_string(s.frames) + " frames of one still scene (bench/experiments/noise_job.hpp).\n\n";
  md += "| quantity | value |\n|---|---|\n";
  const auto row = [&](const char* name, const char* fmt, double x) {
    std::snprintf(buf, sizeof(buf), fmt, x);
    md += std::string("| ") + name + " | " + buf + " |\n";
  };
  row("invalid pixels per frame", "%.4f", s.invalid_frac);
  row("pixels valid in some frames only", "%.4f", s.flicker_frac);
  row("pixels valid in all frames", "%.0f", s.valid_pixels);
  row("flat pixels (3x3 span < flat_span_mm)", "%.0f", s.flat_pixels);
  row("edge pixels (3x3 span >= edge_span_mm)", "%.0f", s.edge_pixels);
  row("temporal std of depth, flat, median (mm)", "%.3f", s.flat_median_std_mm);
  row("temporal std of depth, edges, median (mm)", "%.3f", s.edge_median_std_mm);
  row("temporal std / mean of IR, flat, median", "%.4f", s.flat_ir_rel_std);
  row("residual correlation, flat, right neighbour", "%.3f", s.flat.right);
  row("residual correlation, flat, neighbour below", "%.3f", s.flat.down);
  row("residual correlation, edges, right neighbour", "%.3f", s.edge.right);
  row("residual correlation, edges, neighbour below", "%.3f", s.edge.down);
  if (s.straight_edge) {
    const EdgeSpread& e = *s.straight_edge;
    const PixelRect& r = *o.edge_roi;
    std::snprintf(buf, sizeof(buf), "straight edge in %d,%d,%d,%d (%s, near %.0f mm, far %.0f mm, %.1f deg)",
                  r.u0, r.v0, r.u1, r.v1, e.along_rows ? "rows" : "columns",
                  e.near_mm, e.far_mm, e.slope_deg);
    const std::string what = buf;
    std::snprintf(buf, sizeof(buf), "| edge pixels' spread about a fitted line (px), %s | %.3f |\n", what.c_str(), e.spread_px);
    md += buf;
  }
  md += "\nFlat pixels' temporal std of depth by mean depth:\n\n| depth (mm) | pixels | median std (mm) |\n|---|---|---|\n";
  for (const DepthBin& b : s.by_depth) {
    std::snprintf(buf, sizeof(buf), "| %.0f-%.0f | %d | %.3f |\n", b.from_mm, b.to_mm, b.pixels, b.median_std_mm);
    md += buf;
  }
  std::string yaml;  // sensor_fit.yaml, with --fit
  if (fit) {
    const auto step = [](const SensorFitStep& t) {
      return json{{"sigma_px", num(t.sigma_px)}, {"noise_scale", num(t.noise_scale)}, {"spread_px", num(t.spread_px)},
                  {"flat_std_mm", num(t.flat_std_mm)}, {"slope_deg", num(t.slope_deg)}};
    };
    json steps = json::array();
    for (const SensorFitStep& t : fit->steps) steps.push_back(step(t));
    j["fit"] = {{"config", o.fit.string()}, {"target", {{"spread_px", num(fit->target.spread_px)},
                                                        {"flat_std_mm", num(fit->target.flat_std_mm)},
                                                        {"slope_deg", num(fit->target.slope_deg)}}},
                {"base", step(fit->base)}, {"fitted", step(fit->fitted)}, {"steps", steps},
                {"warnings", fit->warnings}};
    md += "\n## The sensor profile fitted to it (`--fit " + o.fit.string() + "`)\n\n";
    md += "The config's first pile rendered " + std::to_string(s.frames) +
          " times under each setting tried (" + std::to_string(fit->steps.size()) +
          "; bench/experiments/sensor_fit.hpp). `sensor_fit.yaml` is the config's profile with the fitted "
          "settings.\n\n| | this recording | simulator, the config's profile | simulator, fitted |\n|---|---|---|---|\n";
    std::snprintf(buf, sizeof(buf), "| lateral_noise.sigma_px | | %.3f | **%.3f** |\n", fit->base.sigma_px,
                  fit->fitted.sigma_px);
    md += buf;
    std::snprintf(buf, sizeof(buf), "| x axial and amplitude noise | | 1 | **%.3f** |\n", fit->fitted.noise_scale);
    md += buf;
    std::snprintf(buf, sizeof(buf), "| edge pixels' spread (px) | %.3f | %.3f | %.3f |\n", fit->target.spread_px,
                  fit->base.spread_px, fit->fitted.spread_px);
    md += buf;
    std::snprintf(buf, sizeof(buf), "| flat temporal std of depth, median (mm) | %.3f | %.3f | %.3f |\n",
                  fit->target.flat_std_mm, fit->base.flat_std_mm, fit->fitted.flat_std_mm);
    md += buf;
    std::snprintf(buf, sizeof(buf), "| the edge's angle to the scan lines (deg) | %.1f | %.1f | %.1f |\n",
                  fit->target.slope_deg, fit->base.slope_deg, fit->fitted.slope_deg);
    md += buf;
    for (const std::string& w : fit->warnings) md += "\n**Warning:** " + w + ".\n";
    yaml = "# binpick sensor profile, fitted by:\n#   " + command + "\n# to " + o.source + ": edge spread " +
           fmt3(fit->target.spread_px) + " px, flat temporal std " + fmt3(fit->target.flat_std_mm) +
           " mm (noise.md). The rest is " + o.fit.string() + "'s profile.\n";
    for (const std::string& w : fit->warnings) yaml += "# warning: " + w + "\n";
    yaml += sensor_profile_to_yaml(fit->profile);
  }
  const std::string noise_json = j.dump(2) + "\n";
  std::vector<FolderFile> files = {{"noise.json", noise_json}, {"noise.md", md}};
  if (fit) files.push_back({"sensor_fit.yaml", yaml});
  write_new_folder(o.out, files);
  if (fit && fit_out) *fit_out = *fit;
  return s;
}

}  // namespace binpick
