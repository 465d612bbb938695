#include "bench/config/experiment.hpp"

#include <nlohmann/json.hpp>

#include "bench/config/sensor_profile.hpp"
#include "pipeline/config/yaml_reader.hpp"
#include "pipeline/types/error.hpp"

namespace binpick {
namespace {

// Sizes up to 10 m, as the mesh loader's "absurdly large" check: past that
// a value is not millimetres, and far past it the geometry overflows.
const NumberRange kBinSizeMm = {0, 10000, true};

// A sensor profile that is not there is named as one, with what named it
// (the config's key or --sensor). It said "config file not found" before,
// which sent users to the experiment config, the file that was there.
sensor::ToFParams load_named_sensor(const std::filesystem::path& file, const std::string& named_by) {
  std::error_code ec;
  const auto status = std::filesystem::status(file, ec);
  if (status.type() == std::filesystem::file_type::not_found)
    throw make_error(named_by, "sensor profile " + file.string() + " not found",
                     "Pass a sensor profile YAML, e.g. assets/sensors/kinect_v2.yaml (the default Kinect v2) or "
                     "assets/sensors/kinect_v2_bilateral.yaml");
  return load_sensor_profile(file);
}

ExperimentSpec from_yaml(YamlMap y, const std::filesystem::path& file) {
  ExperimentSpec s;
  s.config_file = file;
  s.name = y.string("name", file.stem().string());
  s.seed = static_cast<uint64_t>(y.integer("seed", 1, 0));

  YamlMap b = y.map("bin");
  const physics::BinSpec db;
  const auto inner = b.numbers("inner_size_mm", std::vector<double>{db.inner_x_mm, db.inner_y_mm}, 2,
                               kBinSizeMm);
  s.bin.inner_x_mm = inner[0];
  s.bin.inner_y_mm = inner[1];
  s.bin.wall_height_mm = b.number("wall_height_mm", db.wall_height_mm, kBinSizeMm);
  s.bin.wall_thickness_mm = b.number("wall_thickness_mm", db.wall_thickness_mm, kBinSizeMm);
  s.bin.floor_thickness_mm = b.number("floor_thickness_mm", db.floor_thickness_mm, kBinSizeMm);
  s.bin.friction = b.number("friction", db.friction, NumberRange::closed(0, 10));
  s.bin.restitution = b.number("restitution", db.restitution, NumberRange::closed(0, 1));
  s.bin_ir_albedo = b.number("ir_albedo", s.bin_ir_albedo, NumberRange::closed(0, 1));

  YamlMap p = y.map("physics");
  const physics::PhysicsParams dp;
  s.physics.substep_hz = p.number("substep_hz", dp.substep_hz, NumberRange::closed(60, 10000));
  s.physics.solver_iterations = static_cast<int>(p.integer("solver_iterations", dp.solver_iterations, 1, 1000));
  s.physics.collision_margin_mm = p.number("collision_margin_mm", dp.collision_margin_mm, {0.01, 5.0});
  s.physics.wave_size = static_cast<int>(p.integer("wave_size", dp.wave_size, 1, 1000));
  s.physics.spawn_gap_mm = p.number("spawn_gap_mm", dp.spawn_gap_mm, NumberRange::closed(0, 1000));
  // Simulated time is stepped at substep_hz: bounded so that a typo cannot
  // ask for years of it.
  s.physics.wave_interval_s = p.number("wave_interval_s", dp.wave_interval_s, {0, 60, true});
  s.physics.rest_linear_mm_s = p.number("rest_linear_mm_s", dp.rest_linear_mm_s, NumberRange::positive());
  s.physics.rest_angular_deg_s = p.number("rest_angular_deg_s", dp.rest_angular_deg_s, NumberRange::positive());
  s.physics.rest_hold_s = p.number("rest_hold_s", dp.rest_hold_s, {0, 60, true});
  s.physics.max_settle_s = p.number("max_settle_s", dp.max_settle_s, {0, 3600, true});
  s.physics.linear_damping = p.number("linear_damping", dp.linear_damping, NumberRange::closed(0, 1));
  s.physics.angular_damping = p.number("angular_damping", dp.angular_damping, NumberRange::closed(0, 1));
  s.physics.ccd = p.boolean("ccd", dp.ccd);

  int total = 0;
  for (YamlMap o : y.list_of_maps("objects", true)) {
    ObjectRequest r;
    r.model_ref = o.string("model", std::nullopt);
    r.model_dir = (file.parent_path() / r.model_ref).lexically_normal();
    r.count = static_cast<int>(o.integer("count", std::nullopt, 0, 10000));
    total += r.count;
    s.objects.push_back(r);
  }
  if (y.has("sensor")) {
    s.sensor_file = (file.parent_path() / y.string("sensor", std::nullopt)).lexically_normal();
    s.sensor = load_named_sensor(s.sensor_file, y.where("sensor"));
  } else {
    y.string("sensor", "");
  }
  YamlMap cam = y.map("camera");
  if (cam.has("position_mm") || cam.has("look_at_mm")) {
    const auto pos = cam.numbers("position_mm", std::nullopt, 3);
    const auto at = cam.numbers("look_at_mm", std::vector<double>{0, 0, 0}, 3);
    s.camera_position_mm = Eigen::Vector3d(pos[0], pos[1], pos[2]);
    s.camera_look_at_mm = Eigen::Vector3d(at[0], at[1], at[2]);
    if ((*s.camera_position_mm - *s.camera_look_at_mm).norm() < 1)
      throw make_error(cam.where("look_at_mm"), "camera position and look-at point coincide", "Separate them");
  }
  YamlMap enc = y.map("encode");
  s.encode_depth_range_auto = !(enc.has("depth_min_mm") || enc.has("depth_max_mm"));
  s.encode.depth_min_mm = enc.number("depth_min_mm", s.encode.depth_min_mm, NumberRange::non_negative());
  s.encode.depth_max_mm = enc.number("depth_max_mm", s.encode.depth_max_mm, NumberRange::positive());
  if (!s.encode_depth_range_auto && !(s.encode.depth_max_mm > s.encode.depth_min_mm))
    throw make_error(enc.where("depth_max_mm"), "must be greater than depth_min_mm", "Fix the working area");
  s.encode.ir_max = enc.number("ir_max", s.encode.ir_max, NumberRange::positive());
  s.encode.ir_threshold = enc.number("ir_threshold", s.encode.ir_threshold, NumberRange::non_negative());
  s.encode_follow_floor = enc.boolean("follow_floor", false);
  s.encode_ir_over_floor = enc.number("ir_over_floor", 0, NumberRange::closed(0, 10));
  if (s.encode_ir_over_floor > 0 && !s.encode_follow_floor)
    throw make_error(enc.where("ir_over_floor"), "reads the floor's IR, which only follow_floor finds",
                     "Add follow_floor: true to the encode section, or remove ir_over_floor");
  YamlMap ds = y.map("dataset");
  const std::string labels = ds.string("labels", "visible");
  if (labels == "visible") s.dataset.labels = DatasetSpec::Labels::Visible;
  else if (labels == "topmost") s.dataset.labels = DatasetSpec::Labels::Topmost;
  else throw make_error(ds.where("labels"), "unknown value '" + labels + "'", "Use visible or topmost");
  s.dataset.min_visib_fract = ds.number("min_visib_fract", s.dataset.min_visib_fract, NumberRange::closed(0, 1));
  s.dataset.valid_fraction = ds.number("valid_fraction", s.dataset.valid_fraction, NumberRange::closed(0, 1));
  s.dataset.dont_care_band = ds.number("dont_care_band", s.dataset.dont_care_band, NumberRange::closed(0, 0.5));
  s.dataset.filter_variants = static_cast<int>(ds.integer("filter_variants", s.dataset.filter_variants, 0, 16));
  YamlMap rz = y.map("randomize");
  RandomizeSpec& r = s.randomize;
  const auto offset = rz.numbers("camera_offset_mm", std::vector<double>{0, 0, 0}, 3, NumberRange::closed(0, 1000));
  r.camera_offset_mm = Eigen::Vector3d(offset[0], offset[1], offset[2]);
  r.camera_tilt_deg = rz.number("camera_tilt_deg", 0, NumberRange::closed(0, 30));
  r.camera_roll_deg = rz.number("camera_roll_deg", 0, NumberRange::closed(0, 180));
  r.object_albedo_frac = rz.number("object_albedo_frac", 0, NumberRange::closed(0, 0.9));
  r.bin_albedo_frac = rz.number("bin_albedo_frac", 0, NumberRange::closed(0, 0.9));
  const auto noise = rz.numbers("noise_scale", std::vector<double>{1, 1}, 2, NumberRange::closed(0, 20));
  r.noise_scale_min = noise[0], r.noise_scale_max = noise[1];
  if (noise[0] > noise[1])
    throw make_error(rz.where("noise_scale"), "the first value (the least scale) is above the second",
                     "Give [least, most], e.g. [0.5, 2]");
  YamlMap pl = y.map("pipeline");
  s.pipeline.relook = pl.boolean("relook", s.pipeline.relook);
  s.pipeline.plane_delta_mm = pl.number("plane_delta_mm", s.pipeline.plane_delta_mm, NumberRange::closed(0.1, 100));
  s.pipeline.plane_delta_height_frac =
      pl.number("plane_delta_height_frac", s.pipeline.plane_delta_height_frac, NumberRange::closed(0, 1));
  s.pipeline.pose_face_down = pl.boolean("pose_face_down", s.pipeline.pose_face_down);
  s.pipeline.coarse_shift_mm = pl.number("coarse_shift_mm", s.pipeline.coarse_shift_mm, NumberRange::closed(0, 50));
  YamlMap bn = y.map("bench");
  s.bench.tests = static_cast<int>(bn.integer("tests", s.bench.tests, 1, 1000));
  s.bench.detector = bn.string("detector", s.bench.detector);
  if (s.bench.detector.rfind("yolo:", 0) == 0) {
    const std::filesystem::path d = s.bench.detector.substr(5);
    if (d.empty())
      throw make_error(bn.where("detector"), "'yolo:' names no model folder",
                       "Use yolo:MODEL_DIR (relative to this file), geometric or oracle");
    s.bench.detector = "yolo:" + (d.is_absolute() ? d : (file.parent_path() / d).lexically_normal()).string();
  } else if (s.bench.detector != "geometric" && s.bench.detector != "oracle") {
    throw make_error(bn.where("detector"), "unknown detector '" + s.bench.detector + "'",
                     "Use yolo:MODEL_DIR (relative to this file), geometric or oracle");
  }
  s.bench.mask_iou_min = bn.number("mask_iou_min", s.bench.mask_iou_min, NumberRange::closed(0, 1));
  s.bench.mssd_max_frac = bn.number("mssd_max_frac", s.bench.mssd_max_frac, NumberRange::positive());
  s.bench.max_picks = static_cast<int>(bn.integer("max_picks", s.bench.max_picks, 0, 100000));
  s.bench.capture_frames = static_cast<int>(bn.integer("capture_frames", s.bench.capture_frames, 1, 100));
  s.bench.skip_failed_spots = bn.boolean("skip_failed_spots", s.bench.skip_failed_spots);
  if (total == 0)
    throw make_error(y.where("objects"), "the experiment has zero objects",
                     "Give at least one entry with count >= 1");
  y.finish();
  return s;
}

}  // namespace

ExperimentSpec load_experiment(const std::filesystem::path& file) {
  return from_yaml(YamlMap::load_file(file), file);
}

ExperimentSpec load_experiment(const std::filesystem::path& file, const std::filesystem::path& sensor) {
  ExperimentSpec s = load_experiment(file);
  if (!sensor.empty()) s.sensor_file = sensor, s.sensor = load_named_sensor(sensor, "--sensor");
  return s;
}

ExperimentSpec parse_experiment(const std::string& yaml_text, const std::filesystem::path& file) {
  return from_yaml(YamlMap::load_string(yaml_text, file.string()), file);
}

std::string experiment_to_json(const ExperimentSpec& s) {
  nlohmann::ordered_json j;
  j["name"] = s.name;
  j["seed"] = s.seed;
  j["bin"] = {{"inner_size_mm", {s.bin.inner_x_mm, s.bin.inner_y_mm}},
              {"wall_height_mm", s.bin.wall_height_mm},
              {"wall_thickness_mm", s.bin.wall_thickness_mm},
              {"floor_thickness_mm", s.bin.floor_thickness_mm},
              {"friction", s.bin.friction},
              {"restitution", s.bin.restitution}};
  const auto& p = s.physics;
  j["physics"] = {{"substep_hz", p.substep_hz},
                  {"solver_iterations", p.solver_iterations},
                  {"collision_margin_mm", p.collision_margin_mm},
                  {"wave_size", p.wave_size},
                  {"spawn_gap_mm", p.spawn_gap_mm},
                  {"wave_interval_s", p.wave_interval_s},
                  {"rest_linear_mm_s", p.rest_linear_mm_s},
                  {"rest_angular_deg_s", p.rest_angular_deg_s},
                  {"rest_hold_s", p.rest_hold_s},
                  {"max_settle_s", p.max_settle_s},
                  {"linear_damping", p.linear_damping},
                  {"angular_damping", p.angular_damping},
                  {"ccd", p.ccd}};
  j["bin"]["ir_albedo"] = s.bin_ir_albedo;
  j["sensor_file"] = s.sensor_file.string();
  j["sensor"] = nlohmann::ordered_json::parse(sensor_profile_to_json(s.sensor));
  if (s.camera_position_mm)
    j["camera"] = {{"position_mm", {s.camera_position_mm->x(), s.camera_position_mm->y(), s.camera_position_mm->z()}},
                   {"look_at_mm", {s.camera_look_at_mm->x(), s.camera_look_at_mm->y(), s.camera_look_at_mm->z()}}};
  j["encode"] = {{"depth_min_mm", s.encode.depth_min_mm}, {"depth_max_mm", s.encode.depth_max_mm},
                 {"depth_range", s.encode_depth_range_auto ? "auto" : "config"},
                 {"ir_max", s.encode.ir_max}, {"ir_threshold", s.encode.ir_threshold}};
  if (s.encode_follow_floor) j["encode"]["follow_floor"] = true;  // only when set: other configs resolve as before
  if (s.encode_ir_over_floor > 0) j["encode"]["ir_over_floor"] = s.encode_ir_over_floor;
  j["dataset"] = {{"labels", s.dataset.labels == DatasetSpec::Labels::Visible ? "visible" : "topmost"},
                  {"min_visib_fract", s.dataset.min_visib_fract}, {"valid_fraction", s.dataset.valid_fraction},
                  {"dont_care_band", s.dataset.dont_care_band},
                  {"filter_variants", s.dataset.filter_variants}};
  // Only when set, so that the resolved config (and a dataset's manifest)
  // of every config without it stays what it was.
  if (const RandomizeSpec& r = s.randomize; r.any())
    j["randomize"] = {
        {"camera_offset_mm", {r.camera_offset_mm.x(), r.camera_offset_mm.y(), r.camera_offset_mm.z()}},
        {"camera_tilt_deg", r.camera_tilt_deg},
        {"camera_roll_deg", r.camera_roll_deg},
        {"object_albedo_frac", r.object_albedo_frac},
        {"bin_albedo_frac", r.bin_albedo_frac},
        {"noise_scale", {r.noise_scale_min, r.noise_scale_max}}};
  j["pipeline"] = {{"relook", s.pipeline.relook}, {"plane_delta_mm", s.pipeline.plane_delta_mm},
                   {"plane_delta_height_frac", s.pipeline.plane_delta_height_frac},
                   {"pose_face_down", s.pipeline.pose_face_down},
                   {"coarse_shift_mm", s.pipeline.coarse_shift_mm}};
  j["bench"] = {{"tests", s.bench.tests}, {"detector", s.bench.detector}, {"mask_iou_min", s.bench.mask_iou_min},
                {"mssd_max_frac", s.bench.mssd_max_frac}, {"max_picks", s.bench.max_picks},
                {"capture_frames", s.bench.capture_frames}};
  if (s.bench.skip_failed_spots) j["bench"]["skip_failed_spots"] = true;  // only when set: older configs resolve as before
  j["objects"] = nlohmann::ordered_json::array();
  for (const auto& o : s.objects) j["objects"].push_back({{"model", o.model_ref}, {"count", o.count}});
  return j.dump();
}

}  // namespace binpick
