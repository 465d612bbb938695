#include "bench/metrics/pose_error.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace binpick::metrics {

std::vector<SymTransform> symmetry_transforms(const Symmetries& syms, double max_sym_disc_step) {
  std::vector<SymTransform> disc = {SymTransform{}};
  for (const Eigen::Matrix4d& T : syms.discrete) disc.push_back({T.topLeftCorner<3, 3>(), T.topRightCorner<3, 1>()});
  std::vector<SymTransform> cont;
  for (const ContinuousSymmetry& c : syms.continuous) {
    const int steps = static_cast<int>(std::ceil(M_PI / max_sym_disc_step));
    for (int i = 0; i < steps; ++i) {  // from the zero rotation, as bop_toolkit (see the header)
      const Eigen::Matrix3d R = Eigen::AngleAxisd(i * 2 * M_PI / steps, c.axis.normalized()).toRotationMatrix();
      cont.push_back({R, -R * c.offset_mm + c.offset_mm});
    }
  }
  if (cont.empty()) return disc;
  std::vector<SymTransform> out;
  for (const auto& d : disc)
    for (const auto& c : cont) out.push_back({c.R * d.R, c.R * d.t + c.t});
  return out;
}

double te(const Eigen::Vector3d& t_est, const Eigen::Vector3d& t_gt) { return (t_est - t_gt).norm(); }

double re(const Eigen::Matrix3d& R_est, const Eigen::Matrix3d& R_gt) {
  const double c = ((R_est * R_gt.transpose()).trace() - 1) / 2;
  return std::acos(std::clamp(c, -1.0, 1.0));
}

double re_sym(const Eigen::Matrix3d& R_est, const Eigen::Matrix3d& R_gt, const std::vector<SymTransform>& syms) {
  double best = std::numeric_limits<double>::infinity();
  for (const auto& s : syms) best = std::min(best, re(R_est, R_gt * s.R));
  return best;
}

double te_sym(const Eigen::Matrix3d& R_est, const Eigen::Vector3d& t_est, const Eigen::Matrix3d& R_gt,
              const Eigen::Vector3d& t_gt, const std::vector<SymTransform>& syms) {
  double best_re = std::numeric_limits<double>::infinity(), best_te = 0;
  for (const auto& s : syms) {
    const double r = re(R_est, R_gt * s.R);
    if (r < best_re) best_re = r, best_te = te(t_est, R_gt * s.t + t_gt);
  }
  return best_te;
}

double add(const Eigen::Matrix3d& R_est, const Eigen::Vector3d& t_est, const Eigen::Matrix3d& R_gt,
           const Eigen::Vector3d& t_gt, const Points& pts) {
  double sum = 0;
  for (const auto& p : pts) sum += ((R_est * p + t_est) - (R_gt * p + t_gt)).norm();
  return pts.empty() ? 0 : sum / pts.size();
}

double adds(const Eigen::Matrix3d& R_est, const Eigen::Vector3d& t_est, const Eigen::Matrix3d& R_gt,
            const Eigen::Vector3d& t_gt, const Points& pts) {
  Points est(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) est[i] = R_est * pts[i] + t_est;
  double sum = 0;
  for (const auto& p : pts) {  // brute force: model vertex counts are small
    const Eigen::Vector3d g = R_gt * p + t_gt;
    double best = std::numeric_limits<double>::infinity();
    for (const auto& e : est) best = std::min(best, (g - e).squaredNorm());
    sum += std::sqrt(best);
  }
  return pts.empty() ? 0 : sum / pts.size();
}

double mssd(const Eigen::Matrix3d& R_est, const Eigen::Vector3d& t_est, const Eigen::Matrix3d& R_gt,
            const Eigen::Vector3d& t_gt, const Points& pts, const std::vector<SymTransform>& syms) {
  double best = std::numeric_limits<double>::infinity();
  for (const auto& s : syms) {
    const Eigen::Matrix3d R = R_gt * s.R;
    const Eigen::Vector3d t = R_gt * s.t + t_gt;
    double worst = 0;
    for (const auto& p : pts) {
      worst = std::max(worst, ((R_est * p + t_est) - (R * p + t)).squaredNorm());
      if (worst >= best * best) break;  // cannot beat the best symmetry
    }
    best = std::min(best, std::sqrt(worst));
  }
  return best;
}

namespace {
Eigen::Vector2d project(const Eigen::Matrix3d& K, const Eigen::Vector3d& p) {
  const Eigen::Vector3d q = K * p;
  return q.head<2>() / q.z();
}
}  // namespace

double mspd(const Eigen::Matrix3d& R_est, const Eigen::Vector3d& t_est, const Eigen::Matrix3d& R_gt,
            const Eigen::Vector3d& t_gt, const Eigen::Matrix3d& K, const Points& pts,
            const std::vector<SymTransform>& syms) {
  std::vector<Eigen::Vector2d> est(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) est[i] = project(K, R_est * pts[i] + t_est);
  double best = std::numeric_limits<double>::infinity();
  for (const auto& s : syms) {
    const Eigen::Matrix3d R = R_gt * s.R;
    const Eigen::Vector3d t = R_gt * s.t + t_gt;
    double worst = 0;
    for (size_t i = 0; i < pts.size() && worst < best * best; ++i)
      worst = std::max(worst, (est[i] - project(K, R * pts[i] + t)).squaredNorm());
    best = std::min(best, std::sqrt(worst));
  }
  return best;
}

DepthImage render_depth(const Mesh& mesh, const Eigen::Matrix3d& R, const Eigen::Vector3d& t, const Eigen::Matrix3d& K,
                        int width, int height) {
  return render_depth(mesh, R, t, [&K](const Eigen::Vector3d& p) { return project(K, p); }, width, height);
}

DepthImage render_depth(const Mesh& mesh, const Eigen::Matrix3d& R, const Eigen::Vector3d& t, const Projector& project,
                        int width, int height) {
  DepthImage img{width, height, std::vector<float>(static_cast<size_t>(width) * height, 0.f)};
  std::vector<Eigen::Vector3d> pc(mesh.vertices.size());
  for (size_t i = 0; i < pc.size(); ++i) pc[i] = R * mesh.vertices[i] + t;
  for (const Eigen::Vector3i& f : mesh.faces) {
    const Eigen::Vector3d &a = pc[f[0]], &b = pc[f[1]], &c = pc[f[2]];
    if (a.z() <= 0 || b.z() <= 0 || c.z() <= 0) continue;  // behind the camera: not in a bin scene
    const Eigen::Vector2d pa = project(a), pb = project(b), pc2 = project(c);
    const double area = (pb - pa).x() * (pc2 - pa).y() - (pb - pa).y() * (pc2 - pa).x();
    if (std::abs(area) < 1e-12) continue;
    const int u0 = std::max(0, static_cast<int>(std::floor(std::min({pa.x(), pb.x(), pc2.x()})))),
              u1 = std::min(width - 1, static_cast<int>(std::ceil(std::max({pa.x(), pb.x(), pc2.x()})))),
              v0 = std::max(0, static_cast<int>(std::floor(std::min({pa.y(), pb.y(), pc2.y()})))),
              v1 = std::min(height - 1, static_cast<int>(std::ceil(std::max({pa.y(), pb.y(), pc2.y()}))));
    for (int v = v0; v <= v1; ++v)
      for (int u = u0; u <= u1; ++u) {
        const Eigen::Vector2d p(u, v);  // pixel centres at integer coordinates (OpenCV / BOP K)
        const double w0 = ((pb - p).x() * (pc2 - p).y() - (pb - p).y() * (pc2 - p).x()) / area;
        const double w1 = ((pc2 - p).x() * (pa - p).y() - (pc2 - p).y() * (pa - p).x()) / area;
        const double w2 = 1 - w0 - w1;
        if (w0 < 0 || w1 < 0 || w2 < 0) continue;
        // Perspective-correct depth: 1/z is linear in the image.
        const float z = static_cast<float>(1.0 / (w0 / a.z() + w1 / b.z() + w2 / c.z()));
        float& dst = img.z[static_cast<size_t>(v) * width + u];
        if (dst == 0 || z < dst) dst = z;
        if (img.u1 < img.u0) img.u0 = img.u1 = u, img.v0 = img.v1 = v;
        img.u0 = std::min(img.u0, u), img.u1 = std::max(img.u1, u);
        img.v0 = std::min(img.v0, v), img.v1 = std::max(img.v1, v);
      }
  }
  return img;
}

std::vector<double> vsd(const Eigen::Matrix3d& R_est, const Eigen::Vector3d& t_est, const Eigen::Matrix3d& R_gt,
                        const Eigen::Vector3d& t_gt, const DepthImage& depth_test, const Eigen::Matrix3d& K,
                        const Mesh& mesh, double delta_mm, const std::vector<double>& taus_mm) {
  const int W = depth_test.width, H = depth_test.height;
  return vsd(render_depth(mesh, R_est, t_est, K, W, H), render_depth(mesh, R_gt, t_gt, K, W, H), depth_test, K,
             delta_mm, taus_mm);
}

std::vector<double> vsd(const DepthImage& est, const DepthImage& gt, const DepthImage& depth_test,
                        const Eigen::Matrix3d& K, double delta_mm, const std::vector<double>& taus_mm) {
  const Eigen::Matrix3d Ki = K.inverse();
  // bop_toolkit compares distances along the ray (depth_im_to_dist_im), not Z.
  const auto dist = [&](int u, int v, double z) { return z * (Ki * Eigen::Vector3d(u, v, 1)).norm(); };
  size_t union_count = 0, inter_count = 0;
  std::vector<double> diffs;
  // Only the union of the two renders' boxes can hold a visible pixel.
  const bool ge = gt.u1 >= gt.u0, ee = est.u1 >= est.u0;
  const int u0 = std::min(ge ? gt.u0 : est.u0, ee ? est.u0 : gt.u0), u1 = std::max(gt.u1, est.u1);
  const int v0 = std::min(ge ? gt.v0 : est.v0, ee ? est.v0 : gt.v0), v1 = std::max(gt.v1, est.v1);
  for (int v = v0; v <= v1; ++v)
    for (int u = u0; u <= u1; ++u) {
      const double zt = depth_test.at(u, v), zg = gt.at(u, v), ze = est.at(u, v);
      if (zg <= 0 && ze <= 0) continue;
      const double dt = dist(u, v, zt), dg = dist(u, v, zg), de = dist(u, v, ze);
      // bop19 visibility masks (bop_toolkit visibility.py).
      const bool visib_gt = zg > 0 && (dg - dt <= delta_mm || zt == 0);
      const bool visib_est = (ze > 0 && (de - dt <= delta_mm || zt == 0)) || (visib_gt && ze > 0);
      if (!(visib_gt || visib_est)) continue;
      ++union_count;
      if (visib_gt && visib_est) {
        ++inter_count;
        diffs.push_back(std::abs(dg - de));
      }
    }
  std::vector<double> errors;
  for (const double tau : taus_mm) {
    if (union_count == 0) {
      errors.push_back(1.0);
      continue;
    }
    const size_t costs = std::count_if(diffs.begin(), diffs.end(), [&](double d) { return d >= tau; });
    errors.push_back(static_cast<double>(costs + (union_count - inter_count)) / union_count);
  }
  return errors;
}

Points model_points(const Mesh& mesh) { return mesh.vertices; }

}  // namespace binpick::metrics
