// PCL appears only in this file and in pipeline/register/icp_pcl.cpp.
#include "pipeline/geometry/geometry.hpp"

#include <pcl/ModelCoefficients.h>
#include <pcl/point_types.h>
#include <pcl/sample_consensus/ransac.h>
#include <pcl/sample_consensus/sac_model_plane.h>
#include <pcl/segmentation/sac_segmentation.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <numeric>
#include <random>

#include "pipeline/types/rng.hpp"

namespace binpick {

PointCloud back_project(const cv::Mat& depth, const CameraModel& cam, const cv::Rect& region, const cv::Mat& mask) {
  PointCloud out;
  const cv::Rect r = region & cv::Rect(0, 0, depth.cols, depth.rows);
  for (int v = r.y; v < r.y + r.height; ++v)
    for (int u = r.x; u < r.x + r.width; ++u) {
      const float z = depth.at<float>(v, u);
      if (!(z > 0) || (!mask.empty() && !mask.at<uchar>(v, u))) continue;
      out.push_back(cam.back_project(Eigen::Vector2d(u, v), z).cast<float>());
    }
  return out;
}

namespace {

// Uniform subsample of `keep` to at most k indices, without replacement
// (partial Fisher-Yates, seeded), in ascending order.
void subsample(std::vector<int>& keep, int k, uint64_t seed) {
  if (static_cast<int>(keep.size()) <= k) return;
  Rng rng(mix_seed(seed, 1));
  for (int i = 0; i < k; ++i) {
    const size_t j = i + static_cast<size_t>(rng.uniform() * (keep.size() - i));
    std::swap(keep[i], keep[j]);
  }
  keep.resize(k);
  std::sort(keep.begin(), keep.end());
}

// PCL's plane model with a faster inlier count, RANSAC's inner loop (most
// of the plane stage's time: ~1400 points x 200 hypotheses per round for a
// circular ring's box). The library's count reads each point through the
// index list and a small fixed-size Eigen product. Debian's PCL is built
// without SSE4.1, so the count it runs is countWithinDistanceStandard:
// |(a x + c z) + (b y + d)| in float (its SSE product and horizontal sum),
// compared in double with the threshold. This one computes the same float
// operations in the same order on a contiguous copy of the points, in a loop
// the compiler vectorises, and compares with the smallest float >= the
// threshold (the same outcome for every float), so every count, and every
// RANSAC decision after it, is the library's. Sampling, the refit and the
// final inlier selection are PCL's own. PlaneFitParams::fast_inlier_count =
// false runs pcl::SACSegmentation unchanged (the reference;
// tests/register_test.cpp checks that both agree exactly).
class PlaneModel : public pcl::SampleConsensusModelPlane<pcl::PointXYZ> {
 public:
  PlaneModel(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& cloud, const pcl::Indices& indices)
      : pcl::SampleConsensusModelPlane<pcl::PointXYZ>(cloud, indices, false) {
    for (const auto i : indices) {
      x_.push_back((*cloud)[i].x);
      y_.push_back((*cloud)[i].y);
      z_.push_back((*cloud)[i].z);
    }
  }

  std::size_t countWithinDistance(const Eigen::VectorXf& coef, const double threshold) const override {
    if (!isModelValid(coef)) return 0;
    const float a = coef[0], b = coef[1], c = coef[2], d = coef[3];
    float t = static_cast<float>(threshold);
    if (static_cast<double>(t) < threshold) t = std::nextafter(t, std::numeric_limits<float>::infinity());
    const float *x = x_.data(), *y = y_.data(), *z = z_.data();
    unsigned n = 0;
    for (size_t i = 0; i < x_.size(); ++i) n += std::abs((a * x[i] + c * z[i]) + (b * y[i] + d)) < t;
    return n;
  }

  // PCL's own check, without its PCL_ERROR: a degenerate sample (three
  // points of a few quantised depths, common on a small part's face) is
  // RANSAC's to redraw, not the user's to read ("Sample points too similar
  // or collinear!" on stderr of `binpick bench`).
  bool isSampleGood(const pcl::Indices& samples) const override {
    if (samples.size() != sample_size_) return false;
    const Eigen::Vector3f p0 = (*input_)[samples[0]].getVector3fMap(), p1 = (*input_)[samples[1]].getVector3fMap(),
                          p2 = (*input_)[samples[2]].getVector3fMap();
    return (p1 - p0).cross(p2 - p0).stableNorm() >= Eigen::NumTraits<float>::dummy_precision();
  }

 private:
  std::vector<float> x_, y_, z_;
};

// One RANSAC plane as pcl::SACSegmentation::segment computes it (fixed
// seed, probability 0.99, optimised coefficients, inliers re-selected with
// them), on PlaneModel.
void segment_plane(const pcl::PointCloud<pcl::PointXYZ>::Ptr& cloud, const PlaneFitParams& p, pcl::PointIndices& inliers,
                   pcl::ModelCoefficients& coef) {
  if (!p.fast_inlier_count) {
    pcl::SACSegmentation<pcl::PointXYZ> seg;  // random = false: a fixed RANSAC seed, deterministic
    seg.setModelType(pcl::SACMODEL_PLANE);
    seg.setMethodType(pcl::SAC_RANSAC);
    seg.setDistanceThreshold(p.ransac_threshold_mm);
    seg.setMaxIterations(p.ransac_iterations);
    seg.setOptimizeCoefficients(true);
    seg.setInputCloud(cloud);
    seg.segment(inliers, coef);
    return;
  }
  inliers.indices.clear();
  coef.values.clear();
  pcl::Indices all(cloud->size());
  std::iota(all.begin(), all.end(), 0);
  const auto model = std::make_shared<PlaneModel>(cloud, all);
  pcl::RandomSampleConsensus<pcl::PointXYZ> sac(model, p.ransac_threshold_mm);
  sac.setProbability(0.99);
  sac.setMaxIterations(p.ransac_iterations);
  if (!sac.computeModel(0)) return;
  pcl::Indices in;
  sac.getInliers(in);
  Eigen::VectorXf c(model->getModelSize()), refined(model->getModelSize());
  sac.getModelCoefficients(c);
  model->optimizeModelCoefficients(in, c, refined);
  coef.values.assign(refined.data(), refined.data() + refined.size());
  model->selectWithinDistance(refined, p.ransac_threshold_mm, inliers.indices);
}

// Ablation "plane fit + shift off": every region point is kept, and the
// plane is the one through their centroid facing the camera.
PlaneFitResult select_without_plane(const PointCloud& points, const PlaneFitParams& p) {
  PlaneFitResult res;
  if (points.empty()) return res;
  for (const auto& q : points) res.centroid += q;
  res.centroid /= static_cast<float>(points.size());
  res.ok = true;
  res.normal = Eigen::Vector3f::UnitZ();
  res.d = -res.centroid.z();
  res.inliers = static_cast<int>(points.size());
  std::vector<int> keep(points.size());
  std::iota(keep.begin(), keep.end(), 0);
  subsample(keep, p.max_points, p.seed);
  for (int i : keep) res.selected.push_back(points[i]);
  return res;
}

}  // namespace

size_t count_plane_inliers(const PointCloud& points, const Eigen::Vector4f& coef, double threshold, bool fast) {
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  for (const auto& q : points) cloud->push_back(pcl::PointXYZ(q.x(), q.y(), q.z()));
  pcl::Indices all(cloud->size());
  std::iota(all.begin(), all.end(), 0);
  const Eigen::VectorXf c = coef;
  if (fast) return PlaneModel(cloud, all).countWithinDistance(c, threshold);
  return pcl::SampleConsensusModelPlane<pcl::PointXYZ>(cloud, all, false).countWithinDistance(c, threshold);
}

PlaneFitResult fit_plane_and_select(const PointCloud& points, const PlaneFitParams& p) {
  if (!p.enabled) return select_without_plane(points, p);
  PlaneFitResult res;
  if (points.size() < 3) return res;
  // The top plane is the nearest well-supported plane, not the largest: in a
  // detection box the floor or a lower ring can outnumber the top face. Fit,
  // and while enough points lie in front of the plane, refit on those.
  std::vector<int> candidates(points.size());
  std::iota(candidates.begin(), candidates.end(), 0);
  Eigen::Vector3f n = Eigen::Vector3f::UnitZ();
  float d = 0;
  int n_inliers = 0;
  bool have = false;
  for (int round = 0; round < 4; ++round) {
    pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
    cloud->reserve(candidates.size());
    for (int i : candidates) cloud->push_back(pcl::PointXYZ(points[i].x(), points[i].y(), points[i].z()));
    pcl::PointIndices inliers;
    pcl::ModelCoefficients coef;
    segment_plane(cloud, p, inliers, coef);
    if (inliers.indices.size() < 3 || coef.values.size() != 4) break;
    Eigen::Vector3f nn(coef.values[0], coef.values[1], coef.values[2]);
    float dd = coef.values[3] / nn.norm();
    nn.normalize();
    if (nn.z() < 0) {  // Eq. 3: c >= 0, the normal points away from the camera
      nn = -nn;
      dd = -dd;
    }
    n = nn;
    d = dd;
    n_inliers = static_cast<int>(inliers.indices.size());
    have = true;
    std::vector<int> front;
    for (int i : candidates)
      if (n.dot(points[i]) + d < -std::max(p.above_mm, 2 * p.ransac_threshold_mm)) front.push_back(i);
    if (static_cast<int>(front.size()) < std::max(20, static_cast<int>(0.1 * points.size()))) break;
    candidates = std::move(front);
  }
  if (!have) return res;
  res.ok = true;
  res.normal = n;
  res.d = d;
  res.inliers = n_inliers;
  int on_plane = 0;
  for (const auto& q : points)
    if (std::abs(n.dot(q) + d) <= p.ransac_threshold_mm) {
      res.centroid += q;
      ++on_plane;
    }
  res.centroid /= static_cast<float>(std::max(on_plane, 1));
  std::vector<int> keep, beyond;
  for (size_t i = 0; i < points.size(); ++i) {
    const float s = n.dot(points[i]) + d;  // > 0: beyond the plane (deeper)
    if (s >= -p.above_mm && s <= p.delta_mm) keep.push_back(static_cast<int>(i));
    else if (s > p.delta_mm) beyond.push_back(static_cast<int>(i));
  }
  subsample(keep, p.max_points, p.seed);
  subsample(beyond, p.max_points, mix_seed(p.seed, 2));
  for (int i : keep) res.selected.push_back(points[i]);
  for (int i : beyond) res.beyond.push_back(points[i]);
  return res;
}

}  // namespace binpick
