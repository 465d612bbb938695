#include "bench/experiments/run_job.hpp"

#include <cctype>
#include <chrono>
#include <cstdio>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "bench/dataset/dataset_job.hpp"
#include "bench/experiments/oracle_detector.hpp"
#include "bench/experiments/pose_average.hpp"
#include "bench/experiments/source_spec.hpp"
#include "bench/experiments/sim_source.hpp"
#include "pipeline/detect/geometric_detector.hpp"
#include "pipeline/detect/yolo_detector.hpp"
#include "pipeline/sources/file_source.hpp"
#include "pipeline/sources/freenect2_source.hpp"
#include "pipeline/sources/temporal_fusion.hpp"
#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"
#include "pipeline/types/parse_id.hpp"

namespace binpick {
namespace fs = std::filesystem;
using json = nlohmann::ordered_json;

namespace {

std::vector<fs::path> scene_folders(const fs::path& dir) {
  if (fs::is_regular_file(dir / "scene_camera.json")) return {dir};
  std::vector<fs::path> out;
  for (const fs::path& root : {dir, dir / "train_pbr"}) {
    std::error_code ec;
    if (!fs::is_directory(root, ec)) continue;
    for (const auto& e : fs::directory_iterator(root, ec))
      if (fs::is_regular_file(e.path() / "scene_camera.json")) out.push_back(e.path());
  }
  std::sort(out.begin(), out.end());
  if (out.empty())
    throw make_error(dir.string(), "no BOP scene here (no scene_camera.json in it or in its sub-folders)",
                     "Pass a scene folder such as DATASET/train_pbr/000000, or a dataset folder");
  return out;
}

int scene_number(const fs::path& dir, int fallback) {
  const std::string n = dir.filename().string();
  if (n.empty() || !std::all_of(n.begin(), n.end(), [](unsigned char c) { return std::isdigit(c); })) return fallback;
  const int id = parse_id(n);
  if (id < 0)
    throw make_error(dir.string(), "the scene folder's number is past the largest scene id, 2147483647",
                     "Rename the folder to its scene id, e.g. 000001");
  return id;
}

json times_json(const StageTimes& t) {
  return {{"encode", t.encode}, {"filter_detect", t.filter_detect}, {"back_project", t.back_project},
          {"plane", t.plane}, {"register", t.reg}, {"verify", t.verify}, {"total", t.total}};
}

std::string fmt(double v) {
  char b[32];
  std::snprintf(b, sizeof(b), "%.6f", v);
  return b;
}


}  // namespace

// The IR image (ch2) cropped to the ch3 foreground (the bin and its
// contents) and enlarged 3x, with the boxes (yellow) and the model's
// vertices at the estimated pose (green; a red label: no pose).
cv::Mat pipeline_overlay(const Frame& f, const cv::Mat& encoded, const PipelineResult& r, const std::vector<ObjectModel>& models) {
  constexpr int kScale = 3;
  cv::Mat ch[3], img;
  cv::split(encoded, ch);
  cv::Rect crop = cv::boundingRect(ch[2] > 0);
  crop = cv::Rect(crop.x - 8, crop.y - 8, crop.width + 16, crop.height + 16) & cv::Rect(0, 0, encoded.cols, encoded.rows);
  if (crop.width < 16 || crop.height < 16) crop = cv::Rect(0, 0, encoded.cols, encoded.rows);
  cv::cvtColor(ch[1](crop), img, cv::COLOR_GRAY2BGR);
  cv::resize(img, img, crop.size() * kScale, 0, 0, cv::INTER_NEAREST);
  const auto to_img = [&](double u, double v) {
    return cv::Point(cvRound((u - crop.x + 0.5) * kScale), cvRound((v - crop.y + 0.5) * kScale));
  };
  for (const ObjectEstimate& o : r.objects) {
    const cv::Scalar colour = o.ok ? cv::Scalar(60, 220, 60) : cv::Scalar(60, 60, 230);
    if (o.ok) {
      const Mesh& mesh = models[o.detection.class_id].mesh;
      const size_t step = std::max<size_t>(1, mesh.vertices.size() / 1500);
      for (size_t i = 0; i < mesh.vertices.size(); i += step) {
        const Eigen::Vector3d p = o.reg.T_cam_obj * mesh.vertices[i].cast<double>();
        if (p.z() <= 0) continue;
        const Eigen::Vector2d uv = f.camera.project(p);
        cv::circle(img, to_img(uv.x(), uv.y()), 1, colour, -1);
      }
    }
    const cv::Rect& b = o.detection.box;
    cv::rectangle(img, to_img(b.x - 0.5, b.y - 0.5), to_img(b.x + b.width - 0.5, b.y + b.height - 0.5),
                  cv::Scalar(0, 220, 255), 1);
    char label[64];
    std::snprintf(label, sizeof(label), "%s %.2f", models[o.detection.class_id].class_name.c_str(), o.detection.score);
    cv::putText(img, label, to_img(b.x - 0.5, b.y - 0.5) + cv::Point(0, -3), cv::FONT_HERSHEY_SIMPLEX, 0.4, colour, 1,
                cv::LINE_AA);
  }
  return img;
}

PipelineParams pipeline_params_for(const ExperimentSpec& spec, PipelineParams base) {
  base.encode = encode_params_for(spec);
  base.floor = floor_params_for(spec);
  base.reg.silhouette_sigma_mm = silhouette_sigma_for(spec);
  base.verify.relook = spec.pipeline.relook;
  base.plane.delta_mm = spec.pipeline.plane_delta_mm;
  base.delta_height_frac = spec.pipeline.plane_delta_height_frac;
  base.pose_face_down = spec.pipeline.pose_face_down;
  base.reg.coarse_shift_mm = spec.pipeline.coarse_shift_mm;
  return base;
}

void warn_once(const std::string& message) {
  static std::set<std::string> told;
  if (told.insert(message).second) std::fprintf(stderr, "binpick: warning: %s\n", message.c_str());
}

std::shared_ptr<Detector> make_detector(const std::string& name, const ExperimentModels& models,
                                        const EncodeParams& encode, bool has_ground_truth, OracleDetector** oracle) {
  if (name == "geometric") {
    std::vector<RingClass> classes;
    for (size_t i = 0; i < models.models.size(); ++i) classes.push_back(ring_class(models.models[i], int(i)));
    return std::make_shared<GeometricDetector>(classes, encode);
  }
  if (name == "oracle") {
    if (!has_ground_truth) throw make_error("--detector oracle", "needs ground truth", "Use it with --source sim:CFG");
    auto d = std::make_shared<OracleDetector>();
    if (oracle) *oracle = d.get();
    return d;
  }
  if (name.rfind("yolo:", 0) == 0) {
    if (name.size() == 5) throw make_error("--detector yolo:", "names no model folder", "Use e.g. yolo:assets/detectors/hex_ring");
    auto y = YoloDetector::from_dir(name.substr(5));
    if (y->class_names().size() != models.models.size())
      throw make_error(name, "the detector has " + std::to_string(y->class_names().size()) +
                                 " classes, the experiment " + std::to_string(models.models.size()) + " objects",
                       "Use a detector trained for these objects");
    // Box class i is posed as object i; names that differ are most often
    // the other ring's model (a transfer test is the exception).
    for (size_t i = 0; i < models.models.size(); ++i)
      if (y->class_names()[i] != models.models[i].class_name)
        warn_once(name + ": its class " + std::to_string(i) + " is '" + y->class_names()[i] +
                  "', the experiment's object " + std::to_string(i) + " is '" + models.models[i].class_name +
                  "': its boxes are posed as that object. Use the detector trained for these objects");
    return y;
  }
  throw make_error("--detector " + name, "unknown detector", "Use yolo:MODEL_DIR, geometric or oracle");
}

std::string detector_area_mismatch(const Detector& detector, const std::string& name, const ExperimentSpec& spec) {
  const auto* yolo = dynamic_cast<const YoloDetector*>(&detector);
  if (!yolo || yolo->roi().empty()) return "";
  const cv::Rect trained = yolo->roi(), bin = bin_roi(spec);
  if (trained == bin) return "";
  const auto rect = [](const cv::Rect& r) {
    return std::to_string(r.x) + " " + std::to_string(r.y) + " " + std::to_string(r.width) + " x " +
           std::to_string(r.height) + " px";
  };
  const double inside = bin.area() > 0 ? 100.0 * (trained & bin).area() / bin.area() : 0;
  char pct[16];
  std::snprintf(pct, sizeof(pct), "%.0f %%", inside);
  return name + " was trained on frames whose bin lies at " + rect(trained) + " (its roi.txt); " + spec.name +
         "'s bin lies at " + rect(bin) + ", " + pct +
         " of it inside that area. Rings outside it go undetected, and rings of another size in pixels are detected "
         "worse. Train a detector on this config's frames (binpick dataset --config ..., then binpick train)";
}

std::string part_too_small(const ObjectModel& model, const ExperimentSpec& spec) {
  bool round = false;  // continuous about its own z axis: no angle to find
  for (const ContinuousSymmetry& c : model.symmetries.continuous) round |= std::abs(c.axis.normalized().z()) > 0.999;
  const double min_px = round ? 15 : 24;
  const double floor_mm = experiment_T_world_cam(spec).translation().norm();  // to the floor's centre, the origin
  const double px = spec.sensor.camera.fx * model.diameter_mm / floor_mm;
  if (px >= min_px) return "";
  const double jitter_mm =
      spec.sensor.lateral_noise.factor() * spec.sensor.lateral_sigma_px * floor_mm / spec.sensor.camera.fx;
  char msg[700];
  std::snprintf(msg, sizeof msg,
                "%s is %.0f px across at the bin floor (diameter %.1f mm, %.0f mm from the camera). Below %.0f px a "
                "part %s loses precision even with oracle boxes (README, \"How small a part can be\"): the TP rule's "
                "MSSD bound, 0.1 x the diameter, is %.1f mm, and the sensor's edge jitter there %.1f mm (1 sigma). "
                "A camera nearer the bin (camera: position_mm) or a larger part gives more pixels",
                model.class_name.c_str(), px, model.diameter_mm, floor_mm, min_px,
                round ? "round about its axis" : "with an angle about its axis to find", 0.1 * model.diameter_mm,
                jitter_mm);
  return msg;
}

void PartsOnASide::count(const physics::Pile& pile, const Isometry3& T_world_cam) {
  const Eigen::Vector3d cam_z = T_world_cam.rotation().col(2);
  for (const auto& s : pile.objects()) {
    if (!s.in_bin || s.model_index < 0) continue;
    const size_t m = static_cast<size_t>(s.model_index);
    if (dropped.size() <= m) dropped.resize(m + 1, 0), on_a_side.resize(m + 1, 0);
    ++dropped[m];
    on_a_side[m] += std::abs(s.T_world_obj.rotation().col(2).dot(cam_z)) < 0.5;
  }
}

// The rings: hex 2 of 600, circular 15 of 400 (leaning on a wall or a
// ring); a thick L bracket 23 of 48. 1 in 10 is well above the rings'
// share; 3 or more, so that one ring leaning on a wall of a small pile is
// no sign.
std::vector<std::string> PartsOnASide::warnings(const std::vector<ObjectModel>& models) const {
  std::vector<std::string> out;
  for (size_t m = 0; m < dropped.size() && m < models.size(); ++m)
    if (on_a_side[m] >= 3 && 10 * on_a_side[m] >= dropped[m]) {
      char msg[600];
      std::snprintf(msg, sizeof msg,
                    "%s: %d of its %d parts in the piles rest on a side (z axis more than 60 deg from the camera's). "
                    "The pipeline poses a part by its top face, the model's z face up or down, so those are posed "
                    "late or wrong (FP wrong_pose). It is made for flat parts that lie face up or face down",
                    models[m].class_name.c_str(), on_a_side[m], dropped[m]);
      out.push_back(msg);
    }
  return out;
}

std::string plane_delta_near_height(const ObjectModel& model, const PipelineParams& params) {
  const double height = mesh_bbox(model.mesh).sizes().z();
  const double delta = params.delta_height_frac > 0 ? params.delta_height_frac * height : params.plane.delta_mm;
  if (height - delta >= 1.5) return "";
  char msg[600];
  std::snprintf(msg, sizeof msg,
                "%s is %.1f mm high and Eq. 5's delta is %.1f mm: points down to that depth below its top face count "
                "as the face, so the floor or the part below, seen beside it or through a hole, may too. Set "
                "pipeline: plane_delta_mm at least 1.5 mm under the thinnest part's height, or "
                "plane_delta_height_frac (e.g. 0.5)",
                model.class_name.c_str(), height, delta);
  return msg;
}

RunReport run_pipeline_job(const RunOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  const SourceSpec source = parse_source(o.source);
  const bool sim = source.sim, file = source.file, kinect = source.kinect;
  const fs::path& src_path = source.path;
  if ((file || kinect) && o.config.empty())
    throw make_error("--source " + o.source, "a recorded or live source needs the experiment config",
                     "Pass --config CFG (its objects and working area)");
  const ExperimentSpec spec = load_experiment(sim ? src_path : o.config, o.sensor);
  const ExperimentModels models = load_models(spec);
  if (o.out.empty()) throw make_error("--out", "missing", "Pass an output folder");
  check_new_output_folder(o.out);  // before any work: a run must not fail only at its end
  std::error_code ec;
  if (o.scenes < 0 || o.frames_per_scene < 0)
    throw make_error("--scenes / --frames", "must be >= 0", "Leave them out, or 0, for the source's default");
  if (kinect && o.scenes > 0)
    throw make_error("--scenes " + std::to_string(o.scenes), "a live source is one scene",
                     "Leave --scenes out; --frames sets how many live frames");
  const int scenes_wanted = o.scenes > 0 ? o.scenes : sim ? 1 : std::numeric_limits<int>::max();
  const int frames_wanted = o.frames_per_scene > 0 ? o.frames_per_scene : file ? std::numeric_limits<int>::max() : 5;
  if (o.overlays < 0) throw make_error("--overlays " + std::to_string(o.overlays), "must be >= 0", "Use 0 for none");
  if (o.fuse < 1) throw make_error("--fuse " + std::to_string(o.fuse), "must be >= 1", "Use 1 for one frame");
  if (o.fuse > 1 && sim)
    throw make_error("--fuse", "is for recorded and live frames",
                     "For simulated piles use binpick bench --capture-frames, which renders the still bin again");
  if (o.average < 1 || o.average > 100)
    throw make_error("--average " + std::to_string(o.average), "must be 1-100", "Use 1 for one frame's poses");
  if (o.average > 1 && sim)
    throw make_error("--average", "is for recorded and live frames",
                     "For simulated piles use binpick bench --average-frames, which renders the still bin again");
  std::unique_ptr<Freenect2Source> live;
  if (kinect) {
    Freenect2Params kp = o.kinect;
    if (!source.serial.empty()) kp.serial = source.serial;
    live = std::make_unique<Freenect2Source>(kp);  // a clear error if there is none, before the detector loads
  }

  const PipelineParams pp = pipeline_params_for(spec, o.pipeline);
  OracleDetector* oracle = nullptr;
  const std::shared_ptr<Detector> detector = make_detector(o.detector, models, pp.encode, sim, &oracle);
  for (const ObjectModel& m : models.models)
    if (const std::string w = plane_delta_near_height(m, pp); !w.empty()) warn_once(w);
  if (sim) {  // a recording's camera may stand anywhere over its bin
    if (const std::string w = detector_area_mismatch(*detector, o.detector, spec); !w.empty()) warn_once(w);
    for (const ObjectModel& m : models.models)
      if (const std::string w = part_too_small(m, spec); !w.empty()) warn_once(w);
  }
  const Pipeline pipe(models.models, detector, pp);

  RunReport rep;
  const std::string header = "scene_id,im_id,obj_id,score,R,t,time\n";
  std::string csv = header, verified_csv = header, dets, frames;
  std::vector<std::pair<std::string, std::vector<unsigned char>>> pngs;
  std::vector<std::vector<metrics::SymTransform>> syms;
  for (const auto& m : models.models) syms.push_back(metrics::symmetry_transforms(m.symmetries));
  // One pipeline run on `still`: fuse x average consecutive frames of a
  // still bin (one frame for simulated piles). Each `fuse` frames are fused;
  // the first fused frame's objects are the estimates, each pose averaged
  // with the same object's poses in the other fused frames; stage times and
  // detector runs add up over all of them.
  const size_t per_run = static_cast<size_t>(o.fuse), runs_per_image = static_cast<size_t>(o.average);
  const auto process = [&](int scene_id, int im_id, const std::vector<Frame>& still, const scene::FrameGroundTruth* gt) {
    if (oracle) oracle->set_ground_truth(gt);
    // Averaged poses are in one camera's frame, so every frame must be that
    // camera's (fusion checks its own frames; --average alone did not).
    const cv::Size first = still.front().depth_mm.size();
    for (size_t k = 1; k < still.size(); ++k)
      if (still[k].depth_mm.size() != first)
        throw make_error("image " + std::to_string(im_id) + ", frame " + std::to_string(k) + " of its run",
                         "is " + std::to_string(still[k].depth_mm.cols) + " x " + std::to_string(still[k].depth_mm.rows) +
                             ", not the first frame's " + std::to_string(first.width) + " x " +
                             std::to_string(first.height),
                         "Fuse or average frames of one camera looking at a still bin");
    const auto ti = std::chrono::steady_clock::now();
    PipelineResult r;
    std::vector<PipelineResult> more;  // the other fused frames'
    for (size_t k = 0; k < runs_per_image; ++k) {
      PipelineResult x = pipe.process(fuse_frames({still.begin() + k * per_run, still.begin() + (k + 1) * per_run}));
      if (k == 0) r = std::move(x);
      else more.push_back(std::move(x));
    }
    std::vector<int> averaged(r.objects.size(), 1);
    for (size_t i = 0; i < r.objects.size() && !more.empty(); ++i)
      if (r.objects[i].ok)
        r.objects[i] = average_pose(r.objects[i], more, syms[static_cast<size_t>(r.objects[i].detection.class_id)], 4,
                                    &averaged[i]);
    for (const PipelineResult& m : more) {
      r.filter.detector_runs += m.filter.detector_runs;
      r.deeper_runs += m.deeper_runs;
      r.relook_runs += m.relook_runs;
      for (double StageTimes::*t : {&StageTimes::encode, &StageTimes::filter_detect, &StageTimes::back_project,
                                    &StageTimes::plane, &StageTimes::reg, &StageTimes::verify, &StageTimes::total})
        r.times.*t += m.times.*t;
    }
    const Frame& f = still.front();
    const double image_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - ti).count();
    ++rep.frames;
    rep.detector_runs += r.filter.detector_runs + r.deeper_runs + r.relook_runs;
    rep.time_ms.encode += r.times.encode;
    rep.time_ms.filter_detect += r.times.filter_detect;
    rep.time_ms.back_project += r.times.back_project;
    rep.time_ms.plane += r.times.plane;
    rep.time_ms.reg += r.times.reg;
    rep.time_ms.verify += r.times.verify;
    rep.time_ms.total += r.times.total;
    json line = {{"scene_id", scene_id}, {"im_id", im_id}, {"source", f.source_id},
                 {"found", r.filter.found}, {"t_mm", r.filter.t_mm}, {"detector_runs", r.filter.detector_runs},
                 {"deeper_runs", r.deeper_runs}, {"relook_runs", r.relook_runs},
                 {"filter_levels", r.filter.levels}, {"detections", r.objects.size()},
                 {"time_ms", times_json(r.times)}};
    if (runs_per_image > 1) line["average"] = runs_per_image;  // absent at 1: one-frame output is unchanged
    if (pipe.params().floor.follow)  // encode: follow_floor; absent otherwise
      line["floor"] = {{"measured", r.floor.measured}, {"shift_mm", r.floor.shift_mm},
                       {"floor_pixels", r.floor.floor_pixels}, {"pixels", r.floor.pixels},
                       {"floor_ir", r.floor.floor_ir}, {"ir_threshold", r.encode.ir_threshold}};
    frames += line.dump() + "\n";
    for (size_t i = 0; i < r.objects.size(); ++i) {
      const ObjectEstimate& e = r.objects[i];
      ++rep.detections;
      rep.poses_ok += e.ok;
      const Eigen::Matrix3d R = e.reg.T_cam_obj.linear();
      const Eigen::Vector3d t = e.reg.T_cam_obj.translation();
      if (e.ok) {
        std::string Rs, ts;
        for (int a = 0; a < 9; ++a) Rs.append(a ? " " : "").append(fmt(R(a / 3, a % 3)));
        for (int a = 0; a < 3; ++a) ts.append(a ? " " : "").append(fmt(t(a)));
        const std::string row = std::to_string(scene_id) + "," + std::to_string(im_id) + "," +
                                std::to_string(e.detection.class_id + 1) + "," + fmt(e.detection.score) + "," + Rs +
                                "," + ts + "," + fmt(image_s) + "\n";
        csv += row;
        if (e.verify.checked && e.verify.pass) verified_csv += row;
      }
      json j = {{"scene_id", scene_id}, {"im_id", im_id}, {"obj_id", e.detection.class_id + 1},
                {"class", models.models[e.detection.class_id].class_name}, {"score", e.detection.score},
                {"box", {e.detection.box.x, e.detection.box.y, e.detection.box.width, e.detection.box.height}},
                {"t_filter_mm", r.filter.t_mm}, {"ok", e.ok}, {"region_points", e.region_points},
                {"plane", {{"ok", e.plane.ok}, {"normal", {e.plane.normal.x(), e.plane.normal.y(), e.plane.normal.z()}},
                           {"d", e.plane.d}, {"inliers", e.plane.inliers}, {"selected", e.plane.selected.size()}}},
                {"register", {{"fitness", e.reg.fitness}, {"inlier_rmse_mm", e.reg.inlier_rmse_mm},
                              {"iterations", e.reg.iterations}, {"converged", e.reg.converged},
                              {"start", e.reg.start}, {"in_plane_spread_deg", e.reg.in_plane_spread_deg},
                              {"face_down", e.face_down}}},
                {"verify", {{"checked", e.verify.checked}, {"pass", e.verify.pass}, {"reason", e.verify.reason},
                            {"box_iou", e.verify.box_iou}, {"occluded_frac", e.verify.occluded_frac},
                            {"rim_occluded_frac", e.verify.rim_occluded_frac}, {"support_frac", e.verify.support_frac},
                            {"behind_patch_frac", e.verify.behind_patch_frac}, {"bounds_used", e.verify.bounds_used},
                            {"model_px", e.verify.model_px}}},
                {"t_mm", {t.x(), t.y(), t.z()}}, {"time_ms", times_json(e.times)}};
      if (runs_per_image > 1) j["averaged_poses"] = averaged[i];  // this pose's, its own included
      if (gt) {  // the ground truth this box covers best
        const scene::ObjectGroundTruth* best = nullptr;
        double best_iou = 0;
        for (const auto& g : gt->objects)
          if (g.px_count_visib > 0 && box_iou(e.detection.box, g.bbox_visib) > best_iou) {
            best_iou = box_iou(e.detection.box, g.bbox_visib);
            best = &g;
          }
        if (best)
          j["gt"] = {{"id", best->id}, {"box_iou", best_iou}, {"topmost", best->topmost},
                     {"visib_fract", best->visib_fract},
                     {"t_err_mm", (t - best->T_cam_obj.translation()).norm()}};
      }
      dets += j.dump() + "\n";
    }
    if (static_cast<int>(pngs.size()) < o.overlays) {
      std::vector<unsigned char> buf;
      cv::imencode(".png", pipeline_overlay(f, r.encoded, r, models.models), buf);
      char name[64];
      std::snprintf(name, sizeof(name), "overlays/%06d_%06d.png", scene_id, im_id);
      pngs.emplace_back(name, std::move(buf));
    }
  };

  if (sim) {
    SimSource src(spec, models, scenes_wanted, frames_wanted);
    Frame f;
    scene::FrameGroundTruth gt;
    PartsOnASide sides;
    const Isometry3 T_world_cam = experiment_T_world_cam(spec);
    while (src.next(f, gt)) {
      if (src.frame_index() == 0) sides.count(src.pile(), T_world_cam);  // the pile as dropped
      process(src.scene_index(), src.frame_index(), {f}, &gt);
    }
    for (const std::string& w : sides.warnings(models.models)) warn_once(w);
  } else if (live) {
    // Live frames as they come, one after another (scene 0), fuse x average per run.
    for (int k = 0; k < frames_wanted; ++k) {
      std::vector<Frame> still;
      for (size_t j = 0; j < per_run * runs_per_image; ++j) still.push_back(live->next());
      process(0, k, still, nullptr);
    }
  } else {
    std::vector<fs::path> scenes = scene_folders(src_path);
    if (scenes.size() > static_cast<size_t>(scenes_wanted)) scenes.resize(static_cast<size_t>(scenes_wanted));
    for (size_t s = 0; s < scenes.size(); ++s) {
      FileSource src(scenes[s]);
      // Images in id order, fuse x average at a time (the first one's id);
      // a shorter rest at the end of a scene is left out.
      const std::vector<int>& ids = src.image_ids();
      const size_t n = per_run * runs_per_image;
      if (ids.size() < n)
        throw make_error(scenes[s].string(),
                         std::to_string(ids.size()) + " frames, fewer than --fuse " + std::to_string(o.fuse) +
                             (o.average > 1 ? " x --average " + std::to_string(o.average) : ""),
                         "Record more frames of the still bin, or lower --fuse or --average");
      for (size_t k = 0; k + n <= ids.size() && k / n < static_cast<size_t>(frames_wanted); k += n) {
        std::vector<Frame> still;
        for (size_t j = 0; j < n; ++j) still.push_back(src.read(ids[k + j]));
        process(scene_number(scenes[s], int(s)), ids[k], still, nullptr);
      }
    }
  }

  std::vector<FolderFile> out_files = {{"estimates.csv", csv}, {"detections.jsonl", dets}, {"frames.jsonl", frames}};
  // With verification off (--no-verify) no pose passed it: no file, rather
  // than an empty one that reads as "every pose failed".
  if (pp.verify.enabled) out_files.push_back({"estimates_verified.csv", verified_csv});
  for (const auto& [name, buf] : pngs) out_files.push_back({name, bytes_of(buf)});
  write_new_folder(o.out, out_files, {"overlays"});
  rep.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return rep;
}

}  // namespace binpick
