#include "bench/experiments/pose_average.hpp"

#include <cmath>
#include <limits>

namespace binpick {

ObjectEstimate average_pose(const ObjectEstimate& a, const std::vector<PipelineResult>& others,
                           const std::vector<metrics::SymTransform>& syms, double max_shift_mm, int* used,
                           double max_turn_deg) {
  const Eigen::Matrix3d R_a = a.reg.T_cam_obj.linear();
  const Eigen::Vector3d t_a = a.reg.T_cam_obj.translation();
  Eigen::Vector3d w_sum = Eigen::Vector3d::Zero(), dt_sum = Eigen::Vector3d::Zero();
  int n = 1;
  for (const PipelineResult& r : others) {
    double best = std::numeric_limits<double>::infinity();
    Eigen::Vector3d w_best = Eigen::Vector3d::Zero(), dt_best = Eigen::Vector3d::Zero();
    for (const ObjectEstimate& b : r.objects) {
      if (!b.ok || b.detection.class_id != a.detection.class_id) continue;
      const Eigen::Matrix3d R_b = b.reg.T_cam_obj.linear();
      const Eigen::Vector3d t_b = b.reg.T_cam_obj.translation();
      if ((t_b - t_a).norm() > max_shift_mm) continue;
      for (const metrics::SymTransform& sym : syms) {
        // Eigen's angle-axis goes through a quaternion: an identity turn gives 0, not acos's ~1e-8.
        const Eigen::AngleAxisd turn(Eigen::Matrix3d(R_a.transpose() * R_b * sym.R));
        if (turn.angle() >= best) continue;
        best = turn.angle();
        w_best = turn.angle() * turn.axis();
        dt_best = R_b * sym.t + t_b - t_a;
      }
    }
    if (!(best <= max_turn_deg * M_PI / 180)) continue;  // none near, or another answer
    w_sum += w_best;
    dt_sum += dt_best;
    ++n;
  }
  if (used) *used = n;
  ObjectEstimate out = a;
  const Eigen::Vector3d w = w_sum / n;
  if (w.norm() > 0) out.reg.T_cam_obj.linear() = R_a * Eigen::AngleAxisd(w.norm(), w / w.norm()).toRotationMatrix();
  out.reg.T_cam_obj.translation() = t_a + dt_sum / n;
  return out;
}

}  // namespace binpick
