#pragma once
// `binpick run`: the pipeline over a frame source, written as
//   estimates.csv     BOP results format: scene_id,im_id,obj_id,score,R,t,time
//                     (R row-major, t in mm, time = the image's seconds)
//   estimates_verified.csv  the same, only the poses that passed verification
//                     (pipeline/verify): those binpick bench draws a pick
//                     from whenever there are any (pick_pool); not written
//                     with verification off (--no-verify)
//   detections.jsonl  one line per detection: box, filter level, plane fit,
//                     registration diagnostics, stage times (and, for
//                     simulated frames, the ground truth it matches)
//   frames.jsonl      one line per pipeline run: filter levels, detector runs, times
//   overlays/*.png    the first frames: boxes and the model at the estimated pose
// Everything is written at the end, atomically: a failed run leaves nothing.
#include <filesystem>
#include <string>
#include <vector>

#include "bench/experiments/render_job.hpp"
#include "pipeline/pipeline.hpp"
#include "pipeline/sources/freenect2_source.hpp"

namespace binpick {

struct RunOptions {
  std::string source;                  // file:DIR (a BOP scene folder or a dataset) | sim:CFG | kinect[:SERIAL]
  std::string detector = "geometric";  // yolo:MODEL_DIR | geometric | oracle (sim only)
  std::filesystem::path config;        // file sources: the experiment (objects, working area)
  std::filesystem::path sensor;        // a sensor profile instead of the config's (--sensor)
  std::filesystem::path out;
  // 0: the source's default. sim: piles (1) and frames along each one's
  // pick sequence (5); file: the first N scene folders and the first N
  // pipeline runs of each (all); kinect: live frames (5), one scene.
  int scenes = 0;
  int frames_per_scene = 0;
  Freenect2Params kinect;    // kinect: the device (a serial in --source wins)
  // kinect, file: each pipeline run takes this many consecutive frames of a
  // still bin, fused per pixel (fuse_frames: the median of the surface most
  // of them see, pipeline/sources/temporal_fusion.hpp), as `binpick bench
  // --capture-frames` does. 1: one frame, the paper's.
  int fuse = 1;
  // kinect, file: each pipeline run also runs on average - 1 more (fused)
  // frames of the still bin, and each pose it finds is the mean of its own
  // and the same object's poses there (average_pose, as `binpick bench
  // --average-frames` does). The estimates are the first frame's objects.
  // 1: one frame, the paper's.
  int average = 1;
  int overlays = 5;          // overlay PNGs for the first frames
  PipelineParams pipeline;   // encode is replaced by the experiment's
};

struct RunReport {
  int frames = 0, detections = 0, poses_ok = 0, detector_runs = 0;
  StageTimes time_ms;  // summed over frames
  double wall_s = 0;
};

class OracleDetector;

// The pipeline as an experiment config sets it: `base` with the config's
// working area (encode), the silhouette's edge jitter for its sensor, and
// its `pipeline:` keys. `binpick run` and `binpick bench` both use it.
PipelineParams pipeline_params_for(const ExperimentSpec& spec, PipelineParams base);

// "binpick: warning: MESSAGE" on stderr, once per message in a process
// (not once per --sweep variant).
void warn_once(const std::string& message);

// A detector by name: yolo:MODEL_DIR | geometric | oracle (needs ground
// truth; *oracle is set to it so that the caller can feed it each frame).
// A YOLO model whose class names are not the objects' is warned about.
std::shared_ptr<Detector> make_detector(const std::string& name, const ExperimentModels& models,
                                        const EncodeParams& encode, bool has_ground_truth, OracleDetector** oracle);

// "" when the detector looks where the config's bin lies, else why not: a
// YOLO model sees only its roi.txt (the working area of the frames it was
// trained on), so with another bin or camera it misses the rings outside
// that area, without an error. `binpick bench` and `run --source sim:`
// print it as a warning.
std::string detector_area_mismatch(const Detector& detector, const std::string& name, const ExperimentSpec& spec);

// "" unless `model` looks smaller from the config's camera than the parts
// the pipeline was measured to pose: its diameter in pixels at the bin
// floor's centre under 24 px for a part with an angle about its axis to
// find (a hex ring, an L-plate), under 15 px for one round about it. Below
// those, oracle boxes gave under 90 % precision (README, "How small a part
// can be"): the TP rule's MSSD bound (0.1 x diameter) shrinks with the part,
// the sensor's edge noise does not. `binpick bench` and `run --source sim:`
// print it as a warning.
std::string part_too_small(const ObjectModel& model, const ExperimentSpec& spec);

// Parts that rest on a side, counted in each pile as dropped: their z axis
// (the face the plane stage fits, up or down) more than 60 deg from the
// camera's. The pipeline poses a part by that face, so these are posed late
// or wrong. `binpick bench` and `run --source sim:` print warnings() at the
// end.
struct PartsOnASide {
  std::vector<int> dropped, on_a_side;  // per model index
  void count(const physics::Pile& pile, const Isometry3& T_world_cam);
  // One per class where 3 or more and at least 1 in 10 lie so.
  std::vector<std::string> warnings(const std::vector<ObjectModel>& models) const;
};

// "" unless Eq. 5's delta (the config's plane_delta_mm, or its
// plane_delta_height_frac x the height) comes within 1.5 mm (about one
// frame's axial noise) of `model`'s height: the floor, or the ring below,
// seen beside the part or through its hole then counts as its top face.
// `binpick bench` and `binpick run` print it as a warning.
std::string plane_delta_near_height(const ObjectModel& model, const PipelineParams& params);

// The IR image (ch2) cropped to the bin's ch3 foreground and enlarged 3x,
// with the boxes (yellow) and the model's vertices at the estimated pose
// (green; red label: no pose).
cv::Mat pipeline_overlay(const Frame& f, const cv::Mat& encoded, const PipelineResult& r,
                         const std::vector<ObjectModel>& models);

// Throws binpick::Error for bad options or input; nothing is written then.
RunReport run_pipeline_job(const RunOptions& options);

}  // namespace binpick
