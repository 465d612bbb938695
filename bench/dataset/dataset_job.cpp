#include "bench/dataset/dataset_job.hpp"

#include <unistd.h>

#include <mutex>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "bench/dataset/coco_rle.hpp"
#include "bench/experiments/render_job.hpp"
#include "pipeline/register/register.hpp"
#include "pipeline/sources/file_source.hpp"
#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"
#include "pipeline/types/rng.hpp"

namespace binpick {
namespace fs = std::filesystem;
using json = nlohmann::ordered_json;

namespace {

constexpr double kDepthScale = 0.1;  // BOP depth_scale: PNG value * 0.1 = mm
constexpr const char* kSplit = "train_pbr";

std::string id6(int i) {
  char b[16];
  std::snprintf(b, sizeof(b), "%06d", i);
  return b;
}

std::vector<unsigned char> png(const cv::Mat& m) {
  std::vector<unsigned char> buf;
  if (!cv::imencode(".png", m, buf)) throw make_error("dataset", "PNG encoding failed", "");
  return buf;
}

json rect(const cv::Rect& b) { return json::array({b.x, b.y, b.width, b.height}); }

json flat(const Eigen::Matrix3d& R) {
  json j = json::array();
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) j.push_back(R(a, b));
  return j;
}

json vec(const Eigen::Vector3d& t) { return json::array({t.x(), t.y(), t.z()}); }

std::string frame_key(int scene, int frame) { return id6(scene) + "_" + id6(frame); }

struct Layout {
  fs::path root;
  fs::path scene_dir(int s) const { return root / kSplit / id6(s); }
  fs::path record(int s, int f) const { return root / ".binpick" / "frames" / (frame_key(s, f) + ".json"); }
  fs::path manifest() const { return root / ".binpick" / "dataset.json"; }
  fs::path lock() const { return root / ".binpick" / "lock"; }
};

bool labelled(const ExperimentSpec& spec, const scene::ObjectGroundTruth& o) {
  if (o.px_count_visib == 0) return false;
  if (spec.dataset.labels == DatasetSpec::Labels::Topmost) return o.topmost;
  return o.visib_fract >= spec.dataset.min_visib_fract;
}

// Darknet labels of an encoded (possibly depth-filtered) image cropped to
// roi: the labelled objects of which at least half the visible mask shows in
// ch3 (the oracle's rule, bench/experiments/oracle_detector.hpp), with their
// visible box, normalised to the crop. `dont_care` gets the objects within
// dataset.dont_care_band of either threshold, in the same form.
struct DarknetLabels {
  std::string labels, dont_care;
};

DarknetLabels darknet_labels(const ExperimentSpec& spec, const scene::FrameGroundTruth& gt, const cv::Mat& encoded,
                             const cv::Rect& roi) {
  DarknetLabels out;
  const double band = spec.dataset.dont_care_band;
  for (const auto& ob : gt.objects) {
    if (ob.px_count_visib == 0) continue;
    const bool label = labelled(spec, ob);
    const bool near_visib = !label && spec.dataset.labels == DatasetSpec::Labels::Visible &&
                            ob.visib_fract >= spec.dataset.min_visib_fract - band;
    if (!label && !near_visib) continue;
    int shown = 0;
    const cv::Rect& b = ob.bbox_visib;
    for (int v = b.y; v < b.y + b.height; ++v)
      for (int u = b.x; u < b.x + b.width; ++u)
        shown += ob.mask_visib.at<uchar>(v, u) && encoded.at<cv::Vec3b>(v, u)[2];
    const cv::Rect c = b & roi;
    const double shown_frac = double(shown) / ob.px_count_visib;
    if (c.area() == 0 || shown_frac < 0.5 - band) continue;
    std::string& to = label && shown_frac >= 0.5 ? out.labels : out.dont_care;
    char line[160];
    std::snprintf(line, sizeof(line), "%d %.6f %.6f %.6f %.6f\n", ob.model_index,
                  (c.x - roi.x + c.width / 2.0) / roi.width, (c.y - roi.y + c.height / 2.0) / roi.height,
                  double(c.width) / roi.width, double(c.height) / roi.height);
    to += line;
  }
  return out;
}

bool is_valid_scene(const ExperimentSpec& spec, int scene) {
  return static_cast<double>(mix_seed(spec.seed ^ 0x5641u, static_cast<uint64_t>(scene)) >> 11) * 0x1.0p-53 <
         spec.dataset.valid_fraction;
}

json read_json(const fs::path& p) { return json::parse(read_file(p)); }

// Reads frame records of a scene in order; stops at the first missing one.
std::vector<json> scene_records(const Layout& L, int scene, int frames) {
  std::vector<json> out;
  for (int f = 0; f < frames; ++f) {
    std::error_code ec;
    if (!fs::exists(L.record(scene, f), ec)) break;
    out.push_back(read_json(L.record(scene, f)));
    if (out.back().value("last", false)) break;
  }
  return out;
}

bool scene_done(const std::vector<json>& recs, int frames) {
  return !recs.empty() && (static_cast<int>(recs.size()) == frames || recs.back().value("last", false));
}

// The frame's files, then its record (last: it marks the frame done).
json write_frame(const Layout& L, const DatasetOptions& o, const ExperimentSpec& spec, const EncodeParams& enc,
                 int scene, int frame, const scene::RenderedFrame& f, const std::vector<physics::ObjectState>& objs,
                 const SceneLook& look) {
  const Isometry3& T_world_cam = look.T_world_cam;
  const auto& cam = spec.sensor.camera;
  const auto& depth = f.sensor.frame.depth_mm;
  const fs::path sd = L.scene_dir(scene);
  json rec;
  rec["scene"] = scene;
  rec["frame"] = frame;
  const Isometry3 T_cam_world = T_world_cam.inverse();
  rec["scene_camera"] = {{"cam_K", {cam.fx, 0.0, cam.cx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 1.0}},
                         {"depth_scale", kDepthScale},
                         // BOP has no distortion field; binpick's images are raw (distorted),
                         // so it adds OpenCV's (k1, k2, p1, p2, k3). bop_toolkit ignores it.
                         {"cam_dist", {cam.k1, cam.k2, cam.p1, cam.p2, cam.k3}},
                         {"cam_R_w2c", flat(T_cam_world.linear())},
                         {"cam_t_w2c", vec(T_cam_world.translation())}};
  if (spec.randomize.any())  // what this scene drew (bop_toolkit ignores the key)
    rec["scene_camera"]["binpick_randomized"] = {{"camera_offset_mm", vec(look.camera_offset_mm)},
                                                 {"camera_rotation_deg", vec(look.camera_rotation_deg)},
                                                 {"object_albedo_scale", look.model_albedo_scale},
                                                 {"bin_albedo_scale", look.bin_albedo_scale},
                                                 {"noise_scale", look.noise_scale}};
  rec["scene_gt"] = json::array();
  rec["scene_gt_info"] = json::array();
  rec["binpick"] = json::array();
  std::vector<std::pair<fs::path, std::vector<unsigned char>>> files;
  std::vector<std::pair<fs::path, cv::Mat>> images;  // PNG-encoded in parallel below
  if (o.bop) {
    cv::Mat ir16;
    f.sensor.frame.ir.convertTo(ir16, CV_16U);  // saturating round, IR is already in [0, 65535]
    images.emplace_back(sd / "depth" / (id6(frame) + ".png"), bop_depth16(depth, kDepthScale));
    images.emplace_back(sd / "ir" / (id6(frame) + ".png"), ir16);
  }
  json coco_anns = json::array();
  for (size_t g = 0; g < f.gt.objects.size(); ++g) {
    const auto& ob = f.gt.objects[g];
    rec["scene_gt"].push_back({{"cam_R_m2c", flat(ob.T_cam_obj.linear())},
                               {"cam_t_m2c", vec(ob.T_cam_obj.translation())},
                               {"obj_id", ob.model_index + 1}});
    rec["scene_gt_info"].push_back({{"bbox_obj", rect(ob.bbox_obj)}, {"bbox_visib", rect(ob.bbox_visib)},
                                    {"px_count_all", ob.px_count_all}, {"px_count_valid", ob.px_count_valid},
                                    {"px_count_visib", ob.px_count_visib}, {"visib_fract", ob.visib_fract}});
    const bool in_bin = objs[g].in_bin;
    rec["binpick"].push_back({{"id", ob.id}, {"class", ob.class_name}, {"topmost", ob.topmost}, {"in_bin", in_bin},
                              {"px_occluded_by_objects", ob.px_occluded_by_objects}});
    if (o.bop) {
      const std::string name = id6(frame) + "_" + id6(static_cast<int>(g)) + ".png";
      images.emplace_back(sd / "mask" / name, ob.mask);
      images.emplace_back(sd / "mask_visib" / name, ob.mask_visib);
    }
    if (!labelled(spec, ob)) continue;
    const cv::Rect& b = ob.bbox_visib;
    coco_anns.push_back({{"category_id", ob.model_index + 1},
                         {"bbox", rect(b)},
                         {"area", ob.px_count_visib},
                         {"iscrowd", 0},
                         {"segmentation", {{"counts", rle_to_string(rle_counts(ob.mask_visib))},
                                           {"size", {cam.height, cam.width}}}},
                         {"binpick_id", ob.id}});
  }
  const std::string image = "images/" + frame_key(scene, frame) + ".png";
  // The working area this frame's pipeline would use (encode: follow_floor).
  const FloorShift floor = measure_floor_shift(depth, f.sensor.frame.ir, cam, floor_params_for(spec));
  if (floor.measured) {  // bop_toolkit ignores these
    rec["scene_camera"]["binpick_floor_shift_mm"] = floor.shift_mm;
    rec["scene_camera"]["binpick_floor_ir"] = floor.floor_ir;
  }
  const cv::Mat encoded = encode_frame(depth, f.sensor.frame.ir, shifted(enc, floor));
  if (o.coco) {
    images.emplace_back(L.root / image, encoded);
    rec["image"] = image;
  }
  if (o.darknet) {
    // The working area at native resolution, unfiltered, then at the depth
    // filter's levels just below the top of the pile.
    const cv::Rect roi = bin_roi(spec);
    rec["darknet_images"] = json::array();
    const auto add = [&](const std::string& key, const cv::Mat& img) {
      const std::string name = "images/" + key + ".png";
      images.emplace_back(L.root / "darknet" / name, img(roi).clone());
      const DarknetLabels text = darknet_labels(spec, f.gt, img, roi);
      files.emplace_back(L.root / "darknet" / "labels" / (key + ".txt"),
                         std::vector<unsigned char>(text.labels.begin(), text.labels.end()));
      if (spec.dataset.dont_care_band > 0)
        files.emplace_back(L.root / "darknet" / "ignore" / (key + ".txt"),
                           std::vector<unsigned char>(text.dont_care.begin(), text.dont_care.end()));
      rec["darknet_images"].push_back(name);
    };
    add(frame_key(scene, frame), encoded);
    // The top of the pile: the nearest valid depth on an object (the bin's
    // wall tops are nearer still, and the filter loop passes them first).
    double nearest = 1e12;
    for (int v = 0; v < depth.rows; ++v)
      for (int u = 0; u < depth.cols; ++u)
        if (f.gt.instance_ids.at<int>(v, u) >= 0 && encoded.at<cv::Vec3b>(v, u)[2] && depth.at<float>(v, u) > 0)
          nearest = std::min(nearest, double(depth.at<float>(v, u)));
    Rng rng(mix_seed(mix_seed(spec.seed ^ 0xF17u, static_cast<uint64_t>(scene)), static_cast<uint64_t>(frame)));
    for (int k = 0; k < spec.dataset.filter_variants && nearest < 1e12; ++k) {
      const double t_mm = nearest + 2 + 48 * rng.uniform();
      cv::Mat filtered = encoded.clone();
      depth_filter(filtered, depth, t_mm);
      add(frame_key(scene, frame) + "_t" + std::to_string(k + 1), filtered);
    }
  }
  rec["valid_split"] = is_valid_scene(spec, scene);
  rec["coco_annotations"] = coco_anns;
  const size_t first_image = files.size();
  files.resize(first_image + images.size());
  tbb::parallel_for(size_t(0), images.size(), [&](size_t i) {
    files[first_image + i] = {images[i].first, png(images[i].second)};
  });
  for (const auto& [path, bytes] : files) {
    std::error_code ec;
    fs::create_directories(path.parent_path(), ec);
    write_file_atomic(path, bytes, /*durable=*/false);
  }
  // One flush for the whole frame before its record (written durably by the
  // caller) marks it done: a frame survives even a power loss.
  sync_filesystem(L.root);
  return rec;
}

void write_json(const fs::path& p, const json& j) {
  std::error_code ec;
  fs::create_directories(p.parent_path(), ec);
  write_file_atomic(p, j.dump(1) + "\n");
}

// write_json, skipped when the file already holds these bytes (a resumed
// scene's files are checked, not rewritten: each write is an fsync).
void write_json_if_changed(const fs::path& p, const json& j) {
  const std::string bytes = j.dump(1) + "\n";
  std::error_code ec;
  if (fs::file_size(p, ec) == bytes.size() && !ec && read_file(p) == bytes) return;
  fs::create_directories(p.parent_path(), ec);
  write_file_atomic(p, bytes);
}

// scene_camera.json, scene_gt.json, scene_gt_info.json, scene_gt_binpick.json
// from the records. Called after each frame's record, and again for a done
// scene on --resume: a kill between the last record and these writes leaves
// them one frame behind.
void assemble_scene(const Layout& L, int scene, const std::vector<json>& recs) {
  json cam = json::object(), gt = json::object(), info = json::object(), bp = json::object();
  for (const auto& r : recs) {
    const std::string k = std::to_string(r["frame"].get<int>());
    cam[k] = r["scene_camera"];
    gt[k] = r["scene_gt"];
    info[k] = r["scene_gt_info"];
    bp[k] = r["binpick"];
  }
  const fs::path sd = L.scene_dir(scene);
  write_json_if_changed(sd / "scene_camera.json", cam);
  write_json_if_changed(sd / "scene_gt.json", gt);
  write_json_if_changed(sd / "scene_gt_info.json", info);
  write_json_if_changed(sd / "scene_gt_binpick.json", bp);
}

// BOP 2019's target list of every frame (bop_toolkit's
// scripts/enumerate_test_targets.py): per image, each object id with the
// number of its instances at least 10 % visible, in the order the image's
// ground truth first names them. Its images are train_pbr's (binpick's one
// split); the name is the one bop_toolkit and `binpick eval --targets` expect.
json bop19_targets(const Layout& L, const DatasetOptions& o) {
  constexpr double kMinVisibFract = 0.1;  // bop_toolkit's min_visib_fract
  json targets = json::array();
  for (int s = 0; s < o.scenes; ++s)
    for (const auto& r : scene_records(L, s, o.frames_per_scene)) {
      std::vector<std::pair<int, int>> counts;  // (obj_id, inst_count), first-named order
      for (size_t g = 0; g < r["scene_gt"].size(); ++g) {
        if (r["scene_gt_info"][g]["visib_fract"].get<double>() < kMinVisibFract) continue;
        const int obj_id = r["scene_gt"][g]["obj_id"].get<int>();
        auto it = std::find_if(counts.begin(), counts.end(), [&](const auto& c) { return c.first == obj_id; });
        if (it == counts.end()) counts.emplace_back(obj_id, 1);
        else ++it->second;
      }
      for (const auto& [obj_id, n] : counts)
        targets.push_back({{"im_id", r["frame"].get<int>()}, {"inst_count", n}, {"obj_id", obj_id}, {"scene_id", s}});
    }
  return targets;
}

void finalize(const Layout& L, const DatasetOptions& o, const ExperimentSpec& spec, const ExperimentModels& models) {
  const auto& cam = spec.sensor.camera;
  if (o.bop) {
    write_json(L.root / "camera.json", {{"cx", cam.cx}, {"cy", cam.cy}, {"depth_scale", kDepthScale},
                                       {"fx", cam.fx}, {"fy", cam.fy}, {"height", cam.height}, {"width", cam.width}});
    json info = json::object();
    for (size_t i = 0; i < models.models.size(); ++i) {
      const ObjectModel& m = models.models[i];
      const std::string name = "obj_" + id6(static_cast<int>(i) + 1) + ".ply";
      std::error_code ec;
      fs::create_directories(L.root / "models", ec);
      write_file_atomic(L.root / "models" / name, mesh_to_ply(m.mesh, "binpick model " + m.class_name + ", mm"));
      const auto box = mesh_bbox(m.mesh);
      json e = {{"diameter", m.diameter_mm}, {"min_x", box.min().x()}, {"min_y", box.min().y()}, {"min_z", box.min().z()},
                {"size_x", box.sizes().x()}, {"size_y", box.sizes().y()}, {"size_z", box.sizes().z()}};
      if (!m.symmetries.discrete.empty()) {
        e["symmetries_discrete"] = json::array();
        for (const auto& T : m.symmetries.discrete) {
          json t = json::array();
          for (int k = 0; k < 16; ++k) t.push_back(T(k / 4, k % 4));
          e["symmetries_discrete"].push_back(t);
        }
      }
      if (!m.symmetries.continuous.empty()) {
        e["symmetries_continuous"] = json::array();
        for (const auto& c : m.symmetries.continuous)
          e["symmetries_continuous"].push_back({{"axis", vec(c.axis)}, {"offset", vec(c.offset_mm)}});
      }
      info[std::to_string(i + 1)] = e;
    }
    write_json(L.root / "models" / "models_info.json", info);
    write_json(L.root / "test_targets_bop19.json", bop19_targets(L, o));
  }
  json coco = {{"info", {{"description", "binpick synthetic bin-picking set"}, {"version", "1"}}},
               {"images", json::array()}, {"annotations", json::array()}, {"categories", json::array()}};
  for (size_t i = 0; i < models.models.size(); ++i)
    coco["categories"].push_back({{"id", i + 1}, {"name", models.models[i].class_name}, {"supercategory", "part"}});
  std::string train, valid;
  int ann_id = 1;
  for (int s = 0; s < o.scenes; ++s)
    for (const auto& r : scene_records(L, s, o.frames_per_scene)) {
      if (o.coco) {
        const int image_id = s * 10000 + r["frame"].get<int>();
        coco["images"].push_back({{"id", image_id}, {"file_name", r["image"]}, {"width", cam.width},
                                  {"height", cam.height}, {"scene_id", s}, {"im_id", r["frame"]}});
        for (auto a : r["coco_annotations"]) {
          a["id"] = ann_id++;
          a["image_id"] = image_id;
          coco["annotations"].push_back(a);
        }
      }
      if (o.darknet)
        for (const auto& im : r["darknet_images"]) (r["valid_split"].get<bool>() ? valid : train) += im.get<std::string>() + "\n";
    }
  if (o.coco) write_json(L.root / "coco" / (std::string("instances_") + kSplit + ".json"), coco);
  if (o.darknet) {
    const fs::path dk = L.root / "darknet";
    std::string names;
    for (const auto& m : models.models) names += m.class_name + "\n";
    const cv::Rect roi = bin_roi(spec);
    write_file_atomic(dk / "train.txt", train);
    write_file_atomic(dk / "valid.txt", valid);
    write_file_atomic(dk / "obj.names", names);
    write_file_atomic(dk / "roi.txt", std::to_string(roi.x) + " " + std::to_string(roi.y) + " " +
                                          std::to_string(roi.width) + " " + std::to_string(roi.height) + "\n");
    write_file_atomic(dk / "obj.data", "classes = " + std::to_string(models.models.size()) +
                                           "\ntrain = train.txt\nvalid = valid.txt\nnames = obj.names\nbackup = backup\n");
  }
}

class Progress {
 public:
  Progress(int total, bool on) : total_(total), on_(on), tty_(::isatty(2)), t0_(std::chrono::steady_clock::now()) {}
  void tick(int done) {
    if (!on_ || total_ == 0 || done == last_) return;
    last_ = done;
    const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
    const double rate = el > 0 ? done / el : 0;
    const double eta = rate > 0 ? (total_ - done) / rate : 0;
    const int width = 30, filled = width * done / total_;
    if (!tty_ && done != total_ && done % std::max(1, total_ / 10) != 0) return;
    std::fprintf(stderr, "%s[%s%s] %d/%d frames  %.1f frames/s  ETA %.0f s%s", tty_ ? "\r" : "",
                 std::string(filled, '#').c_str(), std::string(width - filled, ' ').c_str(), done, total_, rate, eta,
                 tty_ && done != total_ ? "" : "\n");
    std::fflush(stderr);
  }

 private:
  int total_, last_ = -1;
  bool on_, tty_;
  std::chrono::steady_clock::time_point t0_;
};

}  // namespace

void parse_formats(const std::string& list, DatasetOptions& o) {
  o.bop = o.coco = o.darknet = false;
  std::stringstream ss(list);
  std::string f;
  while (std::getline(ss, f, ',')) {
    if (f == "bop") o.bop = true;
    else if (f == "coco") o.coco = true;
    else if (f == "darknet" || f == "yolo") o.darknet = true;
    else throw make_error("--format " + list, "unknown format '" + f + "'", "Use a comma list of bop, coco, darknet");
  }
  if (!o.bop && !o.coco && !o.darknet) throw make_error("--format", "no format given", "Use e.g. --format bop,darknet");
}

void parse_shard(const std::string& text, int& index, int& count) {
  int i = -1, n = -1;
  char extra;
  if (std::sscanf(text.c_str(), "%d/%d%c", &i, &n, &extra) != 2 || n < 1 || i < 0 || i >= n)
    throw make_error("--shard " + text, "expected i/N with 0 <= i < N", "E.g. --shard 0/4 for the first of 4 shards");
  index = i;
  count = n;
}

void parse_shard(const std::string& text, DatasetOptions& o) { parse_shard(text, o.shard_index, o.shard_count); }

cv::Rect bin_roi(const ExperimentSpec& spec) {
  const Isometry3 T_cam_world = experiment_T_world_cam(spec).inverse();
  const auto& cam = spec.sensor.camera;
  const double X = spec.bin.inner_x_mm / 2, Y = spec.bin.inner_y_mm / 2;
  double u0 = 1e9, v0 = 1e9, u1 = -1e9, v1 = -1e9;
  for (int k = 0; k < 8; ++k) {
    const Eigen::Vector3d p = T_cam_world * Eigen::Vector3d(k & 1 ? X : -X, k & 2 ? Y : -Y, k & 4 ? spec.bin.wall_height_mm : 0);
    const Eigen::Vector2d uv = cam.project(p);
    u0 = std::min(u0, uv.x()), v0 = std::min(v0, uv.y()), u1 = std::max(u1, uv.x()), v1 = std::max(v1, uv.y());
  }
  constexpr int kMargin = 4;
  const cv::Rect r(int(std::floor(u0)) - kMargin, int(std::floor(v0)) - kMargin, int(std::ceil(u1 - u0)) + 2 * kMargin + 1,
                   int(std::ceil(v1 - v0)) + 2 * kMargin + 1);
  return r & cv::Rect(0, 0, cam.width, cam.height);
}

double silhouette_sigma_for(const ExperimentSpec& spec) {
  return RegisterParams{}.silhouette_sigma_mm * spec.sensor.lateral_noise.factor();
}

EncodeParams encode_params_for(const ExperimentSpec& spec) {
  EncodeParams e = spec.encode;
  if (!spec.encode_depth_range_auto) return e;
  const Isometry3 T_cam_world = experiment_T_world_cam(spec).inverse();
  const double X = spec.bin.inner_x_mm / 2, Y = spec.bin.inner_y_mm / 2, t = spec.bin.wall_thickness_mm;
  double lo = 1e12, hi = 0;
  for (int k = 0; k < 4; ++k) {
    const double sx = k & 1 ? 1 : -1, sy = k & 2 ? 1 : -1;
    lo = std::min(lo, (T_cam_world * Eigen::Vector3d(sx * (X + t), sy * (Y + t), spec.bin.wall_height_mm)).z());
    hi = std::max(hi, (T_cam_world * Eigen::Vector3d(sx * X, sy * Y, 0)).z());
  }
  e.depth_min_mm = std::max(0.0, lo - 10);
  e.depth_max_mm = hi + 10;
  return e;
}

FloorParams floor_params_for(const ExperimentSpec& spec) {
  FloorParams f;
  f.follow = spec.encode_follow_floor;
  f.ir_over_floor = spec.encode_ir_over_floor;
  f.T_cam_bin = experiment_T_world_cam(spec).inverse();  // the world is the bin's frame: floor top at z = 0
  f.half_x_mm = spec.bin.inner_x_mm / 2;
  f.half_y_mm = spec.bin.inner_y_mm / 2;
  return f;
}

DatasetReport run_dataset(const DatasetOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  if (o.scenes < 1) throw make_error("--scenes", "must be >= 1", "");
  if (o.frames_per_scene < 1) throw make_error("--frames-per-scene", "must be >= 1", "");
  if (o.jobs < 0) throw make_error("--jobs " + std::to_string(o.jobs), "must be >= 0", "Use 0 for one per core");
  const ExperimentSpec spec = load_experiment(o.config, o.sensor);
  const ExperimentModels models = load_models(spec);
  const EncodeParams enc = encode_params_for(spec);
  const Isometry3 T_world_cam = experiment_T_world_cam(spec);
  scene::check_camera_sees_bin(spec.sensor.camera, T_world_cam, spec.bin);  // before any output exists
  check_looks_see_bin(spec, models.models.size(), o.scenes);
  const Layout L{o.out};
  json manifest = {{"format", "binpick.dataset/1"},
                   {"scenes", o.scenes},
                   {"frames_per_scene", o.frames_per_scene},
                   {"formats", {{"bop", o.bop}, {"coco", o.coco}, {"darknet", o.darknet}}},
                   {"config", json::parse(experiment_to_json(spec))},
                   {"encode", {{"depth_min_mm", enc.depth_min_mm}, {"depth_max_mm", enc.depth_max_mm},
                               {"ir_max", enc.ir_max}, {"ir_threshold", enc.ir_threshold}}}};
  if (o.still) manifest["still"] = true;  // absent for pick sequences: their manifests are unchanged
  std::error_code ec;
  const bool exists = fs::exists(o.out, ec);
  if (exists && !fs::is_directory(o.out, ec))
    throw make_error(o.out.string(), "output path exists and is not a folder", "Choose another --out");
  bool has_manifest = fs::exists(L.manifest(), ec);
  // Hidden temporary files are interrupted atomic writes, or, when shards
  // share the folder, another shard's writes in flight. Only an unsharded
  // run (a plain run, --resume, a cluster job's finish) removes them: a
  // shard removing them would break the rename of a shard still running.
  const bool may_remove_temps = o.shard_count == 1;
  const auto interrupted_temp = [](const fs::directory_entry& e) {
    std::error_code ec2;
    return e.is_regular_file(ec2) && is_atomic_temp_name(e.path().filename().string());
  };
  if (exists && !has_manifest && fs::is_directory(o.out, ec)) {
    // A folder with nothing but temporary files holds no dataset yet (a run
    // killed while writing its manifest, or shards starting together): start afresh.
    bool only_temp = true;
    std::vector<fs::path> temps;
    for (auto it = fs::recursive_directory_iterator(o.out, ec); it != fs::recursive_directory_iterator(); ++it) {
      if (it->is_directory(ec)) continue;
      if (!interrupted_temp(*it)) {
        only_temp = false;  // no need to look further (an --out pointed at a large folder)
        break;
      }
      temps.push_back(it->path());
    }
    if (only_temp && may_remove_temps) {
      for (const fs::path& p : temps) fs::remove(p, ec);
      fs::remove(L.manifest().parent_path(), ec);  // its folder, if empty now
    }
    // Another shard may have put its manifest in place since the first look.
    if (!only_temp) has_manifest = fs::exists(L.manifest(), ec);
    if (!only_temp && !has_manifest)
      throw make_error(o.out.string(), "folder is not empty and holds no binpick dataset",
                       "Choose an empty or new --out");
  }
  if (has_manifest) {
    if (read_json(L.manifest()) != manifest)
      throw make_error(L.manifest().string(), "this folder holds a dataset made with other options or config",
                       "Rerun with the same options, or choose a new --out");
    if (!o.resume && o.shard_count == 1)
      throw make_error(o.out.string(), "folder already holds this dataset", "Add --resume to continue it");
  }
  // Shards of one job share the folder; an unsharded run, which removes
  // temporary files, has it to itself, so it cannot take a running shard's
  // writes in flight for a killed run's. Taken before anything is removed
  // or written, and held until the run ends.
  FileLock lock;
  bool locked = false;
  const auto take_lock = [&] {
    locked = true;
    if (lock.try_lock(L.lock(), may_remove_temps ? FileLock::Mode::exclusive : FileLock::Mode::shared)) return;
    if (may_remove_temps)
      throw make_error(o.out.string(), "another binpick dataset run is writing into this folder (a shard, or a run like this one)",
                       "Wait until it has finished, then rerun: an unsharded run removes what runs in flight are writing");
    throw make_error(o.out.string(),
                     "an unsharded run (a plain run, --resume or a cluster job's finish) is writing into this folder",
                     "Wait until it has finished: it writes this shard's scenes as well");
  };
  if (has_manifest) take_lock();
  if (has_manifest && may_remove_temps) {
    // A killed run may leave temporary files of interrupted atomic writes.
    std::vector<fs::path> stale;
    for (auto it = fs::recursive_directory_iterator(o.out, ec); it != fs::recursive_directory_iterator(); ++it)
      if (interrupted_temp(*it)) stale.push_back(it->path());
    for (const fs::path& p : stale) fs::remove(p, ec);
  }
  if (!has_manifest) {
    // Exclusive: of two runs that start together, one puts its manifest in
    // place and the other compares with it. Shards of one job agree; a job
    // with other options stops here, before it writes a frame. An unsharded
    // run starting at the same moment may take this run's temporary file for
    // a killed run's and remove it, with its folder: then try again.
    bool placed = false;
    for (int attempt = 1;; ++attempt) {
      const auto created = create_directories_tracked(L.manifest().parent_path());
      try {
        placed = write_file_exclusive(L.manifest(), manifest.dump(1) + "\n");
        break;
      } catch (const Error&) {
        remove_created_directories(created);
        if (attempt == 3) throw;
      }
    }
    if (!placed && read_json(L.manifest()) != manifest)
      throw make_error(L.manifest().string(),
                       "another run with other options or config started in this folder at the same time",
                       "Give each dataset its own --out");
  }
  if (!locked) take_lock();  // a new folder: before its first frame

  DatasetReport rep;
  std::vector<int> mine;
  for (int s = o.shard_index; s < o.scenes; s += o.shard_count) mine.push_back(s);
  rep.scenes_in_shard = static_cast<int>(mine.size());
  const sensor::ToFSensor sensor(spec.sensor);  // one per run: its ray table is costly
  Progress bar(static_cast<int>(mine.size()) * o.frames_per_scene, o.progress);
  std::mutex mu;  // rep and the progress bar, shared by the scenes in flight
  int done_frames = 0;
  const auto tick = [&](int frames) {
    const std::lock_guard<std::mutex> hold(mu);
    done_frames += frames;
    bar.tick(done_frames);
  };
  // One scene, from its own seed: what it writes does not depend on which
  // other scenes run beside it, or in what order.
  const auto run_scene = [&](int s) {
    DatasetReport t;  // this scene's share of rep
    std::vector<json> recs = scene_records(L, s, o.frames_per_scene);
    if (scene_done(recs, o.frames_per_scene)) {
      t.frames_skipped += static_cast<int>(recs.size());
      if (o.bop) assemble_scene(L, s, recs);
      const std::lock_guard<std::mutex> hold(mu);
      rep.frames_skipped += t.frames_skipped;
      done_frames += o.frames_per_scene;
      bar.tick(done_frames);
      return;
    }
    const uint64_t scene_seed = mix_seed(spec.seed, static_cast<uint64_t>(s));
    auto clock = std::chrono::steady_clock::now();
    auto lap = [&clock] {
      const auto now = std::chrono::steady_clock::now();
      const double d = std::chrono::duration<double>(now - clock).count();
      clock = now;
      return d;
    };
    physics::Pile pile(spec.bin, spec.physics, models.models);
    pile.drop(models.drop_order, scene_seed);
    t.physics_s += lap();
    const SceneLook look = scene_look(spec, models.models.size(), scene_seed);
    LookedWorld looked(pile, sensor, look);
    scene::SimWorld& world = looked.world();
    int ticked = 0;
    for (int f = 0; f < o.frames_per_scene; ++f) {
      json rec;
      if (f < static_cast<int>(recs.size())) {
        rec = recs[f];  // done before: replay the pick only
        ++t.frames_skipped;
      } else {
        const scene::RenderedFrame fr = world.render(mix_seed(scene_seed, static_cast<uint64_t>(f) + 1));
        t.render_s += lap();
        rec = write_frame(L, o, spec, enc, s, f, fr, pile.objects(), look);
        // The pick for the next frame: a random topmost object in the bin
        // (none for a still pile).
        int next = -1;
        if (!o.still) {
          std::vector<int> pickable;
          for (const auto& b : rec["binpick"])
            if (b["topmost"].get<bool>() && b["in_bin"].get<bool>()) pickable.push_back(b["id"].get<int>());
          if (pickable.empty())
            for (const auto& b : rec["binpick"])
              if (b["in_bin"].get<bool>()) pickable.push_back(b["id"].get<int>());
          Rng pick_rng(mix_seed(scene_seed, 100000 + static_cast<uint64_t>(f)));
          if (!pickable.empty()) next = pickable[static_cast<size_t>(pick_rng.uniform() * pickable.size())];
        }
        rec["next_pick"] = next;
        rec["last"] = f + 1 == o.frames_per_scene || (!o.still && (next < 0 || pile.objects().size() <= 1));
        write_json(L.record(s, f), rec);
        recs.push_back(rec);
        ++t.frames_written;
        if (o.bop) assemble_scene(L, s, recs);
        t.write_s += lap();
      }
      tick(1);
      ++ticked;
      if (rec["last"].get<bool>()) break;
      if (o.still) continue;
      lap();
      pile.remove(rec["next_pick"].get<int>());
      t.physics_s += lap();
    }
    const std::lock_guard<std::mutex> hold(mu);
    rep.frames_written += t.frames_written;
    rep.frames_skipped += t.frames_skipped;
    rep.physics_s += t.physics_s;
    rep.render_s += t.render_s;
    rep.write_s += t.write_s;
    done_frames += o.frames_per_scene - ticked;  // a scene may end early (empty pile)
    bar.tick(done_frames);
  };
  // Scenes side by side, one per job: a pile settles on one core (Bullet's
  // world is single-threaded, for byte-identical piles), and settling is
  // most of a scene's time. Each scene has its own Bullet world and Embree
  // scene; what Bullet shares between worlds is statistics counters only
  // (gNumManifold and the like, which no step reads), and Debian's Bullet
  // is built without its profiler (btEnterProfileZoneDefault is empty).
  // Each scene is isolated, so that a thread waiting inside one scene's
  // parallel render takes no other scene's work.
  rep.jobs = std::clamp(o.jobs > 0 ? o.jobs : tbb::this_task_arena::max_concurrency(), 1,
                        std::max(1, static_cast<int>(mine.size())));
  if (rep.jobs == 1) {
    for (const int s : mine) run_scene(s);
  } else {
    tbb::task_arena arena(rep.jobs);
    arena.execute([&] {
      tbb::parallel_for(
          size_t(0), mine.size(), [&](size_t i) { tbb::this_task_arena::isolate([&] { run_scene(mine[i]); }); },
          tbb::simple_partitioner());
    });
  }
  bool all_done = true;
  for (int s = 0; s < o.scenes && all_done; ++s) all_done = scene_done(scene_records(L, s, o.frames_per_scene), o.frames_per_scene);
  if (all_done) {
    finalize(L, o, spec, models);
    rep.finalized = true;
  }
  rep.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return rep;
}

}  // namespace binpick
