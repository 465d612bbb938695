#pragma once
// Pose errors as bop_toolkit defines them (bop_toolkit_lib/pose_error.py),
// pure functions of one signature: (R_est, t_est, R_gt, t_gt, ...). Lengths
// in mm, angles in radians, rotations map model points into the camera
// frame (p_cam = R p_obj + t). Eigen and the object model only: no pipeline
// algorithm is used, so the scores cannot share a bug with what they score.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <functional>
#include <vector>

#include "pipeline/model/object_model.hpp"

namespace binpick::metrics {

using Points = std::vector<Eigen::Vector3d>;

// A symmetry transformation S: p -> R p + t, in the model frame.
struct SymTransform {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
};

// bop_toolkit misc.get_symmetry_transformations: the identity, the discrete
// symmetries, each combined with the continuous ones discretised to steps of
// at most max_sym_disc_step (BOP: 0.01, as a fraction of the diameter; the
// step count is ceil(pi / max_sym_disc_step)). The continuous steps start at
// the zero rotation, so an exact round-ring pose scores 0; bop_toolkit's
// releases before 2022 left it out ("Fix missing identity in
// get_symmetry_transformations").
std::vector<SymTransform> symmetry_transforms(const Symmetries& syms, double max_sym_disc_step = 0.01);

double te(const Eigen::Vector3d& t_est, const Eigen::Vector3d& t_gt);                // mm
double re(const Eigen::Matrix3d& R_est, const Eigen::Matrix3d& R_gt);                // rad, [0, pi]
// min over symmetries of re(R_est, R_gt S.R)
double re_sym(const Eigen::Matrix3d& R_est, const Eigen::Matrix3d& R_gt, const std::vector<SymTransform>& syms);
// Translation error up to symmetry: te of the symmetric ground truth that minimises re_sym.
double te_sym(const Eigen::Matrix3d& R_est, const Eigen::Vector3d& t_est, const Eigen::Matrix3d& R_gt,
              const Eigen::Vector3d& t_gt, const std::vector<SymTransform>& syms);

// ADD (Hinterstoisser): mean distance of corresponding model points.
double add(const Eigen::Matrix3d& R_est, const Eigen::Vector3d& t_est, const Eigen::Matrix3d& R_gt,
           const Eigen::Vector3d& t_gt, const Points& pts);
// ADD-S (bop_toolkit "adi", Hinterstoisser et al. 2012): mean distance from
// each model point at the ground-truth pose to the nearest point at the
// estimated pose. Not symmetric in the two poses.
double adds(const Eigen::Matrix3d& R_est, const Eigen::Vector3d& t_est, const Eigen::Matrix3d& R_gt,
            const Eigen::Vector3d& t_gt, const Points& pts);
// MSSD: min over symmetries of the max distance of corresponding points.
double mssd(const Eigen::Matrix3d& R_est, const Eigen::Vector3d& t_est, const Eigen::Matrix3d& R_gt,
            const Eigen::Vector3d& t_gt, const Points& pts, const std::vector<SymTransform>& syms);
// MSPD: min over symmetries of the max image distance (px) of corresponding
// projected points; pinhole K, as bop_toolkit.
double mspd(const Eigen::Matrix3d& R_est, const Eigen::Vector3d& t_est, const Eigen::Matrix3d& R_gt,
            const Eigen::Vector3d& t_gt, const Eigen::Matrix3d& K, const Points& pts,
            const std::vector<SymTransform>& syms);

// A depth image (Z in mm, 0 = nothing) of a mesh at a pose: a z-buffer
// rasteriser with pinhole K (bop_toolkit's renderer for VSD, without GL).
struct DepthImage {
  int width = 0, height = 0;
  std::vector<float> z;  // row-major, width * height
  int u0 = 0, v0 = 0, u1 = -1, v1 = -1;  // bounding box of the non-zero pixels (inclusive)
  float at(int u, int v) const { return z[static_cast<size_t>(v) * width + u]; }
};
DepthImage render_depth(const Mesh& mesh, const Eigen::Matrix3d& R, const Eigen::Vector3d& t, const Eigen::Matrix3d& K,
                        int width, int height);
// The same through any camera projection (camera point -> pixel), e.g. with
// lens distortion; triangles are filled linearly between projected vertices.
using Projector = std::function<Eigen::Vector2d(const Eigen::Vector3d&)>;
DepthImage render_depth(const Mesh& mesh, const Eigen::Matrix3d& R, const Eigen::Vector3d& t, const Projector& project,
                        int width, int height);

// VSD (bop19 visibility): one error per tau. depth_test: the test image's
// depth (mm, 0 = invalid); delta and taus in mm (BOP 2019: delta 15 mm,
// taus 0.05..0.5 x diameter, i.e. normalised by the diameter).
std::vector<double> vsd(const Eigen::Matrix3d& R_est, const Eigen::Vector3d& t_est, const Eigen::Matrix3d& R_gt,
                        const Eigen::Vector3d& t_gt, const DepthImage& depth_test, const Eigen::Matrix3d& K,
                        const Mesh& mesh, double delta_mm, const std::vector<double>& taus_mm);
// The same from renders made once (render_depth at the estimated and true poses).
std::vector<double> vsd(const DepthImage& est, const DepthImage& gt, const DepthImage& depth_test,
                        const Eigen::Matrix3d& K, double delta_mm, const std::vector<double>& taus_mm);

// Model points for ADD / MSSD / MSPD: the mesh vertices (bop_toolkit uses the
// model's vertices).
Points model_points(const Mesh& mesh);

}  // namespace binpick::metrics
