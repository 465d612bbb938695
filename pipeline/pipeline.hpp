#pragma once
// The paper's perception pipeline, section by section:
//   2.1 encode      depth + IR -> 3-channel image             (pipeline/encode)
//   2.2 filter      recursive depth threshold over detections  (pipeline/filter)
//   2.3 detect      YOLO / geometric / any Detector            (pipeline/detect)
//   3.1 back-project the box, fit the top plane, shift, select (pipeline/geometry)
//   3.2 register    ICP against the CAD model's point cloud     (pipeline/register)
//   +   verify      the pose explains the depth, nothing lies on it (pipeline/verify; not in the paper)
// It runs on any Frame: simulated, recorded (FileSource) or live.
#include <memory>
#include <vector>

#include "pipeline/detect/detector.hpp"
#include "pipeline/encode/encode.hpp"
#include "pipeline/encode/floor.hpp"
#include "pipeline/filter/depth_filter_search.hpp"
#include "pipeline/geometry/geometry.hpp"
#include "pipeline/model/object_model.hpp"
#include "pipeline/register/register.hpp"
#include "pipeline/verify/verify.hpp"

namespace binpick {

struct PipelineParams {
  EncodeParams encode;
  // binpick: the working area (encode's depth range, and so the filter's
  // levels) shifted by how much deeper the frame shows the bin floor than
  // the config's camera would (pipeline/encode/floor.hpp). Off by default:
  // the paper's fixed range.
  FloorParams floor;
  // Ablation of the encoding: channels not listed are zeroed before the
  // detector sees the image (ch3 still drives the depth filter).
  enum class Channels { All, DepthOnly, IrOnly } channels = Channels::All;
  FilterParams filter;
  PlaneFitParams plane;
  // Eq. 5's delta per model: this x the model's height (hex ring 1.5 mm,
  // circular ring 3 mm at 0.3); 0: plane.delta_mm (3 mm) for every model.
  // A ring has a step of its own height at its edge, and the edge's mixed
  // pixels take depths along it; a tight delta keeps them out of the top
  // face, but on one Kinect frame (axial sigma ~1.3 mm) it also drops the
  // top face's own noisy points, which then count as free space. Paper hex
  // benchmark, TP of 149 at delta 3 / 1.5 mm: one frame, YOLO 118 / 124 and
  // oracle boxes 134 / 122; 5 fused frames (median), YOLO 125 / 132 and
  // oracle 140 / 138. Circular ring, one frame, YOLO: 93 / 91 of 99. Off by
  // default. (binpick bench set 0.3 with fused frames until 2026-12-19; with
  // today's pipeline, 5 fused frames, hex TP on three held-out pile sets:
  // 1685 of 1795 at 3 mm against 1664 at 1.5 mm; bench/experiments/NOTES.md, "Fused captures".)
  double delta_height_frac = 0;
  RegisterParams reg;
  int model_points = 150000;  // samples of each model's point cloud
  // Passes of 3.1-3.2 again from the box of the model at the pose just found
  // (grown by rebox_margin_px; negative shrinks it), instead of the
  // detector's box, until the box stops changing. 0: off. A YOLO box is
  // often off the ring; the plane fit and the silhouette then see part of
  // the top face and a neighbour. Paper hex benchmark with one YOLO model
  // (TP of 149 picks): no reboxing 43; 1 pass at margin +3 / 0 / -1 / -2 /
  // -3 / -4 / -6: 34 / 54 / 66 / 67 / 66 / 50 / 21; 2 passes 77; 4 passes 79.
  // Oracle boxes: 126 -> 128 of 149 (1 pass).
  int rebox_passes = 4;
  int rebox_margin_px = -2;
  // Rebox passes: the silhouette (RegisterParams::refine_in_plane) reads
  // every pixel of the box, and the ring of pixels around it out to the
  // model's box grown by silhouette_margin_px.
  // The shrunk box ends at the pose's own outline, so a corner of the true
  // outline beyond it had no evidence against it, and the passes kept the
  // angle they started from. In the ring, a deeper point is free space as
  // anywhere; a point at the top face's height may be a neighbour's face
  // touching this one, so it counts at silhouette_ring_trust of a top
  // point's confidence (SilhouetteEvidence). Paper hex benchmark, held-out
  // seeds 9-12 (598 picks), TP: 530 before; ring 4 px at trust 0 / 0.5 /
  // 1: 532 / 543 / 489; at trust 0, ring 2 / 8 px: 539 / 525. 300 fixed
  // frames, verified poses right: 310 of 336 before; trust 0.25 / 0.5 /
  // 0.75 / 1: 308 / 337, 319 / 338, 326 / 348, 304 / 357. 0: off.
  int silhouette_margin_px = 4;
  double silhouette_ring_trust = 0.5;
  // Rebox passes: the silhouette takes the pixels darker than Eq. 2's IR
  // threshold (encode.ir_threshold, the bin) as free space whatever their
  // depth, and only the brighter ones as the ring's face or a neighbour's.
  // On one frame the bin floor 5 mm under a lying ring is within the
  // depth's noise of its top face (axial sigma ~1.3 mm, and one-ray
  // multipath spikes), but 10 000 IR units darker (shot noise ~600).
  // Paper hex benchmark, hex TP: seeds 9-12 and 33-40 (which judged it)
  // 1655 of 1793 picks without, 1676 of 1792 with; seeds 41-48 1092 / 1194
  // and 1090 / 1193 (level); the 100 piles of seeds 5-21 2744 / 2984 and
  // 2761 / 2983 (bench/experiments/NOTES.md, "The IR background"). Off, or a frame without IR:
  // depth alone. It keeps the config's threshold where encode: ir_over_floor
  // raises the frame's: the raised one made no gain (NOTES.md, "The
  // silhouette and the raised threshold").
  bool silhouette_ir_background = true;
  // Objects whose model has no symmetry that turns it over (z to -z; the
  // paper's rings have one) are posed twice from each detection: from the
  // top plane with the model's +z towards the camera, as the paper does,
  // and face down, with its -z there. The pose that explains the depth
  // better is kept: verified first, then the larger share of the model's
  // pixels the depth supports (less the share it occludes). Without it a
  // flat part lying face down is posed half a turn off. Pick loop, oracle
  // boxes, 6 held-out piles of 15 (seed 3), TP: an L-shaped plate 31 -> 61
  // of 90, a plate with an off-centre hole 31 -> 54 of 89
  // (bench/experiments/NOTES.md, "Parts lying face down"). A part lying on
  // a side is posed wrong either way. Nothing changes for a model with
  // such a symmetry.
  bool pose_face_down = true;
  // After 3.2: check each pose against the depth image (pipeline/verify).
  // A pick loop picks among verified objects first.
  VerifyParams verify;
};

struct StageTimes {  // milliseconds
  double encode = 0, filter_detect = 0, back_project = 0, plane = 0, reg = 0, verify = 0, total = 0;
};

struct ObjectEstimate {
  Detection detection;
  int region_points = 0;   // valid depth pixels back-projected from the box
  PlaneFitResult plane;
  RegisterResult reg;
  bool ok = false;         // a pose was found (plane fit and registration converged)
  bool face_down = false;  // posed with the model's -z towards the camera (PipelineParams::pose_face_down)
  VerifyResult verify;     // checked when ok and verification is on
  StageTimes times;        // back_project, plane, reg of this object
};

struct PipelineResult {
  FloorShift floor;     // PipelineParams::floor: the shift read from this frame (0 when off)
  EncodeParams encode;  // the working area this frame was encoded and filtered with
  cv::Mat encoded;      // before the depth filter
  FilterResult filter;
  std::vector<ObjectEstimate> objects;  // one per detection, same order (then those found deeper, then the relook's)
  int deeper_runs = 0;                  // detector runs past the first level (verification found no pose)
  double deeper_t_mm = 0;               // the last such level (0: none)
  int relook_runs = 0;                  // detector runs on the unfiltered image (VerifyParams::relook)
  StageTimes times;
};

// The depth filter's first guess from the models (what the Pipeline does
// with FilterParams' negative defaults): 0.7 of the smallest top face
// revealed in a region no larger than 1.25 x the largest footprint diagonal
// and at least half the narrowest footprint wide (0.7: with the oracle on
// the paper's piles and each region qualifying once, 0.5 / 0.7 / 1.0 gave
// 21.6x / 32.4x / 30.7x fewer runs for the hex ring and 11.3x / 14.1x /
// 12.9x for the round one).
void fill_filter_guess(FilterParams& p, const std::vector<const ModelCloud*>& models);

// Whether one of the model's symmetries turns it over (takes its z axis
// to -z): then a face-down pose is a face-up one (PipelineParams::pose_face_down).
bool flip_is_a_symmetry(const ObjectModel& m);
// The model turned half a turn about its x axis (mesh and symmetries).
ObjectModel turned_over(const ObjectModel& m);

class Pipeline {
 public:
  // models[i] is the object of detector class i. Throws binpick::Error for
  // an empty model list or bad parameters.
  Pipeline(std::vector<ObjectModel> models, std::shared_ptr<Detector> detector, PipelineParams params = {});
  ~Pipeline();

  // 2.1-2.3 only: encoded image, filter levels, detections.
  PipelineResult detect(const Frame& frame) const;
  // 3.1-3.2 for one detection; its stage times are also added to *add_to.
  ObjectEstimate estimate(const Frame& frame, const Detection& detection, StageTimes* add_to = nullptr) const;
  // Everything: detect, then the pose of every detection.
  PipelineResult process(const Frame& frame) const;
  // estimate() for each detection, in parallel; the results in their order.
  // Stage times are summed into `times`, its total grows by the wall clock.
  std::vector<ObjectEstimate> estimate_each(const Frame& frame, const std::vector<Detection>& detections,
                                            StageTimes& times) const;

  // Verified poses that another verified pose lies on fail verification
  // ("under", VerifyParams::under_min_px); process() does this last.
  void fail_those_under(const Frame& frame, std::vector<ObjectEstimate>& objects) const;
  const PipelineParams& params() const { return p_; }
  const std::vector<ObjectModel>& models() const { return models_; }
  Detector& detector() const { return *detector_; }

 private:
  // When no pose of the filter's level verifies, deeper levels; then the
  // relook (VerifyParams). New poses are appended to r.objects.
  void look_past_the_level(const Frame& frame, PipelineResult& r) const;
  // 3.1-3.2 with reboxing, face up or face down (its pose in the object's frame); not verified.
  ObjectEstimate pose(const Frame& frame, const Detection& detection, bool face_down) const;
  // A rebox pass's silhouette evidence (PipelineParams::silhouette_margin_px);
  // `region` is back_project(frame.depth_mm, frame.camera, box).
  SilhouetteEvidence silhouette_evidence(const Frame& frame, const cv::Rect& box, const PointCloud& region,
                                         int class_id, const PlaneFitResult& plane, const Isometry3& T_cam_obj) const;
  std::vector<ObjectModel> models_;
  std::shared_ptr<Detector> detector_;
  PipelineParams p_;
  std::vector<std::unique_ptr<Registrar>> registrars_;
  std::vector<std::unique_ptr<Registrar>> flipped_;  // per model: the turned-over model's, or null (pose_face_down)
  std::vector<PlaneFitParams> plane_;  // per model (delta_height_frac)
};

}  // namespace binpick
