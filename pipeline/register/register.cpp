// PCL (and nanoflann) appear only in this file and pipeline/geometry.
#include "pipeline/register/register.hpp"

#include <pcl/point_types.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/transformation_estimation_svd.h>
#include <pcl/search/kdtree.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>
#include <nanoflann.hpp>
#include <opencv2/imgproc.hpp>

#include "pipeline/types/error.hpp"
#include "pipeline/types/rng.hpp"
#include "pipeline/types/triangle.hpp"

namespace binpick {
namespace {

struct CloudAdaptor {
  const PointCloud* pts;
  size_t kdtree_get_point_count() const { return pts->size(); }
  float kdtree_get_pt(size_t i, size_t dim) const { return (*pts)[i][static_cast<int>(dim)]; }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const { return false; }
};
using KdTree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, CloudAdaptor>, CloudAdaptor, 3>;

// Exposes the iteration count PCL keeps protected.
template <class Base>
struct CountingIcp : Base {
  int iterations() const { return this->nr_iterations_; }
};

// The silhouette likelihood's table (Registrar::Impl::silhouette_nll): the
// signed distance to the edge over [-kSilD, kSilD] mm in kSilStep steps, the
// top-face probability in 1 / kSilW steps, the cost capped at -log(1e-3).
constexpr double kSilD = 12, kSilStep = 0.05, kSilCap = 6.9;
constexpr size_t kSilNd = static_cast<size_t>(2 * kSilD / kSilStep) + 1;
constexpr int kSilW = 16;

Isometry3 exp_se3(const Eigen::Matrix<double, 6, 1>& x) {
  Isometry3 T = Isometry3::Identity();
  const Eigen::Vector3d w = x.head<3>();
  const double a = w.norm();
  if (a > 1e-12) T.linear() = Eigen::AngleAxisd(a, w / a).toRotationMatrix();
  T.translation() = x.tail<3>();
  return T;
}

// Closest-point map: for each voxel of the model's box (plus a margin), the
// model point nearest to the voxel centre. A lookup replaces a kd-tree query
// in the fast path; the point-to-plane residual does not care which point of
// the face is taken, only which face.
struct ClosestPointGrid {
  static constexpr float kVoxelMm = 1.0f, kMarginMm = 10.0f;
  Eigen::Vector3f origin = Eigen::Vector3f::Zero();
  int nx = 0, ny = 0, nz = 0;
  std::vector<int32_t> index;
  // The same model point and its normal, stored by voxel: one memory access
  // per lookup instead of three (voxel, point, normal).
  struct Cell {
    Eigen::Vector3f p, n;
  };
  std::vector<Cell> cells;

  long voxel(const Eigen::Vector3f& q) const {
    const Eigen::Vector3f g = (q - origin) / kVoxelMm;
    const int x = static_cast<int>(std::floor(g.x())), y = static_cast<int>(std::floor(g.y())),
              z = static_cast<int>(std::floor(g.z()));
    if (x < 0 || y < 0 || z < 0 || x >= nx || y >= ny || z >= nz) return -1;
    return (static_cast<long>(z) * ny + y) * nx + x;
  }
  int32_t lookup(const Eigen::Vector3f& q) const {
    const long v = voxel(q);
    return v < 0 ? -1 : index[static_cast<size_t>(v)];
  }
  const Cell* cell(const Eigen::Vector3f& q) const {
    const long v = voxel(q);
    return v < 0 || cells.empty() ? nullptr : &cells[static_cast<size_t>(v)];
  }
};

}  // namespace

ModelCloud make_model_cloud(const ObjectModel& model, int n, uint64_t seed) {
  const Mesh& m = model.mesh;
  if (m.faces.empty()) throw make_error(model.mesh_path.string(), "model mesh is empty", "");
  std::vector<double> cum;
  double total = 0;
  for (const auto& f : m.faces) {
    total += 0.5 * (m.vertices[f[1]] - m.vertices[f[0]]).cross(m.vertices[f[2]] - m.vertices[f[0]]).norm();
    cum.push_back(total);
  }
  ModelCloud c;
  for (const auto& f : m.faces)
    c.triangles.push_back({m.vertices[f[0]].cast<float>(), m.vertices[f[1]].cast<float>(), m.vertices[f[2]].cast<float>()});
  Rng rng(seed);
  for (int i = 0; i < n; ++i) {
    const size_t t = std::lower_bound(cum.begin(), cum.end(), rng.uniform() * total) - cum.begin();
    const size_t ti = std::min(t, m.faces.size() - 1);
    const auto& f = m.faces[ti];
    const Eigen::Vector3d a = m.vertices[f[0]], b = m.vertices[f[1]], cc = m.vertices[f[2]];
    const double r1 = std::sqrt(rng.uniform()), r2 = rng.uniform();
    c.points.push_back(((1 - r1) * a + r1 * (1 - r2) * b + r1 * r2 * cc).cast<float>());
    c.normals.push_back((b - a).cross(cc - a).normalized().cast<float>());
    c.sample_triangle.push_back(static_cast<int32_t>(ti));
  }
  c.top_z_mm = static_cast<float>(mesh_bbox(m).max().z());
  c.bottom_z_mm = static_cast<float>(mesh_bbox(m).min().z());
  {  // The top face's area centroid, from its triangles (exact: a symmetric mesh gives 0 to rounding).
    double area = 0;
    Eigen::Vector2d moment = Eigen::Vector2d::Zero();
    for (const auto& f : m.faces) {
      const Eigen::Vector3d a = m.vertices[f[0]], b = m.vertices[f[1]], cc = m.vertices[f[2]];
      const Eigen::Vector3d n = (b - a).cross(cc - a);
      const double ar = 0.5 * n.norm();
      if (ar <= 0 || std::abs(n.z()) < 0.9 * n.norm() || std::min({a.z(), b.z(), cc.z()}) < c.top_z_mm - 0.3) continue;
      area += ar;
      moment += ar * (a + b + cc).head<2>() / 3;
    }
    if (area > 0) c.top_centroid_mm = moment / area;
    // Below a micrometre it is rounding: kept at 0, so a symmetric part's poses stay bit for bit.
    if (c.top_centroid_mm.norm() < 1e-3) c.top_centroid_mm.setZero();
  }
  {  // Top-face footprint: samples on the top face, rasterised, closed, distance-transformed.
    const auto box = mesh_bbox(m);
    const float cell = c.footprint_cell_mm, margin = 8.0f;  // > 2 sigma of the edge jitter
    c.footprint_origin = box.min().head<2>().cast<float>() - Eigen::Vector2f::Constant(margin);
    const int w = static_cast<int>(std::ceil((box.sizes().x() + 2 * margin) / cell));
    const int h = static_cast<int>(std::ceil((box.sizes().y() + 2 * margin) / cell));
    cv::Mat mask(h, w, CV_8U, cv::Scalar(0));
    for (size_t i = 0; i < c.points.size(); ++i) {
      if (c.points[i].z() < c.top_z_mm - 0.3f || c.normals[i].z() < 0.9f) continue;
      const Eigen::Vector2f g = (c.points[i].head<2>() - c.footprint_origin) / cell;
      const int x = static_cast<int>(g.x()), y = static_cast<int>(g.y());
      if (x >= 0 && y >= 0 && x < w && y < h) mask.at<uchar>(y, x) = 255;
    }
    cv::morphologyEx(mask, mask, cv::MORPH_CLOSE, cv::getStructuringElement(cv::MORPH_ELLIPSE, {5, 5}));
    cv::Mat inside, outside, not_mask = 255 - mask;
    cv::distanceTransform(mask, inside, cv::DIST_L2, 3);
    cv::distanceTransform(not_mask, outside, cv::DIST_L2, 3);
    c.footprint_sdf = (outside - inside) * cell;
  }
  // In-plane symmetry period: the smallest rotation about z among the symmetries.
  c.symmetry_period_rad = 2 * M_PI;
  for (const auto& s : model.symmetries.continuous)
    if (std::abs(std::abs(s.axis.normalized().z()) - 1) < 1e-6) c.symmetry_period_rad = 0;
  for (const auto& T : model.symmetries.discrete)
    if (c.symmetry_period_rad > 0 && std::abs(T(2, 2) - 1) < 1e-6) {
      const double ang = std::abs(std::atan2(T(1, 0), T(0, 0)));
      if (ang > 1e-6) c.symmetry_period_rad = std::min(c.symmetry_period_rad, ang);
    }
  return c;
}

double top_face_area_mm2(const ModelCloud& c) {
  if (c.footprint_sdf.empty()) return 0;
  return cv::countNonZero(c.footprint_sdf < 0) * double(c.footprint_cell_mm) * c.footprint_cell_mm;
}

double top_face_diagonal_mm(const ModelCloud& c) {
  if (c.footprint_sdf.empty()) return 0;
  const cv::Rect b = cv::boundingRect(c.footprint_sdf < 0);
  return std::hypot(b.width, b.height) * c.footprint_cell_mm;
}

double top_face_width_mm(const ModelCloud& c) {
  if (c.footprint_sdf.empty()) return 0;
  const cv::Rect b = cv::boundingRect(c.footprint_sdf < 0);
  return std::min(b.width, b.height) * c.footprint_cell_mm;
}

struct Registrar::Impl {
  ModelCloud model;
  CloudAdaptor adaptor;
  std::unique_ptr<KdTree> tree;
  ClosestPointGrid grid;
  pcl::PointCloud<pcl::PointXYZ>::Ptr pcl_model{new pcl::PointCloud<pcl::PointXYZ>};
  pcl::search::KdTree<pcl::PointXYZ>::Ptr pcl_tree{new pcl::search::KdTree<pcl::PointXYZ>};
  pcl::PointCloud<pcl::PointNormal>::Ptr pcl_model_n{new pcl::PointCloud<pcl::PointNormal>};
  pcl::search::KdTree<pcl::PointNormal>::Ptr pcl_tree_n{new pcl::search::KdTree<pcl::PointNormal>};

  // The model point nearest to q (exact). The closest-point map's point
  // for q's voxel is near it, so its distance bounds the kd-tree search
  // from the start and prunes most of the tree. It is computed as
  // nanoflann's L2 metric does (same float operations, same order), so the
  // distance found is bit-identical to an unbounded search's.
  size_t nearest(const Eigen::Vector3f& q, float& d2) const {
    size_t idx = 0;
    nanoflann::KNNResultSet<float> rs(1);
    rs.init(&idx, &d2);
    const int32_t g = grid.index.empty() ? -1 : grid.lookup(q);
    if (g >= 0) {  // count stays 0: the bound is kept unless a nearer point is found
      const Eigen::Vector3f& m = model.points[static_cast<size_t>(g)];
      const float dx = q.x() - m.x(), dy = q.y() - m.y(), dz = q.z() - m.z();
      float bound = dx * dx;
      bound += dy * dy;
      bound += dz * dz;
      idx = static_cast<size_t>(g);
      d2 = bound;
    }
    tree->findNeighbors(rs, q.data(), nanoflann::SearchParams(10));
    return idx;
  }

  // The point of the model's surface closest to q: on the triangles of its
  // nearest samples (near an edge the nearest sample can lie on the other
  // face).
  Eigen::Vector3f closest_on_surface(const Eigen::Vector3f& q) const {
    constexpr size_t kK = 8;
    size_t idx[kK];
    float d2[kK];
    nanoflann::KNNResultSet<float> rs(kK);
    rs.init(idx, d2);
    tree->findNeighbors(rs, q.data(), nanoflann::SearchParams(10));
    Eigen::Vector3f best = model.points[idx[0]];
    float best_d2 = std::numeric_limits<float>::infinity();
    int32_t tried[kK];
    size_t n_tried = 0;
    for (size_t i = 0; i < rs.size(); ++i) {
      const int32_t t = model.sample_triangle[idx[i]];
      if (std::find(tried, tried + n_tried, t) != tried + n_tried) continue;
      tried[n_tried++] = t;
      const auto& tri = model.triangles[static_cast<size_t>(t)];
      const Eigen::Vector3f c = closest_on_triangle(q, tri[0], tri[1], tri[2]);
      const float d = (c - q).squaredNorm();
      if (d < best_d2) best_d2 = d, best = c;
    }
    return best;
  }

  // Besl and McKay's ICP: point-to-point, each scene point paired with the
  // closest point of the model's surface (its triangles) rather than of its
  // samples, each step solved by PCL's SVD estimator (the one
  // pcl::IterativeClosestPoint uses). With samples, a top-face point keeps
  // its nearest sample, and the few side-wall points cannot pull the pose
  // further than about sample spacing x (top points / side points): 1.7-3.0
  // deg off on exact hex points with 150k samples. Point-to-point moves
  // along a face by a few percent of the remaining error per step, so each
  // step is then doubled while the cost falls (a line search along it).
  Isometry3 exact_icp(const PointCloud& scene, Isometry3 T, const RegisterParams& p, int& its) const {
    const double max2 = p.max_correspondence_mm * p.max_correspondence_mm;
    pcl::PointCloud<pcl::PointXYZ> src, tgt;
    // Truncated cost at T_; with `fill`, its pairs (within max_correspondence).
    const auto pair_up = [&](const Isometry3& T_, bool fill) {
      const Eigen::Matrix3f R = T_.linear().cast<float>();
      const Eigen::Vector3f t = T_.translation().cast<float>();
      if (fill) src.clear(), tgt.clear();
      double cost = 0;
      for (const auto& s : scene) {
        const Eigen::Vector3f q = R * s + t, c = closest_on_surface(q);
        const double d2 = (c - q).squaredNorm();
        cost += std::min(d2, max2);
        if (!fill || d2 > max2) continue;
        src.push_back(pcl::PointXYZ(q.x(), q.y(), q.z()));
        tgt.push_back(pcl::PointXYZ(c.x(), c.y(), c.z()));
      }
      return cost;
    };
    const pcl::registration::TransformationEstimationSVD<pcl::PointXYZ, pcl::PointXYZ, double> svd;
    pair_up(T, true);
    for (its = 0; its < p.exact_iterations && src.size() >= 3; ++its) {
      Eigen::Matrix4d D;
      svd.estimateRigidTransformation(src, tgt, D);
      Isometry3 step = Isometry3::Identity();
      step.matrix() = D;
      const Eigen::AngleAxisd aa(step.linear());
      Eigen::Matrix<double, 6, 1> x;
      x << aa.angle() * aa.axis(), step.translation();
      Isometry3 next = step * T;
      double next_cost = pair_up(next, false);
      for (double lambda = 2; lambda <= 1024; lambda *= 2) {
        const Isometry3 further = exp_se3(x * (lambda - 1)) * next;
        const double c = pair_up(further, false);
        if (!(c < next_cost)) break;
        next = further, next_cost = c;
      }
      // Done when a step moves the points less than convergence_mm (the
      // rotation's move counted at a 30 mm radius).
      const bool small = step.translation().norm() < p.convergence_mm && aa.angle() * 30 < p.convergence_mm;
      T = next;
      pair_up(T, true);
      if (small) break;
    }
    return T;
  }

  // Truncated mean squared distance (lower is better), fitness and inlier RMSE
  // of scene points mapped into the object frame.
  double score(const PointCloud& scene, const Isometry3& T_obj_cam, double max_d, double& fitness, double& rmse) const {
    double trunc = 0, sq = 0;
    int in = 0;
    const Eigen::Matrix3f R = T_obj_cam.linear().cast<float>();
    const Eigen::Vector3f t = T_obj_cam.translation().cast<float>();
    for (const auto& p : scene) {
      float d2;
      nearest(R * p + t, d2);
      trunc += std::min<double>(d2, max_d * max_d);
      if (d2 <= max_d * max_d) {
        sq += d2;
        ++in;
      }
    }
    fitness = scene.empty() ? 0 : double(in) / scene.size();
    rmse = in ? std::sqrt(sq / in) : 0;
    return scene.empty() ? 0 : trunc / scene.size();
  }

  // Signed distance (mm, < 0 inside) of object-frame xy to the top face;
  // outside the map (beyond its margin) kBeyondMarginMm.
  static constexpr float kBeyondMarginMm = 8.0f;
  // The footprint map's cell of object-frame xy; false outside the map.
  bool footprint_cell(double qx, double qy, int& x, int& y) const {
    const cv::Mat& f = model.footprint_sdf;
    x = static_cast<int>((qx - model.footprint_origin.x()) / model.footprint_cell_mm);
    y = static_cast<int>((qy - model.footprint_origin.y()) / model.footprint_cell_mm);
    return x >= 0 && y >= 0 && x < f.cols && y < f.rows;
  }
  float footprint_distance(const Eigen::Vector3d& q) const {
    int x, y;
    return footprint_cell(q.x(), q.y(), x, y) ? model.footprint_sdf.at<float>(y, x) : kBeyondMarginMm;
  }

  float footprint_distance(const Eigen::Vector2d& q) const {
    return footprint_distance(Eigen::Vector3d(q.x(), q.y(), 0));
  }

  // The silhouette likelihood's table: -log(w Phi(-d / sigma) + (1 - w)
  // Phi(d / sigma)) over d in [-kSilD, kSilD] mm (kSilStep apart, row per w
  // in 1 / kSilW steps), capped. Built once per sigma and shared, not on
  // every call (8k logs); with the per-cell columns below, BM_Pose Fast hex
  // went from 2.16-2.30 to 1.68 ms (alternating runs).
  std::shared_ptr<const std::vector<float>> silhouette_nll(double sigma_mm) const {
    const std::lock_guard<std::mutex> lock(nll_mutex);
    if (!nll_table || nll_sigma != sigma_mm) {
      auto t = std::make_shared<std::vector<float>>(kSilNd * (kSilW + 1));
      for (size_t i = 0; i < kSilNd; ++i) {
        const double d = -kSilD + i * kSilStep, pin = 0.5 * std::erfc(d / (sigma_mm * std::sqrt(2.0)));
        for (int w = 0; w <= kSilW; ++w)
          (*t)[w * kSilNd + i] =
              static_cast<float>(std::min(kSilCap, -std::log(w * pin / kSilW + (kSilW - w) * (1 - pin) / kSilW)));
      }
      nll_table = std::move(t);
      nll_sigma = sigma_mm;
    }
    return nll_table;
  }

  // The table column of footprint_distance(q): the cell's distance rounded
  // to the table's step, precomputed per cell (footprint_column), so the
  // silhouette's inner loop does one lookup per point.
  size_t footprint_column_of(const Eigen::Vector2d& q) const {
    int x, y;
    return footprint_cell(q.x(), q.y(), x, y) ? footprint_column[static_cast<size_t>(y) * model.footprint_sdf.cols + x]
                                              : footprint_outside_column;
  }
  static size_t silhouette_column(double d) {
    return static_cast<size_t>(std::clamp((d + kSilD) / kSilStep, 0.0, double(kSilNd - 1)) + 0.5);
  }
  std::vector<uint16_t> footprint_column;  // per footprint_sdf cell, row-major
  size_t footprint_outside_column = 0;
  mutable std::mutex nll_mutex;
  mutable std::shared_ptr<const std::vector<float>> nll_table;
  mutable double nll_sigma = 0;

  // The in-plane pose (angle about the object's own z axis when the
  // symmetry is discrete, and the shift in its xy plane) that best explains
  // the silhouette. Every region point's ray crosses the top face's plane
  // somewhere: inside the footprint if the point is on the top face, outside
  // if it is deeper (it would have hit the object). With the sensor's edge
  // jitter (sigma, mm) a pixel at signed distance d from the edge sees the
  // top face with probability Phi(-d / sigma). Which surface a point is on
  // is itself uncertain: its depth r below the top face is ~N(0, s) on the
  // top face and ~N(h, s) (or deeper) on what the object rests on (h: the
  // object's height, s: the ICP inlier RMSE), so it is on the top face with
  // probability w(r), a logistic in r centred on h / 2. The penalty is the
  // negative log likelihood -log(w Phi(-d/sigma) + (1 - w) Phi(d/sigma)),
  // capped so that a few stray points cannot dominate. A point halfway down
  // the step (a mixed pixel, or axial noise on the floor beside a lying
  // ring) then tells little either way, instead of being forced to one side
  // by delta (hex paper benchmark, 149 picks: 127 TP against 118 with the
  // plane stage's hard split; a lone ring on the floor: 10 against 20 of
  // 100 seeded views more than 10 deg off, tests/register_test.cpp). The
  // angle is searched over the whole symmetry period (noisy hex rings come
  // out of ICP up to ~30 deg off), coarse to fine, jointly with the shift.
  // sigma <= 0 (a sensor without edge jitter): the hinge near the ICP pose,
  // on the plane stage's split.
  // A move M (rotation about z, shift in xy) keeps the plane z = top_z, so
  // every point's footprint coordinates are computed once and only moved in
  // 2D: q' = R(a)^T (q - t).
  // spread_deg (discrete symmetry only): the circular standard deviation of
  // the angle under this likelihood at the chosen shift, over the period.
  // The points: `top` and `deeper` (the plane stage's split), `doubtful`
  // (SilhouetteEvidence; likelihood only), and `background` (the IR's bin:
  // outside the footprint, w = 0, whatever their depth).
  Isometry3 refine_in_plane(const PointCloud& top, const PointCloud& deeper, const PointCloud& doubtful,
                            const PointCloud& background, double doubtful_trust, const Isometry3& T_cam_obj,
                            bool angle, double sigma_mm, double rmse_mm, double coarse_shift_mm,
                            double* spread_deg) const {
    const Isometry3 T_obj_cam = T_cam_obj.inverse();
    const Eigen::Vector3d c = T_obj_cam.translation();  // the camera in the object frame
    // sigma > 0: the capped negative log likelihood; sigma <= 0 (sharp
    // edges): the hinge, mean mm on the wrong side of the edge.
    const bool likelihood = sigma_mm > 0;
    // Each point: where its ray crosses the top face's plane, and how likely
    // it is to lie on the top face (w = 1: inside evidence, w = 0: outside).
    struct SilPoint {
      Eigen::Vector2d q;
      int w;  // P(top face) in 1 / kW steps
    };
    constexpr int kW = kSilW;
    std::vector<SilPoint> pts;
    const double h = std::max(1.0, double(model.top_z_mm - model.bottom_z_mm));
    const double sz = std::max(0.7, rmse_mm);
    const auto add = [&](const Eigen::Vector3f& p_cam, bool selected) {
      const Eigen::Vector3d x = T_obj_cam * p_cam.cast<double>(), dir = x - c;
      if (!likelihood && selected) {  // sharp edges: the plane stage's split, top-face points as they are
        pts.push_back({x.head<2>(), kW});
        return;
      }
      if (std::abs(dir.z()) < 1e-9) return;
      const double lambda = (model.top_z_mm - c.z()) / dir.z();
      if (!(lambda > 0 && lambda < (likelihood ? 1.2 : 1.0))) return;
      int w = 0;
      if (likelihood) {
        const double r = std::min<double>(model.top_z_mm - x.z(), h);   // depth below the top face
        const double lr = (r * r - (r - h) * (r - h)) / (2 * sz * sz);  // log p(r | below) - log p(r | top)
        w = static_cast<int>(std::lround(kW / (1 + std::exp(std::clamp(lr, -50.0, 50.0)))));
      }
      pts.push_back({(c + lambda * dir).head<2>(), w});
    };
    // Every point. (It took every second of the plane stage's K = 400 of
    // each before; with every point, and on rebox passes the whole box and
    // the ring around it, the hex paper benchmark on held-out seeds 9-12
    // went from 530 to 543 TP of 598; bench/experiments/NOTES.md, "The silhouette's ring".)
    for (const auto& p : top) add(p, true);
    const size_t n_top = pts.size();
    if (likelihood)
      for (const auto& p : doubtful) {
        const size_t before = pts.size();
        add(p, true);
        if (pts.size() > before) pts.back().w = static_cast<int>(std::lround(kW / 2.0 + (pts.back().w - kW / 2.0) * doubtful_trust));
      }
    for (const auto& p : deeper) add(p, false);
    for (const auto& p : background) {
      const size_t before = pts.size();
      add(p, false);
      if (pts.size() > before) pts.back().w = 0;
    }
    const size_t n = pts.size();
    if (n == 0) return T_cam_obj;
    const std::shared_ptr<const std::vector<float>> table = likelihood ? silhouette_nll(sigma_mm) : nullptr;
    const float* nll = likelihood ? table->data() : nullptr;
    // The angle turns the footprint about the top face's centroid, which the
    // points fix, not about the origin (the same for the rings).
    const Eigen::Vector2d& pivot = model.top_centroid_mm;
    const auto penalty = [&](double a, double dx, double dy) {
      const Eigen::Matrix2d Rt = Eigen::Rotation2Dd(a).toRotationMatrix().transpose();
      const Eigen::Vector2d t(dx, dy);
      double pen = 0;
      for (const auto& sp : pts) {
        const Eigen::Vector2d q = Rt * (sp.q - t - pivot) + pivot;
        if (likelihood) {
          pen += nll[sp.w * kSilNd + footprint_column_of(q)];
        } else {
          const float d = footprint_distance(q);
          pen += std::max(0.0f, sp.w == kW ? d : -d);
        }
      }
      return pen / n;
    };
    const double base = penalty(0, 0, 0);
    double best = base, a = 0, x = 0, y = 0;
    const bool off_axis = !pivot.isZero();
    if (off_axis && n_top > 0) {
      // Search about the top-face points' centroid: ICP slides a flat part
      // in its plane (nothing but its edges holds it there), so the pose it
      // leaves need not put the face's centroid on the points'.
      Eigen::Vector2d m = Eigen::Vector2d::Zero();
      for (size_t i = 0; i < n_top; ++i) m += pts[i].q;
      m /= double(n_top);
      x = m.x() - pivot.x(), y = m.y() - pivot.y();
    }
    const auto search = [&](double a_half, double a_step, double t_half, double t_step) {
      const double ca = a, cx = x, cy = y;
      for (double da = -a_half; da <= a_half + 1e-12; da += a_step)
        for (double dx = -t_half; dx <= t_half + 1e-12; dx += t_step)
          for (double dy = -t_half; dy <= t_half + 1e-12; dy += t_step) {
            const double pen = penalty(ca + da, cx + dx, cy + dy);
            if (pen < best - 1e-12) {
              best = pen;
              a = ca + da;
              x = cx + dx;
              y = cy + dy;
            }
          }
    };
    const double deg = M_PI / 180;
    const double period = model.symmetry_period_rad;
    if (likelihood) {
      // The whole period, 3 deg apart; for a top face off the object's axis
      // jointly with a shift of -s, 0 or +s in x and y (s =
      // RegisterParams::coarse_shift_mm).
      if (angle && period > 0)
        search(period / 2 - 3 * deg, 3 * deg, off_axis ? coarse_shift_mm : 0, std::max(coarse_shift_mm, 1e-3));
      else search(0, 1, 1.5, 0.5);
      if (angle) search(1.5 * deg, 0.5 * deg, 0.5, 0.5);
      else search(0, 1, 0.5, 0.25);
      if (angle) search(0.3 * deg, 0.1 * deg, 0.25, 0.25);
      search(0, 1, 0.1, 0.05);
      // Move only for a clear gain.
      if (!(best < base - 1e-3)) a = x = y = 0, best = base;
      if (angle && period > 0 && spread_deg) {
        // The angle's likelihood over the period (1 deg steps) at the chosen
        // shift, as weights on the circle of one period.
        double w = 0, c = 0, sn = 0;
        for (double da = -period / 2; da < period / 2 - 1e-9; da += 1 * deg) {
          const double wi = std::exp(-std::max(0.0, (penalty(a + da, x, y) - best) * n));
          const double ph = da * 2 * M_PI / period;
          w += wi, c += wi * std::cos(ph), sn += wi * std::sin(ph);
        }
        const double R = std::hypot(c, sn) / w;  // mean resultant length
        *spread_deg = std::sqrt(-2 * std::log(std::max(R, 1e-12))) * period / (2 * M_PI) / deg;
      }
      if (a == 0 && x == 0 && y == 0) return T_cam_obj;
    } else {
      // Sharp edges: the hinge is zero wherever the silhouette allows the
      // pose, so search near the ICP pose (+-10 deg) and keep it unless the
      // gain is clear.
      if (angle) search(10 * deg, 1.0 * deg, 0, 1);
      search(0, 1, 1.0, 0.5);
      if (angle) search(0.5 * deg, 0.1 * deg, 0, 1);
      search(0, 1, 0.2, 0.1);
      if (angle) search(0.1 * deg, 0.05 * deg, 0, 1);
      if (!(best < 0.9 * base - 1e-3)) return T_cam_obj;
      // The hinge is flat (to within the points' noise) over the angles the
      // pixel-quantised outline allows, and its minimum lands anywhere in
      // that interval. Take the mean angle under exp(-hinge sum / rmse) (the
      // hinge as a Laplace likelihood whose scale is a point's noise), over
      // +-5 deg of the minimum, each angle at its best shift near the
      // minimum's. On 40 seeded views of a noisy hex ring (no edge jitter)
      // more than 1 deg off: 13-20 of 40 -> 7 (with refit_axis).
      if (angle) {
        struct AtAngle {
          double a, pen, x, y;
        };
        std::vector<AtAngle> profile;
        double lowest = best;
        for (int k = -20; k <= 20; ++k) {
          AtAngle q{a + k * 0.25 * deg, std::numeric_limits<double>::infinity(), x, y};
          for (int i = -3; i <= 3; ++i)
            for (int j = -3; j <= 3; ++j) {
              const double pen = penalty(q.a, x + 0.2 * i, y + 0.2 * j);
              if (pen < q.pen) q.pen = pen, q.x = x + 0.2 * i, q.y = y + 0.2 * j;
            }
          profile.push_back(q);
          lowest = std::min(lowest, q.pen);
        }
        const double scale = std::max(0.3, rmse_mm) / static_cast<double>(n);  // in mean-hinge units
        double wsum = 0, asum = 0;
        for (const AtAngle& q : profile) {
          const double w = std::exp(-(q.pen - lowest) / scale);
          wsum += w, asum += w * q.a;
        }
        const double mean = asum / wsum;
        const AtAngle* nearest_q = &profile[0];
        for (const AtAngle& q : profile)
          if (std::abs(q.a - mean) < std::abs(nearest_q->a - mean)) nearest_q = &q;
        a = mean, x = nearest_q->x, y = nearest_q->y;
      }
    }
    Isometry3 M = Isometry3::Identity();  // q' = R(a)^T (q - t - pivot) + pivot
    M.linear() = Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    const Eigen::Vector2d shift = Eigen::Vector2d(x, y) + pivot - M.linear().topLeftCorner<2, 2>() * pivot;
    M.translation() = Eigen::Vector3d(shift.x(), shift.y(), 0);
    return T_cam_obj * M;
  }

  // The object's axis from a least-squares plane through the points on its
  // top face alone: inside the footprint (by margin_mm, at the pose's
  // in-plane position) and within gate_mm of the pose's top plane, twice
  // (the second time about the first plane). ICP's axis also answers to the
  // side walls' and the edges' points, whose nearest model face flips
  // between top and wall under noise. The pose keeps its in-plane position:
  // the centroid of those points stays where it was in the object's xy.
  Isometry3 refit_axis(const PointCloud& scene, const Isometry3& T_cam_obj, double margin_mm, double gate_mm) const {
    Isometry3 T = T_cam_obj;
    for (int pass = 0; pass < 2; ++pass) {
      const Isometry3 T_obj_cam = T.inverse();
      std::vector<Eigen::Vector3d> top;
      for (const auto& p : scene) {
        const Eigen::Vector3d q = T_obj_cam * p.cast<double>();
        if (std::abs(q.z() - model.top_z_mm) <= gate_mm && footprint_distance(q) <= -margin_mm) top.push_back(p.cast<double>());
      }
      if (top.size() < 20) return T;
      Eigen::Vector3d c = Eigen::Vector3d::Zero();
      for (const auto& p : top) c += p;
      c /= double(top.size());
      Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
      for (const auto& p : top) C += (p - c) * (p - c).transpose();
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
      Eigen::Vector3d z = es.eigenvectors().col(0);
      const Eigen::Vector3d z_old = T.linear().col(2);
      if (z.dot(z_old) < 0) z = -z;
      if (std::acos(std::min(1.0, z.dot(z_old))) > 5 * M_PI / 180) return T;  // not a refinement: keep the pose
      const Eigen::Vector3d q_old = T_obj_cam * c;
      Isometry3 Tn = Isometry3::Identity();
      Tn.linear() = Eigen::Quaterniond::FromTwoVectors(z_old, z).toRotationMatrix() * T.linear();
      Tn.translation() = c - Tn.linear() * Eigen::Vector3d(q_old.x(), q_old.y(), model.top_z_mm);
      T = Tn;
    }
    return T;
  }

  // Truncated mean squared distance through the closest-point map (the fast
  // path's choice between starts).
  double grid_score(const PointCloud& scene, const Isometry3& T_obj_cam, double max_d) const {
    double trunc = 0;
    const Eigen::Matrix3f R = T_obj_cam.linear().cast<float>();
    const Eigen::Vector3f t = T_obj_cam.translation().cast<float>();
    for (const auto& p : scene) {
      const Eigen::Vector3f q = R * p + t;
      const ClosestPointGrid::Cell* c = grid.cell(q);
      trunc += !c ? max_d * max_d : std::min<double>((q - c->p).squaredNorm(), max_d * max_d);
    }
    return scene.empty() ? 0 : trunc / scene.size();
  }

  // Point-to-plane Gauss-Newton with Levenberg-Marquardt step control: a
  // step is kept only if it lowers the truncated cost, so that switching
  // nearest neighbours on noisy points cannot cycle.
  Isometry3 fast(const PointCloud& scene, Isometry3 T, const RegisterParams& p, int max_its, bool exact, int& its,
                 bool& conv) const {
    const double max2 = p.max_correspondence_mm * p.max_correspondence_mm;
    using Mat6 = Eigen::Matrix<double, 6, 6>;
    using Vec6 = Eigen::Matrix<double, 6, 1>;
    // Cost at T (squared point-to-plane residuals, each capped at max2), and
    // optionally its normal equations.
    const auto linearize = [&](const Isometry3& T_, Mat6* H, Vec6* g, int* used) {
      const Eigen::Matrix3f R = T_.linear().cast<float>();
      const Eigen::Vector3f t = T_.translation().cast<float>();
      double cost = 0;
      for (const auto& s : scene) {
        const Eigen::Vector3f q = R * s + t;
        const Eigen::Vector3f *mp = nullptr, *mn = nullptr;  // the model point and its normal
        if (exact) {
          float d2;
          const size_t i = nearest(q, d2);
          mp = &model.points[i];
          mn = &model.normals[i];
        } else if (const ClosestPointGrid::Cell* c = grid.cell(q)) {
          mp = &c->p;
          mn = &c->n;
        }
        if (!mp || (q - *mp).squaredNorm() > max2) {
          cost += max2;
          continue;
        }
        const Eigen::Vector3d n = mn->cast<double>(), qd = q.cast<double>();
        const double r = n.dot(qd - mp->cast<double>());
        cost += std::min(r * r, max2);
        if (!H) continue;
        Vec6 J;
        J << qd.cross(n), n;
        *H += J * J.transpose();
        *g += J * r;
        ++*used;
      }
      return cost;
    };
    conv = false;
    double lambda = 1e-4;
    for (its = 1; its <= max_its; ++its) {
      Mat6 H = Mat6::Zero();
      Vec6 g = Vec6::Zero();
      int used = 0;
      const double c0 = linearize(T, &H, &g, &used);
      if (used < 6) break;
      if (model.symmetry_period_rad == 0) {
        // Continuous symmetry about the object's z: that rotation is not
        // observable, so hold it fixed (the update is in the object frame).
        H.row(2).setZero();
        H.col(2).setZero();
        H(2, 2) = 1;
        g(2) = 0;
      }
      bool stepped = false;
      for (int trial = 0; trial < 6 && !stepped; ++trial) {
        Mat6 A = H;
        A.diagonal() += lambda * (H.diagonal().array() + 1e-9 * H.trace()).matrix();
        const Vec6 dx = A.ldlt().solve(-g);
        const Isometry3 T1 = exp_se3(dx) * T;
        const double c1 = linearize(T1, nullptr, nullptr, nullptr);
        if (c1 < c0) {
          T = T1;
          lambda = std::max(lambda / 4, 1e-8);
          stepped = true;
          // Converged: a negligible step, or under 0.01 % less cost.
          if (dx.tail<3>().norm() + dx.head<3>().norm() * 50.0 < p.convergence_mm || c0 - c1 < 1e-4 * c0) conv = true;
        } else {
          lambda *= 8;
        }
      }
      if (!stepped) conv = true;  // no step lowers the cost: at a minimum
      if (conv) break;
    }
    its = std::min(its, max_its);
    return T;
  }

  Isometry3 pcl_icp(const PointCloud& scene, const Isometry3& T0, const RegisterParams& p, bool normals, int& its,
                    bool& conv) const {
    Eigen::Matrix4f guess = T0.matrix().cast<float>();
    Eigen::Matrix4f out;
    if (!normals) {
      pcl::PointCloud<pcl::PointXYZ>::Ptr src(new pcl::PointCloud<pcl::PointXYZ>);
      for (const auto& s : scene) src->push_back(pcl::PointXYZ(s.x(), s.y(), s.z()));
      CountingIcp<pcl::IterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ>> icp;
      icp.setInputSource(src);
      icp.setInputTarget(pcl_model);
      icp.setSearchMethodTarget(pcl_tree, true);  // built once per model
      icp.setMaxCorrespondenceDistance(p.max_correspondence_mm);
      icp.setMaximumIterations(p.max_iterations);
      icp.setTransformationEpsilon(p.convergence_mm * p.convergence_mm);  // PCL compares the squared step
      pcl::PointCloud<pcl::PointXYZ> aligned;
      icp.align(aligned, guess);
      out = icp.getFinalTransformation();
      conv = icp.hasConverged();
      its = icp.iterations();
    } else {
      pcl::PointCloud<pcl::PointNormal>::Ptr src(new pcl::PointCloud<pcl::PointNormal>);
      for (const auto& s : scene) {
        pcl::PointNormal q;
        q.x = s.x(); q.y = s.y(); q.z = s.z();
        q.normal_x = q.normal_y = q.normal_z = 0;
        src->push_back(q);
      }
      CountingIcp<pcl::IterativeClosestPointWithNormals<pcl::PointNormal, pcl::PointNormal>> icp;
      icp.setInputSource(src);
      icp.setInputTarget(pcl_model_n);
      icp.setSearchMethodTarget(pcl_tree_n, true);
      icp.setMaxCorrespondenceDistance(p.max_correspondence_mm);
      icp.setMaximumIterations(p.max_iterations);
      icp.setTransformationEpsilon(p.convergence_mm * p.convergence_mm);
      pcl::PointCloud<pcl::PointNormal> aligned;
      icp.align(aligned, guess);
      out = icp.getFinalTransformation();
      conv = icp.hasConverged();
      its = icp.iterations();
    }
    Isometry3 T = Isometry3::Identity();
    T.matrix() = out.cast<double>();
    // Re-orthonormalise: PCL works in float.
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(T.linear(), Eigen::ComputeFullU | Eigen::ComputeFullV);
    T.linear() = svd.matrixU() * svd.matrixV().transpose();
    return T;
  }
};

Registrar::Registrar(ModelCloud model) : impl_(std::make_unique<Impl>()) {
  Impl& s = *impl_;
  s.model = std::move(model);
  s.adaptor.pts = &s.model.points;
  // Leaf size 20: BM_Pose Fast (hex) spends 0.36 ms per pose in kd-tree
  // scoring against 0.42 ms at 10 and 0.75 ms at 4.
  s.tree = std::make_unique<KdTree>(3, s.adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(20));
  s.tree->buildIndex();
  {
    Eigen::Vector3f lo = Eigen::Vector3f::Constant(1e30f), hi = -lo;
    for (const auto& q : s.model.points) {
      lo = lo.cwiseMin(q);
      hi = hi.cwiseMax(q);
    }
    ClosestPointGrid& g = s.grid;
    g.origin = lo - Eigen::Vector3f::Constant(ClosestPointGrid::kMarginMm);
    const Eigen::Vector3f size = (hi - lo + Eigen::Vector3f::Constant(2 * ClosestPointGrid::kMarginMm)) / ClosestPointGrid::kVoxelMm;
    g.nx = static_cast<int>(std::ceil(size.x()));
    g.ny = static_cast<int>(std::ceil(size.y()));
    g.nz = static_cast<int>(std::ceil(size.z()));
    g.index.resize(static_cast<size_t>(g.nx) * g.ny * g.nz);
    for (int z = 0; z < g.nz; ++z)
      for (int y = 0; y < g.ny; ++y)
        for (int x = 0; x < g.nx; ++x) {
          const Eigen::Vector3f c = g.origin + ClosestPointGrid::kVoxelMm * Eigen::Vector3f(x + 0.5f, y + 0.5f, z + 0.5f);
          float d2;
          g.index[(static_cast<size_t>(z) * g.ny + y) * g.nx + x] = static_cast<int32_t>(s.nearest(c, d2));
        }
    g.cells.reserve(g.index.size());
    for (const int32_t i : g.index) g.cells.push_back({s.model.points[static_cast<size_t>(i)], s.model.normals[static_cast<size_t>(i)]});
  }
  if (!s.model.footprint_sdf.empty()) {
    const cv::Mat& f = s.model.footprint_sdf;
    s.footprint_column.resize(f.total());
    for (int y = 0; y < f.rows; ++y)
      for (int x = 0; x < f.cols; ++x)
        s.footprint_column[static_cast<size_t>(y) * f.cols + x] = static_cast<uint16_t>(Impl::silhouette_column(f.at<float>(y, x)));
    s.footprint_outside_column = Impl::silhouette_column(Impl::kBeyondMarginMm);
  }
  for (size_t i = 0; i < s.model.points.size(); ++i) {
    const auto& q = s.model.points[i];
    const auto& n = s.model.normals[i];
    s.pcl_model->push_back(pcl::PointXYZ(q.x(), q.y(), q.z()));
    pcl::PointNormal pn;
    pn.x = q.x(); pn.y = q.y(); pn.z = q.z();
    pn.normal_x = n.x(); pn.normal_y = n.y(); pn.normal_z = n.z();
    s.pcl_model_n->push_back(pn);
  }
  s.pcl_tree->setInputCloud(s.pcl_model);
  s.pcl_tree_n->setInputCloud(s.pcl_model_n);
}

Registrar::~Registrar() = default;
const ModelCloud& Registrar::model() const { return impl_->model; }

RegisterResult Registrar::register_points(const PointCloud& scene, const PlaneFitResult& plane,
                                          const RegisterParams& p, const Isometry3* near,
                                          const SilhouetteEvidence* evidence) const {
  RegisterResult best;
  if (scene.size() < 6 || !plane.ok) return best;  // not converged: nothing to align
  const Impl& s = *impl_;
  // Object axes from the plane: z towards the camera (against the normal).
  const Eigen::Vector3d z = -plane.normal.cast<double>().normalized();
  Eigen::Vector3d x0 = (std::abs(z.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY()).cross(z).normalized();
  if (near) {  // the given pose's x axis, in the plane
    const Eigen::Vector3d xn = near->linear().col(0) - near->linear().col(0).dot(z) * z;
    if (xn.norm() > 1e-6) x0 = xn.normalized();
  }
  const Eigen::Vector3d centre = plane.centroid.cast<double>() + plane.normal.cast<double>() * s.model.top_z_mm;
  const int starts = s.model.symmetry_period_rad > 0 && !near ? std::max(1, p.in_plane_starts) : 1;
  double best_score = std::numeric_limits<double>::infinity();
  for (int k = 0; k < starts; ++k) {
    const double yaw = s.model.symmetry_period_rad * k / starts;
    Isometry3 T_cam_obj = Isometry3::Identity();
    const Eigen::Vector3d x = Eigen::AngleAxisd(yaw, z) * x0;
    T_cam_obj.linear().col(0) = x;
    T_cam_obj.linear().col(1) = z.cross(x);
    T_cam_obj.linear().col(2) = z;
    // The points' centroid is the top face's centroid, not the object's origin.
    const Eigen::Vector2d& tc = s.model.top_centroid_mm;
    T_cam_obj.translation() = centre - tc.x() * x - tc.y() * z.cross(x);
    int its = 0;
    bool conv = false;
    Isometry3 T_obj_cam = T_cam_obj.inverse();
    if (p.method == RegisterMethod::Fast)
      T_obj_cam = s.fast(scene, T_obj_cam, p, p.max_iterations, false, its, conv);
    else
      T_obj_cam = s.pcl_icp(scene, T_obj_cam, p, p.method == RegisterMethod::PclIcpNormals, its, conv);
    double fitness = 0, rmse = 0;
    const double sc = p.method == RegisterMethod::Fast ? s.grid_score(scene, T_obj_cam, p.max_correspondence_mm)
                                                      : s.score(scene, T_obj_cam, p.max_correspondence_mm, fitness, rmse);
    if (sc < best_score) {
      best_score = sc;
      best.T_cam_obj = T_obj_cam.inverse();
      best.fitness = fitness;
      best.inlier_rmse_mm = rmse;
      best.iterations = its;
      best.converged = conv;
      best.start = k;
    }
  }
  if (p.method == RegisterMethod::Fast && best.start >= 0) {
    s.score(scene, best.T_cam_obj.inverse(), p.max_correspondence_mm, best.fitness, best.inlier_rmse_mm);
    // Polish with exact nearest neighbours (kd-tree) when the points are
    // nearly exact: there the voxel map's error (the wrong face within half
    // a voxel of an edge) dominates. Sensor noise hides it otherwise.
    if (best.inlier_rmse_mm < p.polish_below_rmse_mm && p.polish_iterations > 0) {
      int its = 0;
      bool conv = false;
      best.T_cam_obj = s.fast(scene, best.T_cam_obj.inverse(), p, p.polish_iterations, true, its, conv).inverse();
      best.iterations += its;
      s.score(scene, best.T_cam_obj.inverse(), p.max_correspondence_mm, best.fitness, best.inlier_rmse_mm);
    }
  }
  if (p.method == RegisterMethod::PclIcp && best.start >= 0 && best.inlier_rmse_mm < p.polish_below_rmse_mm &&
      p.exact_iterations > 0) {
    int its = 0;
    best.T_cam_obj = s.exact_icp(scene, best.T_cam_obj.inverse(), p, its).inverse();
    best.iterations += its;
    s.score(scene, best.T_cam_obj.inverse(), p.max_correspondence_mm, best.fitness, best.inlier_rmse_mm);
  }
  // The silhouette is pixel-quantised: it helps only where surface noise
  // dominates (inlier RMSE above the polish threshold), not on near-exact points.
  if (p.refine_in_plane && best.start >= 0 && !s.model.footprint_sdf.empty() &&
      best.inlier_rmse_mm >= p.polish_below_rmse_mm) {
    const bool angle = s.model.symmetry_period_rad > 0;  // 0: continuous symmetry, the angle is free
    const PointCloud none;
    const Isometry3 refined =
        evidence ? s.refine_in_plane(evidence->top, evidence->deeper, evidence->doubtful, evidence->background,
                                     evidence->doubtful_trust, best.T_cam_obj, angle, p.silhouette_sigma_mm,
                                     best.inlier_rmse_mm, p.coarse_shift_mm, &best.in_plane_spread_deg)
                 : s.refine_in_plane(plane.selected, plane.beyond, none, none, 0, best.T_cam_obj, angle,
                                     p.silhouette_sigma_mm, best.inlier_rmse_mm, p.coarse_shift_mm,
                                     &best.in_plane_spread_deg);
    if (refined.matrix() != best.T_cam_obj.matrix()) {  // re-score only a moved pose (kd-tree queries)
      best.T_cam_obj = refined;
      s.score(scene, best.T_cam_obj.inverse(), p.max_correspondence_mm, best.fitness, best.inlier_rmse_mm);
    }
    if (p.refit_axis && p.silhouette_sigma_mm <= 0) {
      best.T_cam_obj = s.refit_axis(scene, best.T_cam_obj, p.axis_margin_mm, 3 * best.inlier_rmse_mm);
      s.score(scene, best.T_cam_obj.inverse(), p.max_correspondence_mm, best.fitness, best.inlier_rmse_mm);
    }
  }
  return best;
}

}  // namespace binpick
