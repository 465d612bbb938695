#include "bench/experiments/render_job.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"
#include "pipeline/types/rng.hpp"

namespace binpick {
namespace fs = std::filesystem;
using json = nlohmann::ordered_json;

Isometry3 experiment_T_world_cam(const ExperimentSpec& spec) {
  if (spec.camera_position_mm) return scene::look_at(*spec.camera_position_mm, *spec.camera_look_at_mm);
  return scene::default_T_world_cam(spec.sensor.camera, spec.bin.inner_x_mm + 2 * spec.bin.wall_thickness_mm,
                                    spec.bin.inner_y_mm + 2 * spec.bin.wall_thickness_mm, spec.bin.wall_height_mm);
}

SceneLook scene_look(const ExperimentSpec& spec, size_t model_count, uint64_t scene_seed) {
  SceneLook l;
  l.T_world_cam = experiment_T_world_cam(spec);
  l.model_albedo_scale.assign(model_count, 1.0);
  l.bin_ir_albedo = spec.bin_ir_albedo;
  const RandomizeSpec& r = spec.randomize;
  if (!r.any()) return l;
  // A stream of its own: the pile, the noise and the picks draw what they drew before.
  Rng rng(mix_seed(scene_seed, 0x72616e646f6dULL));
  const auto sym = [&](double a) { return a * (2 * rng.uniform() - 1); };
  for (int k = 0; k < 3; ++k) l.camera_offset_mm[k] = sym(r.camera_offset_mm[k]);
  l.camera_rotation_deg = {sym(r.camera_tilt_deg), sym(r.camera_tilt_deg), sym(r.camera_roll_deg)};
  for (double& a : l.model_albedo_scale) a = 1 + sym(r.object_albedo_frac);
  l.bin_albedo_scale = 1 + sym(r.bin_albedo_frac);
  l.noise_scale = rng.uniform(r.noise_scale_min, r.noise_scale_max);
  const double deg = M_PI / 180;
  l.T_world_cam.translation() += l.camera_offset_mm;
  l.T_world_cam.linear() = l.T_world_cam.linear() *
                           (Eigen::AngleAxisd(l.camera_rotation_deg.x() * deg, Eigen::Vector3d::UnitX()) *
                            Eigen::AngleAxisd(l.camera_rotation_deg.y() * deg, Eigen::Vector3d::UnitY()) *
                            Eigen::AngleAxisd(l.camera_rotation_deg.z() * deg, Eigen::Vector3d::UnitZ()))
                               .toRotationMatrix();
  l.bin_ir_albedo = std::min(1.0, spec.bin_ir_albedo * l.bin_albedo_scale);
  return l;
}

void check_looks_see_bin(const ExperimentSpec& spec, size_t model_count, int scenes) {
  if (!spec.randomize.any()) return;
  const auto vec = [](const Eigen::Vector3d& v) {
    char b[96];
    std::snprintf(b, sizeof(b), "(%.1f, %.1f, %.1f)", v.x(), v.y(), v.z());
    return std::string(b);
  };
  for (int s = 0; s < scenes; ++s) {
    const SceneLook look = scene_look(spec, model_count, mix_seed(spec.seed, static_cast<uint64_t>(s)));
    try {
      scene::check_camera_sees_bin(spec.sensor.camera, look.T_world_cam, spec.bin);
    } catch (const Error& e) {
      std::string why = e.what();  // "camera: what. fix": what alone
      if (why.rfind("camera: ", 0) == 0) why = why.substr(8);
      if (const size_t dot = why.rfind(". "); dot != std::string::npos) why.resize(dot);
      throw make_error(spec.config_file.string() + ": randomize",
                       "scene " + std::to_string(s) + "'s camera, moved by " + vec(look.camera_offset_mm) +
                           " mm and turned by " + vec(look.camera_rotation_deg) + " deg, no longer sees the bin (" +
                           why + ")",
                       "Lower camera_offset_mm, camera_tilt_deg or camera_roll_deg, or raise the camera");
    }
  }
}

LookedWorld::LookedWorld(const physics::Pile& pile, const sensor::ToFSensor& run_sensor, const SceneLook& look) {
  if (look.noise_scale != 1) {
    sensor::ToFParams p = run_sensor.params();
    p.scale_noise(look.noise_scale);
    own_ = std::make_unique<sensor::ToFSensor>(p, run_sensor);
  }
  world_ = std::make_unique<scene::SimWorld>(pile, own_ ? *own_ : run_sensor, look.T_world_cam, look.bin_ir_albedo,
                                             look.model_albedo_scale);
}

RenderResult run_render(const ExperimentSpec& spec, const ExperimentModels& models, uint64_t seed,
                        const DropProgressFn& on_progress) {
  RenderResult r;
  // A camera that misses the bin fails before the (slower) drop.
  scene::check_camera_sees_bin(spec.sensor.camera, experiment_T_world_cam(spec), spec.bin);
  const SceneLook look = scene_look(spec, models.models.size(), seed);  // the pile's seed, as run_scene's
  scene::check_camera_sees_bin(spec.sensor.camera, look.T_world_cam, spec.bin);
  r.scene = run_scene(spec, models, seed, on_progress);
  sensor::ToFParams p = spec.sensor;
  p.scale_noise(look.noise_scale);
  r.sensor = std::make_unique<sensor::ToFSensor>(p);
  r.world = std::make_unique<scene::SimWorld>(*r.scene.pile, *r.sensor, look.T_world_cam, look.bin_ir_albedo,
                                              look.model_albedo_scale);
  const auto t0 = std::chrono::steady_clock::now();
  r.frame = r.world->render(mix_seed(seed, 0));  // frame 0 of this scene
  r.render_wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

namespace {

json rect(const cv::Rect& b) { return json::array({b.x, b.y, b.width, b.height}); }

cv::Mat colour_depth(const cv::Mat& depth) {
  double lo = 1e9, hi = 0;
  for (int v = 0; v < depth.rows; ++v)
    for (int u = 0; u < depth.cols; ++u) {
      const float d = depth.at<float>(v, u);
      if (d > 0) {
        lo = std::min(lo, double(d));
        hi = std::max(hi, double(d));
      }
    }
  cv::Mat norm(depth.size(), CV_8U, cv::Scalar(0)), out;
  if (hi > lo) depth.convertTo(norm, CV_8U, -255.0 / (hi - lo), 255.0 * hi / (hi - lo));  // near = bright
  cv::applyColorMap(norm, out, cv::COLORMAP_TURBO);
  out.setTo(cv::Scalar(0, 0, 0), depth <= 0);
  return out;
}

cv::Mat colour_ir(const cv::Mat& ir) {
  cv::Mat s, norm, out;
  cv::sqrt(ir, s);
  double hi = 0;
  cv::minMaxLoc(s, nullptr, &hi);
  s.convertTo(norm, CV_8U, hi > 0 ? 255.0 / hi : 0.0);
  cv::applyColorMap(norm, out, cv::COLORMAP_INFERNO);
  return out;
}

cv::Mat colour_ids(const cv::Mat& ids) {
  cv::Mat out(ids.size(), CV_8UC3, cv::Scalar(0, 0, 0));
  for (int v = 0; v < ids.rows; ++v)
    for (int u = 0; u < ids.cols; ++u) {
      const int id = ids.at<int>(v, u);
      if (id == render::kStaticHit) {
        out.at<cv::Vec3b>(v, u) = {60, 60, 60};
      } else if (id >= 0) {
        const uint64_t h = mix_seed(12345, static_cast<uint64_t>(id));
        out.at<cv::Vec3b>(v, u) = {uchar(80 + h % 176), uchar(80 + (h >> 8) % 176), uchar(80 + (h >> 16) % 176)};
      }
    }
  return out;
}

std::vector<unsigned char> png(const cv::Mat& m) {
  std::vector<unsigned char> buf;
  cv::imencode(".png", m, buf);
  return buf;
}

}  // namespace

std::string frame_gt_json(const ExperimentSpec& spec, const RenderResult& r) {
  const auto& cam = spec.sensor.camera;
  json j;
  j["format"] = "binpick.frame_gt/1";
  j["seed"] = r.scene.seed;
  j["cam_K"] = {cam.fx, 0.0, cam.cx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 1.0};
  j["distortion"] = {{"k1", cam.k1}, {"k2", cam.k2}, {"p1", cam.p1}, {"p2", cam.p2}, {"k3", cam.k3}};
  j["width"] = cam.width;
  j["height"] = cam.height;
  j["T_world_cam"] = to_row_major(r.frame.gt.T_world_cam);
  j["topmost_rule"] = "occluded-by-objects pixels of the amodal mask <= max(2, 0.5% of px_count_all)";
  j["objects"] = json::array();
  for (const auto& o : r.frame.gt.objects) {
    const Eigen::Matrix3d R = o.T_cam_obj.linear();
    json Rj = json::array();
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) Rj.push_back(R(a, b));
    const Eigen::Vector3d t = o.T_cam_obj.translation();
    j["objects"].push_back({{"id", o.id}, {"class", o.class_name}, {"obj_id", o.model_index + 1},
                            {"cam_R_m2c", Rj}, {"cam_t_m2c", {t.x(), t.y(), t.z()}},
                            {"px_count_all", o.px_count_all}, {"px_count_valid", o.px_count_valid},
                            {"px_count_visib", o.px_count_visib}, {"visib_fract", o.visib_fract},
                            {"bbox_obj", rect(o.bbox_obj)}, {"bbox_visib", rect(o.bbox_visib)},
                            {"topmost", o.topmost}, {"px_occluded_by_objects", o.px_occluded_by_objects}});
  }
  return j.dump(1) + "\n";
}

void write_render(const fs::path& out_dir, const ExperimentSpec& spec, const RenderResult& r) {
  // Everything is encoded in memory first: a failure leaves nothing behind.
  const std::vector<std::pair<std::string, std::vector<unsigned char>>> files = {
      {"depth.png", png(colour_depth(r.frame.sensor.frame.depth_mm))},
      {"ir.png", png(colour_ir(r.frame.sensor.frame.ir))},
      {"mask.png", png(colour_ids(r.frame.gt.instance_ids))}};
  const std::string gt = frame_gt_json(spec, r);
  const auto created = create_directories_tracked(out_dir);
  try {
    for (const auto& [name, bytes] : files) write_file_atomic(out_dir / name, bytes);
    write_file_atomic(out_dir / "gt.json", gt);
  } catch (...) {
    std::error_code ec;
    for (const auto& [name, bytes] : files) fs::remove(out_dir / name, ec);
    remove_created_directories(created);
    throw;
  }
}

}  // namespace binpick
