#include "pipeline/pipeline.hpp"

#include <chrono>
#include <cmath>
#include <limits>
#include <utility>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "pipeline/types/error.hpp"

namespace binpick {
namespace {

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

void add_stage_times(StageTimes& to, const StageTimes& t) {
  to.back_project += t.back_project;
  to.plane += t.plane;
  to.reg += t.reg;
  to.verify += t.verify;
}

// The encoding ablation: what the detector is shown. ch3 keeps its
// foreground (the depth filter works on it) but, without IR, only as a flat
// mask.
cv::Mat detector_view(const cv::Mat& encoded, PipelineParams::Channels c) {
  if (c == PipelineParams::Channels::All) return encoded;
  cv::Mat ch[3], out;
  cv::split(encoded, ch);
  if (c == PipelineParams::Channels::DepthOnly) {
    ch[1].setTo(0);
    ch[2].setTo(255, ch[2] > 0);
  } else {
    ch[0].setTo(0);
  }
  cv::merge(ch, 3, out);
  return out;
}

// Half a turn about the object's x axis: the model as it lies face down.
// Its own inverse.
Isometry3 turn_over() {
  Isometry3 T = Isometry3::Identity();
  T.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  return T;
}

// One pose of a detection with what chooses between it and another
// (PipelineParams::pose_face_down): a pose before none, a verified pose
// before one that fails, then the larger share of the model's pixels that
// the depth supports, less the share it occludes, plus the model box's IoU
// with the detector's. The box counts because a thin part's wrong way up
// can tilt until its overhang meets the floor within the support
// tolerance: a lone L-shaped plate's mirror image, 12 mm off, had 0.92
// support and a box IoU of 0.50; its right pose 0.83 and 0.85.
struct Posed {
  ObjectEstimate e;
  VerifyResult v;
  bool explains_better_than(const Posed& o) const {
    if (e.ok != o.e.ok) return e.ok;
    if (v.pass != o.v.pass) return v.pass;
    return v.support_frac - v.occluded_frac + v.box_iou > o.v.support_frac - o.v.occluded_frac + o.v.box_iou;
  }
};

}  // namespace

bool flip_is_a_symmetry(const ObjectModel& m) {
  for (const auto& S : m.symmetries.discrete)
    if (S(2, 2) < -1 + 1e-6) return true;  // takes z to -z
  for (const auto& c : m.symmetries.continuous)
    if (std::abs(c.axis.normalized().z()) < 1e-6) return true;  // half a turn about an axis across z
  return false;
}

ObjectModel turned_over(const ObjectModel& m) {
  ObjectModel f = m;
  const Isometry3 R = turn_over();
  for (auto& v : f.mesh.vertices) v = R * v;
  // A symmetry S of the object is R S R^-1 of the turned one.
  for (auto& S : f.symmetries.discrete) S = R.matrix() * S * R.matrix();
  for (auto& c : f.symmetries.continuous) {
    c.axis = R.linear() * c.axis;
    c.offset_mm = R * c.offset_mm;
  }
  return f;
}

void fill_filter_guess(FilterParams& p, const std::vector<const ModelCloud*>& models) {
  double smallest = std::numeric_limits<double>::infinity(), narrowest = smallest, largest = 0;
  for (const ModelCloud* m : models) {
    smallest = std::min(smallest, top_face_area_mm2(*m));
    narrowest = std::min(narrowest, top_face_width_mm(*m));
    largest = std::max(largest, top_face_diagonal_mm(*m));
  }
  if (models.empty()) smallest = narrowest = 0;
  if (p.guess_area_mm2 < 0) p.guess_area_mm2 = 0.7 * smallest;
  if (p.guess_extent_mm < 0) p.guess_extent_mm = 1.25 * largest;
  if (p.guess_min_extent_mm < 0) p.guess_min_extent_mm = 0.5 * narrowest;
}

Pipeline::Pipeline(std::vector<ObjectModel> models, std::shared_ptr<Detector> detector, PipelineParams params)
    : models_(std::move(models)), detector_(std::move(detector)), p_(params) {
  if (models_.empty()) throw make_error("pipeline", "no object models", "Pass the models the detector was trained on");
  if (!detector_) throw make_error("pipeline", "no detector", "Pass a Detector");
  if (!(p_.encode.depth_max_mm > p_.encode.depth_min_mm))
    throw make_error("pipeline", "encode depth_max_mm must be greater than depth_min_mm", "Fix the encode parameters");
  for (const ObjectModel& m : models_) {
    registrars_.push_back(std::make_unique<Registrar>(make_model_cloud(m, p_.model_points)));
    flipped_.push_back(p_.pose_face_down && !flip_is_a_symmetry(m)
                           ? std::make_unique<Registrar>(make_model_cloud(turned_over(m), p_.model_points))
                           : nullptr);
    plane_.push_back(p_.plane);
    if (p_.delta_height_frac > 0) plane_.back().delta_mm = p_.delta_height_frac * mesh_bbox(m.mesh).sizes().z();
  }
  std::vector<const ModelCloud*> clouds;
  for (const auto& r : registrars_) clouds.push_back(&r->model());
  fill_filter_guess(p_.filter, clouds);
}

Pipeline::~Pipeline() = default;

PipelineResult Pipeline::detect(const Frame& frame) const {
  const auto t0 = std::chrono::steady_clock::now();
  PipelineResult r;
  // 2.1 Encode.
  r.floor = measure_floor_shift(frame.depth_mm, frame.ir, frame.camera, p_.floor);
  r.encode = shifted(p_.encode, r.floor);
  r.encoded = encode_frame(frame.depth_mm, frame.ir, r.encode);
  const cv::Mat seen = detector_view(r.encoded, p_.channels);
  r.times.encode = ms_since(t0);
  // 2.2 + 2.3 Depth-based filter around the detector.
  const auto t1 = std::chrono::steady_clock::now();
  r.filter = filtered_detect(seen, frame, r.encode, *detector_, p_.filter);
  for (const Detection& d : r.filter.detections)
    if (d.class_id < 0 || d.class_id >= static_cast<int>(models_.size()))
      throw make_error("pipeline", "detector class " + std::to_string(d.class_id) + " has no object model (" +
                                       std::to_string(models_.size()) + " given)",
                       "Pass one model per detector class, in class order");
  r.times.filter_detect = ms_since(t1);
  r.times.total = ms_since(t0);
  return r;
}

// The box of the model projected at T_cam_obj, grown by margin px and
// clipped to the image (empty when the model is behind the camera).
cv::Rect model_box(const ObjectModel& m, const CameraModel& cam, const Isometry3& T_cam_obj, int margin) {
  double u0 = 1e9, v0 = 1e9, u1 = -1e9, v1 = -1e9;
  for (const auto& x : m.mesh.vertices) {
    const Eigen::Vector3d p = T_cam_obj * x;
    if (!(p.z() > 1)) return {};
    const Eigen::Vector2d uv = cam.project(p);
    u0 = std::min(u0, uv.x());
    v0 = std::min(v0, uv.y());
    u1 = std::max(u1, uv.x());
    v1 = std::max(v1, uv.y());
  }
  const cv::Rect b(cv::Point(static_cast<int>(std::floor(u0)) - margin, static_cast<int>(std::floor(v0)) - margin),
                   cv::Point(static_cast<int>(std::ceil(u1)) + margin + 1, static_cast<int>(std::ceil(v1)) + margin + 1));
  return b & cv::Rect(0, 0, cam.width, cam.height);
}

// Every pixel of the box (`region`, its back-projection), split by the top
// plane as Eq. 5 does (without K's subsample), and the ring of pixels
// around it, out to the model's box at the pose before grown by
// silhouette_margin_px: there deeper points are free space, points near
// the plane doubtful. Points in front of the plane (an occluder) say
// nothing about the outline. With silhouette_ir_background, the pixels
// darker than Eq. 2's IR threshold are the bin, free space whatever their
// depth (PipelineParams::silhouette_ir_background).
SilhouetteEvidence Pipeline::silhouette_evidence(const Frame& frame, const cv::Rect& box, const PointCloud& region,
                                                 int class_id, const PlaneFitResult& plane,
                                                 const Isometry3& T_cam_obj) const {
  const PlaneFitParams& pp = plane_[class_id];
  SilhouetteEvidence ev;
  ev.doubtful_trust = p_.silhouette_ring_trust;
  const auto split = [&](const PointCloud& points, PointCloud& near_plane) {
    for (const auto& q : points) {
      const float sd = plane.normal.dot(q) + plane.d;
      if (sd > pp.delta_mm) ev.deeper.push_back(q);
      else if (sd >= -pp.above_mm) near_plane.push_back(q);
    }
  };
  const cv::Rect outer = model_box(models_[class_id], frame.camera, T_cam_obj, p_.silhouette_margin_px);
  if (p_.silhouette_ir_background && frame.ir.size() == frame.depth_mm.size()) {
    // The box's pixels, then the ring's, each row by row (back_project's
    // order, so the box's k-th valid pixel is region[k]), split by their IR
    // first (Eq. 2: the bin, or an object's face).
    const auto collect = [&](const cv::Rect& rect, bool ring, PointCloud& near_plane) {
      const cv::Rect r = rect & cv::Rect(0, 0, frame.depth_mm.cols, frame.depth_mm.rows);
      size_t k = 0;
      for (int v = r.y; v < r.y + r.height; ++v)
        for (int u = r.x; u < r.x + r.width; ++u) {
          const float z = frame.depth_mm.at<float>(v, u);
          if (!(z > 0) || (ring && box.contains(cv::Point(u, v)))) continue;
          const Eigen::Vector3f q =
              ring ? frame.camera.back_project(Eigen::Vector2d(u, v), z).cast<float>() : region.at(k++);
          const float sd = plane.normal.dot(q) + plane.d;
          if (frame.ir.at<float>(v, u) < p_.encode.ir_threshold) {
            if (sd >= -pp.above_mm) ev.background.push_back(q);
          } else if (sd > pp.delta_mm) {
            ev.deeper.push_back(q);
          } else if (sd >= -pp.above_mm) {
            near_plane.push_back(q);
          }
        }
    };
    collect(box, false, ev.top);
    if (outer.area() > 0) collect(outer, true, ev.doubtful);
    return ev;
  }
  split(region, ev.top);
  if (outer.area() > 0) {
    cv::Mat ring(frame.depth_mm.size(), CV_8U, cv::Scalar(0));
    ring(outer).setTo(255);
    ring(box & outer).setTo(0);
    split(back_project(frame.depth_mm, frame.camera, outer, ring), ev.doubtful);
  }
  return ev;
}

ObjectEstimate Pipeline::estimate(const Frame& frame, const Detection& det, StageTimes* add_to) const {
  const bool both = flipped_[det.class_id] != nullptr;
  const auto posed = [&](bool face_down) {
    Posed c{pose(frame, det, face_down), {}};
    // Verify the pose against the depth image and the detector's box.
    if (c.e.ok && (p_.verify.enabled || both)) {
      const auto t = std::chrono::steady_clock::now();
      const cv::Rect mb = model_box(models_[det.class_id], frame.camera, c.e.reg.T_cam_obj, 0);
      c.v = verify_pose(frame.depth_mm, frame.camera, registrars_[det.class_id]->model(), c.e.reg.T_cam_obj, det.box,
                        mb, p_.verify, c.e.reg.in_plane_spread_deg);
      c.e.times.verify += ms_since(t);
    }
    return c;
  };
  Posed best = posed(false);
  if (both) {
    // The same detection posed face down; the pose that explains the depth
    // better is kept (PipelineParams::pose_face_down).
    Posed down = posed(true);
    const StageTimes spent{0, 0, best.e.times.back_project + down.e.times.back_project,
                           best.e.times.plane + down.e.times.plane, best.e.times.reg + down.e.times.reg,
                           best.e.times.verify + down.e.times.verify};
    if (down.explains_better_than(best)) best = std::move(down);
    best.e.times = spent;
  }
  ObjectEstimate e = std::move(best.e);
  if (e.ok && p_.verify.enabled) e.verify = best.v;
  e.times.total = e.times.back_project + e.times.plane + e.times.reg + e.times.verify;
  if (add_to) {
    add_stage_times(*add_to, e.times);
    add_to->total += e.times.total;
  }
  return e;
}

ObjectEstimate Pipeline::pose(const Frame& frame, const Detection& det, bool face_down) const {
  // Face down: the turned-over model's registrar, whose poses T_cam_turned
  // are T_cam_obj * turn_over() (its own inverse).
  const Registrar& registrar = face_down ? *flipped_[det.class_id] : *registrars_[det.class_id];
  const Isometry3 turn = turn_over();
  ObjectEstimate e;
  e.detection = det;
  e.face_down = face_down;
  cv::Rect box = det.box;
  ObjectEstimate last_ok;  // a rebox pass that fails falls back to the pass before
  for (int pass = 0; pass <= std::max(0, p_.rebox_passes); ++pass) {
    if (pass > 0) {
      last_ok = e;
      // 3.1 again, around the pose just found: a detector's box can be off
      // the object, and the silhouette refinement then misses part of the
      // top face's edge. The model's box at that pose covers all of it.
      if (!e.ok) break;
      const cv::Rect b = model_box(models_[det.class_id], frame.camera, e.reg.T_cam_obj, p_.rebox_margin_px);
      if (b.area() == 0 || b == box) break;
      box = b;
    }
    // 3.1 Back-project the box (undistorted by the camera model).
    auto t = std::chrono::steady_clock::now();
    const PointCloud region = back_project(frame.depth_mm, frame.camera, box);
    e.region_points = static_cast<int>(region.size());
    e.times.back_project += ms_since(t);
    // 3.1 Plane fit + shift: the top face and what lies within delta of it.
    t = std::chrono::steady_clock::now();
    e.plane = fit_plane_and_select(region, plane_[det.class_id]);
    e.times.plane += ms_since(t);
    // 3.2 Register against the model of the detected class.
    t = std::chrono::steady_clock::now();
    // Passes after the first start from the pose before: its sector is known.
    SilhouetteEvidence evidence;
    const bool ring = pass > 0 && p_.silhouette_margin_px > 0 && e.plane.ok;
    if (ring) evidence = silhouette_evidence(frame, box, region, det.class_id, e.plane, last_ok.reg.T_cam_obj);
    const Isometry3 near = face_down ? last_ok.reg.T_cam_obj * turn : last_ok.reg.T_cam_obj;
    e.reg = registrar.register_points(e.plane.selected, e.plane, p_.reg, pass > 0 ? &near : nullptr,
                                      ring ? &evidence : nullptr);
    if (face_down) e.reg.T_cam_obj = e.reg.T_cam_obj * turn;
    e.times.reg += ms_since(t);
    e.ok = e.plane.ok && e.reg.converged;
    if (pass > 0 && !e.ok) {
      const StageTimes spent = e.times;
      e = last_ok;
      e.times = spent;
      break;
    }
  }
  return e;
}

namespace {
bool any_verified(const std::vector<ObjectEstimate>& objects) {
  for (const auto& e : objects)
    if (e.verify.checked && e.verify.pass) return true;
  return false;
}

// Detections of rings not posed yet (box IoU < 0.5 with every posed one).
std::vector<Detection> fresh_detections(const std::vector<Detection>& dets, const std::vector<ObjectEstimate>& posed,
                                        size_t classes) {
  std::vector<Detection> fresh;
  for (const Detection& d : dets) {
    if (d.class_id < 0 || d.class_id >= static_cast<int>(classes)) continue;
    bool seen_before = false;
    for (const auto& e : posed) seen_before |= box_iou(e.detection.box, d.box) >= 0.5;
    if (!seen_before) fresh.push_back(d);
  }
  std::stable_sort(fresh.begin(), fresh.end(), [](const Detection& a, const Detection& b) { return a.score > b.score; });
  return fresh;
}
}  // namespace

void Pipeline::fail_those_under(const Frame& frame, std::vector<ObjectEstimate>& objects) const {
  const VerifyParams& v = p_.verify;
  if (v.under_min_px <= 0) return;
  struct Drawn {
    size_t i;
    cv::Rect box;
  };
  std::vector<Drawn> drawn;
  for (size_t i = 0; i < objects.size(); ++i)
    if (objects[i].verify.checked && objects[i].verify.pass)
      drawn.push_back({i, model_box(models_[objects[i].detection.class_id], frame.camera, objects[i].reg.T_cam_obj, 0)});
  // Decided on the verified set as it was, so the order does not matter.
  // Each pair is drawn once, and either may lie on the other.
  std::vector<size_t> under;
  for (size_t ia = 0; ia < drawn.size(); ++ia)
    for (size_t ib = ia + 1; ib < drawn.size(); ++ib) {
      const Drawn &a = drawn[ia], &b = drawn[ib];
      const cv::Rect box = a.box & b.box;
      if (box.area() == 0) continue;
      const ObjectEstimate &ea = objects[a.i], &eb = objects[b.i];
      // Two poses of one ring (two boxes on it): not one on the other.
      const double d = std::min(models_[ea.detection.class_id].diameter_mm, models_[eb.detection.class_id].diameter_mm);
      if ((ea.reg.T_cam_obj.translation() - eb.reg.T_cam_obj.translation()).norm() < 0.25 * d) continue;
      const cv::Mat za = model_depth(registrars_[ea.detection.class_id]->model(), frame.camera, ea.reg.T_cam_obj, box);
      const cv::Mat zb = model_depth(registrars_[eb.detection.class_id]->model(), frame.camera, eb.reg.T_cam_obj, box);
      int a_over_b = 0, b_over_a = 0;
      for (int y = 0; y < box.height; ++y)
        for (int x = 0; x < box.width; ++x) {
          const float p = za.at<float>(y, x), q = zb.at<float>(y, x);
          if (p <= 0 || q <= 0) continue;
          a_over_b += p < q - v.under_mm;
          b_over_a += q < p - v.under_mm;
        }
      if (a_over_b >= v.under_min_px && a_over_b > b_over_a) under.push_back(b.i);
      if (b_over_a >= v.under_min_px && b_over_a > a_over_b) under.push_back(a.i);
    }
  for (const size_t i : under) {
    objects[i].verify.pass = false;
    objects[i].verify.reason = "under";
  }
}

std::vector<ObjectEstimate> Pipeline::estimate_each(const Frame& frame, const std::vector<Detection>& dets,
                                                    StageTimes& times) const {
  // The detections are independent (each estimate reads the frame and the
  // models only), so they are posed on all cores; the result does not
  // depend on the thread count. The stage times are summed over the
  // detections (CPU time); `total` grows by the wall-clock time.
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<ObjectEstimate> out(dets.size());
  tbb::parallel_for(size_t(0), dets.size(), [&](size_t i) { out[i] = estimate(frame, dets[i]); }, tbb::simple_partitioner());
  for (const ObjectEstimate& e : out) add_stage_times(times, e.times);
  times.total += ms_since(t0);
  return out;
}

PipelineResult Pipeline::process(const Frame& frame) const {
  PipelineResult r = detect(frame);
  r.objects = estimate_each(frame, r.filter.detections, r.times);
  if (!p_.verify.enabled) return r;
  if (p_.filter.enabled && r.filter.found) look_past_the_level(frame, r);
  fail_those_under(frame, r.objects);
  return r;
}

void Pipeline::look_past_the_level(const Frame& frame, PipelineResult& r) const {
  // binpick: no pose verifies (each detection is off its ring, or of a ring
  // under another): raise t a little further and pose what appears there.
  const cv::Mat seen = detector_view(r.encoded, p_.channels);
  for (const double dt : p_.verify.deeper_mm) {
    if (any_verified(r.objects)) break;
    const double t = r.filter.t_mm + dt;
    if (t > r.encode.depth_max_mm) break;
    const auto t0 = std::chrono::steady_clock::now();
    cv::Mat img = seen.clone();
    depth_filter(img, frame.depth_mm, t);
    const std::vector<Detection> dets = detector_->detect(img, frame);
    ++r.deeper_runs;
    r.deeper_t_mm = t;
    const double ms = ms_since(t0);
    r.times.filter_detect += ms;
    r.times.total += ms;
    // New detections by score, until one verifies (only the pick needs a
    // pose). They are posed a batch of one per core at a time, and kept in
    // score order up to the first that verifies: the same objects as one by
    // one, whatever the thread count.
    const std::vector<Detection> fresh = fresh_detections(dets, r.objects, models_.size());
    const size_t batch = static_cast<size_t>(std::max(1, tbb::this_task_arena::max_concurrency()));
    for (size_t i = 0; i < fresh.size() && !any_verified(r.objects); i += batch) {
      const std::vector<Detection> some(fresh.begin() + i, fresh.begin() + std::min(fresh.size(), i + batch));
      for (ObjectEstimate& e : estimate_each(frame, some, r.times)) {
        r.objects.push_back(std::move(e));
        if (any_verified(r.objects)) break;
      }
    }
  }
  // binpick: the unfiltered image, for rings the level cut (a ring leaning
  // from below the level onto the top layer shows only its upper part).
  // Only new detections that reach above the level are posed.
  if (p_.verify.relook) {
    const double level = r.deeper_runs > 0 ? r.deeper_t_mm : r.filter.t_mm;
    const auto t0 = std::chrono::steady_clock::now();
    const std::vector<Detection> dets = detector_->detect(seen, frame);
    ++r.relook_runs;
    const double ms = ms_since(t0);
    r.times.filter_detect += ms;
    r.times.total += ms;
    std::vector<Detection> reach;
    for (const Detection& d : fresh_detections(dets, r.objects, models_.size())) {
      const cv::Rect b = d.box & cv::Rect(0, 0, frame.depth_mm.cols, frame.depth_mm.rows);
      const cv::Mat z = frame.depth_mm(b);
      if (cv::countNonZero((z > 0) & (z < level)) >= p_.verify.relook_min_px) reach.push_back(d);
    }
    for (ObjectEstimate& e : estimate_each(frame, reach, r.times)) r.objects.push_back(std::move(e));
  }
}

}  // namespace binpick
