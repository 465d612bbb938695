#pragma once
// Section 3.2 of the paper: the 6-DoF pose of a detected object from its
// selected points (pipeline/geometry) and the CAD model's point cloud.
// Three paths, all from the same initial poses:
//   PclIcp           PCL point-to-point ICP (the paper's method; the reference);
//                    on near-exact points then point-to-point to the closest
//                    points of the model's triangles (Besl and McKay)
//   PclIcpNormals    PCL point-to-plane ICP (IterativeClosestPointWithNormals)
//   Fast             binpick's point-to-plane Gauss-Newton (Levenberg-Marquardt
//                    step control) on a precomputed closest-point voxel map
//                    of the model, polished with a nanoflann kd-tree
//                    (checked against PclIcp)
// The scene points are aligned to the model (each scene point finds its
// nearest model point), which suits partial views of the top of a ring.
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "pipeline/geometry/geometry.hpp"
#include "pipeline/model/object_model.hpp"
#include "pipeline/types/pose.hpp"

namespace binpick {

// Area-weighted surface samples of a mesh with face normals (object frame, mm).
struct ModelCloud {
  PointCloud points;
  std::vector<Eigen::Vector3f> normals;
  // The mesh's triangles (vertices a, b, c) and, per sample, its triangle:
  // closest points on the surface itself (RegisterParams::exact_iterations).
  std::vector<std::array<Eigen::Vector3f, 3>> triangles;
  std::vector<int32_t> sample_triangle;
  float top_z_mm = 0;              // highest model z: the top face the camera sees first
  float bottom_z_mm = 0;           // lowest model z
  double symmetry_period_rad = 0;  // in-plane rotation period about z (0 = continuous)
  // The top face's footprint in the object's xy plane as a signed distance
  // field (mm; < 0 inside), cell `footprint_cell_mm`, cell (0, 0) at
  // `footprint_origin`. Used to refine the in-plane angle.
  cv::Mat footprint_sdf;  // CV_32F
  Eigen::Vector2f footprint_origin = Eigen::Vector2f::Zero();
  float footprint_cell_mm = 0.25f;
  // The top face's area centroid in the object's xy (mm): where the centroid
  // of the top-face points the camera sees lies on the part. 0 for a part
  // whose top face is centred on its z axis, as the rings'.
  Eigen::Vector2d top_centroid_mm = Eigen::Vector2d::Zero();
};
// Dense by default: with sparse samples, point-to-plane is biased near edges
// (150k samples: 0.02 mm / 0.03 deg from exact points; 20k: 0.24 deg).
ModelCloud make_model_cloud(const ObjectModel& model, int n_points = 150000, uint64_t seed = 1);
// Area of the top face's footprint (mm^2), and the diagonal and the
// smaller side of its bounding box (mm).
double top_face_area_mm2(const ModelCloud& model);
double top_face_diagonal_mm(const ModelCloud& model);
double top_face_width_mm(const ModelCloud& model);

enum class RegisterMethod { PclIcp, PclIcpNormals, Fast };

struct RegisterParams {
  RegisterMethod method = RegisterMethod::Fast;
  int max_iterations = 40;
  double max_correspondence_mm = 8.0;
  double convergence_mm = 1e-4;  // stop when a step moves points less than this
  // In-plane starts over one symmetry period. The hex ring's 60 degree
  // ambiguity is resolved by keeping the best-fitting start.
  int in_plane_starts = 6;
  // Fast path: LM iterations with exact (kd-tree) neighbours after the
  // closest-point map has converged, for the chosen start, when its inlier
  // RMSE is below polish_below_rmse_mm (near-exact points; Kinect noise gives
  // ~1.5 mm and gains nothing from it).
  int polish_iterations = 10;
  double polish_below_rmse_mm = 0.5;
  // PclIcp path, on the same near-exact points: point-to-point iterations
  // with closest points on the model's triangles instead of its samples
  // (Besl and McKay's ICP), which PCL's sampled target cannot give.
  int exact_iterations = 200;
  // After ICP: search the in-plane pose, the angle about the object's axis
  // (over the whole symmetry period; only for a discrete symmetry such as
  // the hex ring's) and the shift in its plane (+-1.6 mm), that best
  // explains the silhouette: selected points inside the top face's
  // footprint, and the rays of the deeper region points
  // (PlaneFitResult::beyond) outside it, each scored by its likelihood under
  // the sensor's edge jitter. The top face alone does not constrain these,
  // and its edges are a few noisy pixels.
  // Applied when the inlier RMSE is at least polish_below_rmse_mm (noisy
  // points; on near-exact points ICP is finer than the pixel silhouette).
  bool refine_in_plane = true;
  // Edge jitter of the silhouette (mm). Kinect v2 lateral noise is 1.6 px, ~3 mm
  // at 0.7 m; mixed pixels widen it. Oracle pick loop, hex ring, 60 picks: TP
  // 50 / 52 / 53 / 53 at sigma 2 / 3 / 4.5 / 6 (26 of 60 with the hinge's
  // +-10 deg window). sigma <= 0: a sensor without lateral noise (sharp,
  // pixel-quantised edges): the hinge over every point within +-10 deg of
  // the ICP pose, which is finer there (a lone noisy ring within 1 deg; the
  // likelihood 1.1-2.2 deg), and the mean angle over its flat minimum.
  double silhouette_sigma_mm = 4.5;
  // A top face off the object's axis (ModelCloud::top_centroid_mm != 0,
  // e.g. an L-shaped plate): the silhouette's coarse angle search (3 deg
  // steps over the period) starts with the face's centroid on the top-face
  // points' and also tries the footprint shifted by -s, 0 and +s in x and y
  // (s = this), since partial views and the jitter bias that centroid.
  // Oracle boxes, `binpick bench`, TP of a lone plate on 60 piles / of
  // 15-plate piles seeds 3 and 4 (180 picks): 43 / 139 at 0 mm, 51 / 158
  // at 2, 55 / 164 at 4, 53 / 163 at 6 (bench/experiments/NOTES.md, "Parts
  // whose top face is off their axis"). Centred faces (the rings, the
  // square plate) search the angle alone, as before.
  double coarse_shift_mm = 4.0;
  // Sharp edges (silhouette_sigma_mm <= 0) only: after the silhouette, the
  // axis refitted by least squares to the points on the top face alone
  // (inside the footprint by axis_margin_mm, within 3 inlier RMSE of its
  // plane). ICP's axis also answers to the points on the side walls and
  // edges. Noisy hex ring without edge jitter, 40 seeded views: axis error
  // median 0.52-0.54 -> 0.37-0.40 deg (a least-squares plane through the
  // true top-face pixels: 0.41). Not with edge jitter: there the paper
  // benchmark lost 0-11 hex TP per seed with it (seeds 1 and 2, before or
  // after the silhouette, margin widened by the angle's spread or not), and
  // the circular ring gained 4 TP on seed 1 and none on seeds 2-4.
  bool refit_axis = true;
  double axis_margin_mm = 0.5;
};

struct RegisterResult {
  Isometry3 T_cam_obj = Isometry3::Identity();
  double fitness = 0;          // fraction of scene points with a model point within max_correspondence
  double inlier_rmse_mm = 0;   // over those points
  int iterations = 0;          // of the chosen start
  bool converged = false;
  int start = -1;              // which in-plane start won
  // How well the silhouette fixes the angle about the axis: the circular
  // standard deviation (deg) of its likelihood over one symmetry period
  // (RegisterParams::refine_in_plane). NaN when not refined or the symmetry
  // is continuous.
  double in_plane_spread_deg = NAN;
};

// What the silhouette refinement (RegisterParams::refine_in_plane) reads, when
// not the plane stage's own points: points near the top plane (the top
// face's evidence), deeper points (free space: their rays passed the top
// face), and near-plane points of doubtful origin, which may be a
// neighbour's top face (the Pipeline takes them from a ring of pixels
// around its region). A doubtful point's top-face confidence is pulled
// towards "either way" by doubtful_trust (1: as sure as a top point, 0:
// no evidence). Background points are what the IR says is not an object's
// face (PipelineParams::silhouette_ir_background): free space, whatever
// their depth.
struct SilhouetteEvidence {
  PointCloud top, deeper, doubtful;
  double doubtful_trust = 0.5;
  PointCloud background;
};

class Registrar {
 public:
  explicit Registrar(ModelCloud model);
  ~Registrar();
  // Initial poses from the plane: axis = -normal (towards the camera), centre
  // = inlier centroid moved top_z deeper along the normal.
  // With `near`, one start only: its in-plane angle on the plane's axis
  // (e.g. the pose of a previous pass, whose sector is already resolved).
  // With `evidence`, the silhouette reads it instead of plane.selected and
  // plane.beyond.
  RegisterResult register_points(const PointCloud& scene_points, const PlaneFitResult& plane,
                                 const RegisterParams& params, const Isometry3* near = nullptr,
                                 const SilhouetteEvidence* evidence = nullptr) const;
  const ModelCloud& model() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace binpick
