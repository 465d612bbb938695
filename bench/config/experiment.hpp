#pragma once
// Experiment configs (assets/experiments/*.yaml) -> ExperimentSpec. A
// description first, the built world later (pbrt's SceneEntity -> Create).
// Model paths are relative to the config file.
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <optional>

#include "pipeline/encode/encode.hpp"
#include "pipeline/model/object_model.hpp"
#include "sim/physics/pile.hpp"
#include "sim/sensor/tof_sensor.hpp"

namespace binpick {

struct ObjectRequest {
  std::filesystem::path model_dir;  // resolved path of NAME/ (object.yaml + mesh)
  std::string model_ref;            // as written in the config
  int count = 0;
};

// A simulated cell that is not quite its config (`randomize:`): each scene
// (a dataset's scene, a bench pile, a run's scene) draws, from its own
// seed, a camera moved and turned about its own axes, scaled albedos and
// a scaled sensor noise. What the pipeline derives from the config (the
// detector's crop, the encoder's depth range) stays the config's, as it
// does in a cell whose camera is not where its config says: domain
// randomization for training sets, a robustness test for the pick loop.
// All zero (the default): every scene is the config's exactly.
struct RandomizeSpec {
  Eigen::Vector3d camera_offset_mm = Eigen::Vector3d::Zero();  // U(-a, a) per world axis
  double camera_tilt_deg = 0;   // U(-a, a) about the camera's x and y axes, each
  double camera_roll_deg = 0;   // U(-a, a) about its optical axis
  double object_albedo_frac = 0;  // each model's IR albedo x U(1 - f, 1 + f), capped at 1
  double bin_albedo_frac = 0;     // the bin's, the same way
  double noise_scale_min = 1, noise_scale_max = 1;  // x the random sensor effects, U(min, max)
  bool any() const {
    return !camera_offset_mm.isZero() || camera_tilt_deg > 0 || camera_roll_deg > 0 || object_albedo_frac > 0 ||
           bin_albedo_frac > 0 || noise_scale_min != 1 || noise_scale_max != 1;
  }
};

// What a training set labels and how it splits (bench/dataset).
struct DatasetSpec {
  enum class Labels { Visible, Topmost } labels = Labels::Visible;
  double min_visib_fract = 0.3;  // Visible: label objects at least this visible
  double valid_fraction = 0.1;   // scenes that go to the validation list
  // Darknet: "don't care" boxes (darknet/ignore/) for objects this close to a
  // label threshold: visible up to dont_care_band short of min_visib_fract
  // (Visible labels), or labelled with between 0.5 - dont_care_band and half
  // of its visible mask in ch3. The evaluation neither rewards nor punishes
  // a detection of one (COCO's crowd / KITTI's DontCare). 0: none.
  double dont_care_band = 0.25;
  // Darknet: depth-filtered copies of each frame (paper 2.2) at the levels the
  // filter loop meets at run time: t = nearest ch3 depth + U(2, 50) mm.
  int filter_variants = 2;
};

// The pick loop of `binpick bench` (paper 4.1).
struct BenchSpec {
  int tests = 5;                     // piles, each picked until nothing is detected
  std::string detector = "geometric";  // yolo:DIR (relative to the config) | geometric | oracle
  double mask_iou_min = 0.5;         // TP: projected model vs the true visible mask
  double mssd_max_frac = 0.1;        // TP: MSSD <= this x diameter (the second of BOP's 0.05-0.5; ADD-0.1d's bound)
  int max_picks = 0;                 // per test; 0 = 2 x the objects
  // Frames captured per pick of the static bin and fused by their per-pixel
  // median (pipeline/sources/temporal_fusion.hpp); 1 = the paper's one frame.
  int capture_frames = 1;
  // A pick that takes nothing out of the bin (no object shows in its box: the
  // bin is unchanged, so the next frame shows the same detection) marks its
  // spot, and later picks of the test skip estimates within half their
  // model's diameter of it, as a cell whose gripper reports an empty grasp
  // does. Off: the paper's loop, which picks there again up to max_picks.
  bool skip_failed_spots = false;
};

// Pipeline settings that depend on the objects (pipeline/verify/verify.hpp).
struct PipelineSpec {
  bool relook = false;  // VerifyParams::relook: a detector run on the unfiltered image
  // Eq. 5's delta (PlaneFitParams::delta_mm): keep points up to this far
  // beyond the top plane. It must stay under the thinnest part's height, or
  // the floor seen through a ring's hole counts as its top face; for
  // another CAD part, set it here.
  double plane_delta_mm = 3.0;
  // > 0: delta = this x each model's height instead (PipelineParams::delta_height_frac).
  double plane_delta_height_frac = 0;
  // PipelineParams::pose_face_down: a part that no declared symmetry turns
  // over is posed both ways up from each detection. false: face up only,
  // half the registration time, where parts always land face up.
  bool pose_face_down = true;
  // RegisterParams::coarse_shift_mm: for a part whose top face is off its
  // axis (an L), the coarse angle search also tries the footprint shifted
  // by -s, 0 and +s mm in x and y. 0: the angle alone, at about half the
  // registration time of such a part. Parts with a centred top face (the
  // rings) search the angle alone whatever it is.
  double coarse_shift_mm = 4.0;
};

struct ExperimentSpec {
  std::filesystem::path config_file;
  std::string name;
  uint64_t seed = 1;
  physics::BinSpec bin;
  double bin_ir_albedo = 0.3;  // grey plastic tote (assumed)
  physics::PhysicsParams physics;
  std::vector<ObjectRequest> objects;
  std::filesystem::path sensor_file;  // empty: binpick's Kinect v2 defaults (= assets/sensors/kinect_v2.yaml)
  sensor::ToFParams sensor;
  // Camera pose; absent: straight down at the bin centre (scene::default_T_world_cam).
  std::optional<Eigen::Vector3d> camera_position_mm, camera_look_at_mm;
  // Encoder (paper 2.1). Depth_min / Depth_max absent: derived from the camera
  // and the bin (wall tops to floor), see bench/dataset.
  EncodeParams encode;
  bool encode_depth_range_auto = true;
  // encode: follow_floor: the working area shifts by how much deeper each
  // frame shows the bin floor than this camera would (FloorParams). Off: the
  // paper's fixed range.
  bool encode_follow_floor = false;
  // encode: ir_over_floor (with follow_floor): Eq. 2's threshold at least
  // this x the floor's median IR each frame (FloorParams). 0: off.
  double encode_ir_over_floor = 0;
  RandomizeSpec randomize;
  DatasetSpec dataset;
  PipelineSpec pipeline;
  BenchSpec bench;
};

// Strict: unknown keys, wrong types and out-of-range values throw
// binpick::Error naming the file, line and key path.
ExperimentSpec load_experiment(const std::filesystem::path& file);
// The same with the sensor profile at `sensor` instead of the config's own
// when `sensor` is not empty (a command's --sensor): the same piles under
// another sensor.
ExperimentSpec load_experiment(const std::filesystem::path& file, const std::filesystem::path& sensor);
ExperimentSpec parse_experiment(const std::string& yaml_text, const std::filesystem::path& file);

// The resolved config (every default filled in) as JSON text.
std::string experiment_to_json(const ExperimentSpec& spec);

}  // namespace binpick
