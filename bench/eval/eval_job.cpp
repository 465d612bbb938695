#include "bench/eval/eval_job.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "bench/dataset/bop_reader.hpp"
#include "bench/metrics/pose_error.hpp"
#include "pipeline/model/mesh.hpp"
#include "pipeline/model/object_model.hpp"
#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/pose.hpp"
#include "pipeline/types/error.hpp"
#include "pipeline/types/parse_id.hpp"

namespace binpick {
namespace fs = std::filesystem;
using json = nlohmann::ordered_json;

namespace {

struct BopModel {
  Mesh mesh;
  double diameter_mm = 0;
  std::vector<metrics::SymTransform> syms;
};

// `warnings` gets one line per declared symmetry that does not map its mesh
// onto itself within 1 % of the diameter (the bound object.yaml is held
// to). bop_toolkit scores such an entry as declared and so does eval: BOP's
// own files call objects symmetric up to small features. But an entry that
// is wrong (a mistyped angle) scores every pose of that object wrongly,
// so the user is told.
std::map<int, BopModel> load_bop_models(const fs::path& dir, std::vector<std::string>& warnings) {
  const fs::path info_file = dir / "models_info.json";
  json info;
  try {
    info = json::parse(read_file(info_file));
  } catch (const json::exception& e) {
    throw make_error(info_file.string(), std::string("malformed JSON: ") + e.what(), "Regenerate the dataset's models");
  }
  std::map<int, BopModel> out;
  if (!info.is_object())
    throw make_error(info_file.string(), "not an object of obj_id -> model info", "Regenerate the dataset's models");
  for (auto it = info.begin(); it != info.end(); ++it) {
    const std::string where = info_file.string() + ": object \"" + it.key() + "\"";
    const int id = parse_id(it.key());
    if (id < 0)
      throw make_error(where, "the key is not an obj_id", "Keys of models_info.json are object ids, e.g. \"1\"");
    char name[32];
    std::snprintf(name, sizeof(name), "obj_%06d.ply", id);
    BopModel m;
    m.mesh = load_mesh(dir / name);
    Symmetries s;
    try {
      m.diameter_mm = it.value().at("diameter").get<double>();
      for (const auto& d : it.value().value("symmetries_discrete", json::array())) {
        if (d.size() != 16) throw std::invalid_argument("a discrete symmetry is not 16 numbers (a 4x4 matrix, row-major)");
        Eigen::Matrix4d T;
        for (int k = 0; k < 16; ++k) T(k / 4, k % 4) = d.at(k).get<double>();
        // BOP's files print rotations to ~6 decimals (YCB-V's are ~1e-5 off
        // orthonormal); a scale, a shear or a reflection is no symmetry, and
        // would score every pose of the object wrongly.
        const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
        if (orthonormality_error(R) > 1e-3 || R.determinant() < 0)
          throw std::invalid_argument("a discrete symmetry's rotation part is not a rotation (orthonormal, det +1)");
        s.discrete.push_back(T);
      }
      for (const auto& c : it.value().value("symmetries_continuous", json::array())) {
        ContinuousSymmetry cs;
        for (int k = 0; k < 3; ++k) cs.axis[k] = c.at("axis").at(k), cs.offset_mm[k] = c.at("offset").at(k);
        if (!(cs.axis.norm() > 1e-9)) throw std::invalid_argument("a continuous symmetry's axis is zero");
        s.continuous.push_back(cs);
      }
    } catch (const std::exception& e) {
      throw make_error(where, std::string("bad model info: ") + e.what(),
                       "Each object needs its diameter (mm) and may have symmetries_discrete (4x4 matrices, "
                       "row-major) and symmetries_continuous ({axis, offset}), as BOP's models_info.json");
    }
    if (!(m.diameter_mm > 0) || !std::isfinite(m.diameter_mm))
      throw make_error(where, "diameter must be a positive number of mm", "Fix the object's diameter");
    for (const SymmetryMismatch& bad : symmetries_off_mesh(m.mesh, s, 0.01 * m.diameter_mm)) {
      char msg[400];
      std::snprintf(msg, sizeof msg,
                    "%s: %s entry %zu moves obj %d's mesh off itself by up to %.2f mm (%.1f %% of its diameter): "
                    "scored as declared, as bop_toolkit does; check the entry if the object is not symmetric up to "
                    "a small feature",
                    info_file.string().c_str(), bad.continuous ? "symmetries_continuous" : "symmetries_discrete",
                    bad.index, id, bad.error_mm, 100 * bad.error_mm / m.diameter_mm);
      warnings.push_back(msg);
    }
    m.syms = metrics::symmetry_transforms(s);
    out[id] = std::move(m);
  }
  return out;
}

struct Estimate {
  int obj_id = 0;
  double score = 0;
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
};

struct Estimates {
  std::map<std::pair<int, int>, std::vector<Estimate>> per_image;  // (scene_id, im_id) -> estimates
  // bop_toolkit's bop19_average_time_per_image: the mean over the file's
  // images of each image's time (s); -1 where a row has no time or a
  // negative one (BOP's "not measured").
  double average_time_per_image_s = -1;
};

std::string fmt_seconds(double s) {
  std::ostringstream o;
  o << s;
  return o.str();
}

// Errors name file:line. Like bop_toolkit's load_bop_results and
// check_consistent_timings, except that a row may leave the time out.
Estimates read_estimates(const fs::path& file) {
  std::ifstream in(file);
  std::error_code ec;
  // A folder opens, and reads as an empty file: as no estimates, scored 0.
  if (!in || fs::is_directory(file, ec))
    throw make_error(file.string(), "cannot read the estimates", "Pass a BOP results CSV (binpick run writes one)");
  Estimates out;
  std::map<std::pair<int, int>, std::pair<double, int>> times;  // image -> (time, the line that gave it)
  bool times_available = true;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    // A spreadsheet's UTF-8 byte order mark; bop_toolkit skips the header line whatever it holds.
    if (n == 1 && line.rfind("\xEF\xBB\xBF", 0) == 0) line.erase(0, 3);
    if (line.empty() || (n == 1 && line.rfind("scene_id", 0) == 0)) continue;
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) f.push_back(c);
    if (!f.empty() && !f.back().empty() && f.back().back() == '\r') f.back().pop_back();  // CRLF files
    Estimate e;
    int scene = 0, im = 0;
    // Each field whole: "1.5" is no id, and R holds exactly 9 finite numbers.
    const auto integer = [](const std::string& c, int& v) { return (v = parse_id(c)) >= 0; };
    const auto numbers = [](const std::string& c, double* v, int count) {
      std::istringstream in(c);
      for (int k = 0; k < count; ++k)
        if (!(in >> v[k]) || !std::isfinite(v[k])) return false;
      std::string rest;
      return !(in >> rest);
    };
    double R[9], t[3], score = 0, time = -1;
    bool ok = (f.size() == 6 || f.size() == 7) && integer(f[0], scene) && integer(f[1], im) &&
              integer(f[2], e.obj_id) && numbers(f[3], &score, 1) && numbers(f[4], R, 9) && numbers(f[5], t, 3) &&
              (f.size() == 6 || numbers(f[6], &time, 1));
    if (!ok)
      throw make_error(file.string() + ":" + std::to_string(n),
                       "not a BOP results row (scene_id,im_id,obj_id,score,R (9 values),t (3 values),time)",
                       "Fix or remove the row");
    e.score = score;
    for (int k = 0; k < 9; ++k) e.R(k / 3, k % 3) = R[k];
    for (int k = 0; k < 3; ++k) e.t(k) = t[k];
    // A rotation printed with 4 decimals or more is orthonormal to ~1e-4; a
    // garbled matrix (a value lost or moved) is off by far more than 0.01,
    // and a reflection has det -1.
    const double off = orthonormality_error(e.R);
    if (off > 1e-2 || e.R.determinant() < 0)
      throw make_error(file.string() + ":" + std::to_string(n),
                       "R is not a rotation (|R^T R - I| up to " + std::to_string(off) + ", det " +
                           std::to_string(e.R.determinant()) + ")",
                       "R must be the rotation cam_R_m2c, row-major, with 4 decimals or more");
    out.per_image[{scene, im}].push_back(e);
    if (time < 0) {
      times_available = false;
      continue;
    }
    const auto [it, first] = times.emplace(std::make_pair(scene, im), std::make_pair(time, n));
    if (!first && std::abs(it->second.first - time) > 0.001)
      throw make_error(file.string() + ":" + std::to_string(n),
                       "image " + std::to_string(im) + " of scene " + std::to_string(scene) + " has time " + f[6] +
                           " s here and " + fmt_seconds(it->second.first) + " s on line " +
                           std::to_string(it->second.second),
                       "BOP's time is the whole image's, the same for all its estimates (bop_toolkit rejects "
                       "such a file too); or write -1 for not measured");
  }
  if (times_available && !times.empty()) {
    double sum = 0;
    for (const auto& kv : times) sum += kv.second.first;
    out.average_time_per_image_s = sum / static_cast<double>(times.size());
  }
  return out;
}

fs::path scene_folder(const fs::path& dataset, const std::string& split, int scene) {
  char id[16];
  std::snprintf(id, sizeof(id), "%06d", scene);
  if (!split.empty()) {
    const fs::path p = dataset / split / id;
    if (fs::is_regular_file(p / "scene_gt.json")) return p;
    throw make_error(p.string(), "no BOP scene " + std::string(id) + " in split " + split,
                     "Check --split and the scene ids of the estimates");
  }
  std::vector<fs::path> found;  // the split folders that hold the scene
  std::error_code ec;
  for (const auto& sub : fs::directory_iterator(dataset, ec))
    if (sub.is_directory() && fs::is_regular_file(sub.path() / id / "scene_gt.json")) found.push_back(sub.path() / id);
  std::sort(found.begin(), found.end());
  if (found.size() > 1)
    throw make_error(dataset.string(),
                     "scene " + std::string(id) + " is in more than one split (" +
                         found[0].parent_path().filename().string() + ", " + found[1].parent_path().filename().string() +
                         ")",
                     "Pass --split NAME");
  if (found.size() == 1) return found[0];
  if (fs::is_regular_file(dataset / id / "scene_gt.json")) return dataset / id;
  if (dataset.filename() == id && fs::is_regular_file(dataset / "scene_gt.json")) return dataset;
  throw make_error((dataset / "train_pbr" / id).string(), "no BOP scene " + std::string(id) + " in the dataset",
                   "Check --dataset and the scene ids of the estimates");
}

// A BOP targets file: (scene_id, im_id) -> obj_id -> inst_count.
using Targets = std::map<std::pair<int, int>, std::map<int, int>>;
Targets read_targets(const fs::path& file) {
  json j;
  try {
    j = json::parse(read_file(file));
  } catch (const json::exception& e) {
    throw make_error(file.string(), std::string("malformed JSON: ") + e.what(),
                     "Pass a BOP targets file (a list of {scene_id, im_id, obj_id, inst_count})");
  }
  if (!j.is_array())
    throw make_error(file.string(), "not a list", "Pass a BOP targets file (a list of {scene_id, im_id, obj_id, inst_count})");
  Targets t;
  for (size_t k = 0; k < j.size(); ++k) {
    try {
      const json& r = j[k];
      int v[4];
      const char* keys[4] = {"scene_id", "im_id", "obj_id", "inst_count"};
      for (int i = 0; i < 4; ++i) {
        const json& x = r.at(keys[i]);
        if (!x.is_number_integer() || x.get<long long>() < (i == 3 ? 1 : 0) || x.get<long long>() > 1000000000)
          throw std::invalid_argument(std::string(keys[i]) + " is " + x.dump() + ", not an integer from " +
                                      (i == 3 ? "1" : "0") + " to 1000000000");
        v[i] = x.get<int>();
      }
      t[{v[0], v[1]}][v[2]] += v[3];
    } catch (const std::exception& e) {
      throw make_error(file.string() + ": entry " + std::to_string(k), std::string("bad target: ") + e.what(),
                       "Each entry needs integer scene_id, im_id, obj_id (>= 0) and inst_count (>= 1)");
    }
  }
  return t;
}

// Which ground truth instances are targets. With a targets file, the
// inst_count most visible of each listed object (bop_toolkit's
// eval_calc_scores with visib_gt_min = -1, BOP 2019); without one, those
// with visib_fract >= 0.1.
std::vector<bool> target_mask(const std::vector<BopObjectGt>& gts, const std::map<int, int>* listed) {
  std::vector<bool> mask(gts.size(), false);
  if (!listed) {
    for (size_t g = 0; g < gts.size(); ++g) mask[g] = gts[g].visib_fract >= 0.1;
    return mask;
  }
  std::vector<size_t> order(gts.size());
  for (size_t g = 0; g < order.size(); ++g) order[g] = g;
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return gts[a].visib_fract > gts[b].visib_fract; });
  std::map<int, int> to_add = *listed;
  for (const size_t g : order) {
    auto it = to_add.find(gts[g].obj_id);
    if (it != to_add.end() && it->second > 0) mask[g] = true, --it->second;
  }
  return mask;
}

// One object's estimates and ground truth of an image alone. Matching never
// pairs two objects, so scoring these gives that object's share of every
// count: bop_toolkit's obj_recalls.
metrics::ImageErrors only_object(const metrics::ImageErrors& im, int obj_id) {
  metrics::ImageErrors o;
  std::vector<size_t> est, gt;
  for (size_t e = 0; e < im.est_obj.size(); ++e)
    if (im.est_obj[e] == obj_id) est.push_back(e);
  for (size_t g = 0; g < im.gt_obj.size(); ++g)
    if (im.gt_obj[g] == obj_id) gt.push_back(g);
  const auto pick = [&](const std::vector<std::vector<double>>& err) {
    std::vector<std::vector<double>> out;
    for (const size_t e : est) {
      out.emplace_back();
      for (const size_t g : gt) out.back().push_back(err[e][g]);
    }
    return out;
  };
  for (const size_t e : est) o.est_score.push_back(im.est_score[e]), o.est_obj.push_back(obj_id);
  for (const size_t g : gt)
    o.gt_obj.push_back(obj_id), o.gt_target.push_back(im.gt_target[g]), o.gt_diameter_mm.push_back(im.gt_diameter_mm[g]);
  for (const auto& tau : im.vsd) o.vsd.push_back(pick(tau));
  o.mssd = pick(im.mssd), o.mspd = pick(im.mspd);
  return o;
}

// Nearest rank: the value at index round(q (n - 1)) of the sorted values;
// NaN (null in scores.json) for none.
double quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(std::lround(q * static_cast<double>(v.size() - 1)))];
}

}  // namespace

double bop_toolkit_vsd_delta_mm(const fs::path& estimates) {
  // bop_toolkit's inout.parse_result_filename: the name up to its first
  // '.', split at '_'; the second part up to its first '-' is the dataset.
  const std::string name = estimates.filename().string();
  const std::string stem = name.substr(0, name.find('.'));
  const size_t a = stem.find('_');
  if (a == std::string::npos) return 15;
  const size_t b = stem.find('_', a + 1);
  const std::string second = stem.substr(a + 1, b == std::string::npos ? std::string::npos : b - a - 1);
  return second.substr(0, second.find('-')) == "itodd" ? 5 : 15;
}

EvalResult run_eval(const EvalOptions& o) {
  if (o.out.empty()) throw make_error("--out", "missing", "Pass an output folder");
  check_new_output_folder(o.out);  // before any work: a run must not fail only at its end
  std::error_code ec;
  if (!fs::is_directory(o.dataset)) throw make_error(o.dataset.string(), "dataset folder not found", "Check --dataset");
  fs::path models_dir = o.models;
  if (models_dir.empty())
    models_dir = fs::is_regular_file(o.dataset / "models_eval" / "models_info.json") ? o.dataset / "models_eval"
                                                                                     : o.dataset / "models";
  if (o.min_ar && !(*o.min_ar >= 0 && *o.min_ar <= 1)) {
    std::ostringstream got;
    got << *o.min_ar;
    throw make_error("--min-ar " + got.str(), "must be from 0 to 1 (AR is a mean of recalls)", "Use e.g. 0.4");
  }
  if (o.vsd_delta_mm < 0 || !std::isfinite(o.vsd_delta_mm))
    throw make_error("--vsd-delta", "must be a positive number of mm", "bop_toolkit uses 15 (5 for ITODD)");
  const double vsd_delta_mm = o.vsd_delta_mm > 0 ? o.vsd_delta_mm : bop_toolkit_vsd_delta_mm(o.estimates);
  std::vector<std::string> warnings;
  const auto models = load_bop_models(models_dir, warnings);
  const Estimates read = read_estimates(o.estimates);
  const auto& estimates = read.per_image;
  const Targets targets = o.targets.empty() ? Targets{} : read_targets(o.targets);
  // A target of an object the models do not have matches no instance
  // (bop_toolkit counts no target for it), so the file is most likely
  // another dataset's: refused rather than scored quietly on fewer targets.
  for (const auto& [image, objects] : targets)
    for (const auto& [obj_id, count] : objects)
      if (!models.count(obj_id))
        throw make_error(o.targets.string(),
                         "scene " + std::to_string(image.first) + ", image " + std::to_string(image.second) +
                             ": a target of obj_id " + std::to_string(obj_id) + ", which " + models_dir.string() +
                             " has no model of",
                         "Pass the targets file of this dataset (--targets), or its models folder (--models)");
  // The scored images: the targets file's, else those with estimates.
  std::vector<std::pair<int, int>> scored;
  if (o.targets.empty())
    for (const auto& kv : estimates) scored.push_back(kv.first);
  else
    for (const auto& kv : targets) scored.push_back(kv.first);
  int not_scored = 0;
  for (const auto& [key, ests] : estimates)
    if (!o.targets.empty() && !targets.count(key)) not_scored += static_cast<int>(ests.size());
  const std::vector<Estimate> none;
  metrics::BopThresholds th = metrics::BopThresholds::bop19(640);
  std::vector<metrics::ImageErrors> images;
  std::string csv = "scene_id,im_id,obj_id,score,gt_index,te_mm,re_deg,adds_mm,mssd_mm,mspd_px\n";
  std::vector<double> te_all, re_all, mssd_all;
  int within_tenth = 0;
  for (const auto& key : scored) {
    const auto found = estimates.find(key);
    const std::vector<Estimate>& ests = found == estimates.end() ? none : found->second;
    const BopFrame f = read_bop_frame(scene_folder(o.dataset, o.split, key.first), key.second);
    const std::vector<bool> is_target =
        target_mask(f.objects, o.targets.empty() ? nullptr : &targets.at(key));
    th = metrics::BopThresholds::bop19(f.depth_mm.cols);
    th.vsd_delta_mm = vsd_delta_mm;
    metrics::DepthImage test{f.depth_mm.cols, f.depth_mm.rows, std::vector<float>(f.depth_mm.total())};
    for (int v = 0; v < f.depth_mm.rows; ++v)
      for (int u = 0; u < f.depth_mm.cols; ++u) test.z[size_t(v) * test.width + u] = f.depth_mm.at<float>(v, u);
    test.u1 = test.width - 1, test.v1 = test.height - 1;
    metrics::ImageErrors im;
    // VSD's renders: at bop_toolkit's pixel centres (x + 0.5 of K), unless
    // asked for K's integer ones (EvalOptions::vsd_integer_pixel_centres).
    Eigen::Matrix3d K_render = f.K;
    if (!o.vsd_integer_pixel_centres) K_render(0, 2) -= 0.5, K_render(1, 2) -= 0.5;
    std::vector<metrics::DepthImage> gt_render;
    for (const auto& g : f.objects) {
      if (!models.count(g.obj_id))
        throw make_error(models_dir.string(), "no model for obj_id " + std::to_string(g.obj_id),
                         "Use the dataset's own models folder");
      im.gt_obj.push_back(g.obj_id);
      im.gt_target.push_back(is_target[im.gt_obj.size() - 1]);
      im.gt_diameter_mm.push_back(models.at(g.obj_id).diameter_mm);
      gt_render.push_back(metrics::render_depth(models.at(g.obj_id).mesh, g.R_cam_obj, g.t_cam_obj_mm, K_render,
                                                test.width, test.height));
    }
    im.vsd.assign(th.vsd_taus_frac.size(), {});
    for (const Estimate& e : ests) {
      if (!models.count(e.obj_id))
        throw make_error(o.estimates.string(), "estimate of obj_id " + std::to_string(e.obj_id) + ", not in the dataset",
                         "Check the obj_id column");
      const BopModel& m = models.at(e.obj_id);
      const metrics::Points pts = metrics::model_points(m.mesh);
      const metrics::DepthImage est = metrics::render_depth(m.mesh, e.R, e.t, K_render, test.width, test.height);
      std::vector<double> mssd(f.objects.size(), INFINITY), mspd(f.objects.size(), INFINITY);
      std::vector<std::vector<double>> vsd(th.vsd_taus_frac.size(), std::vector<double>(f.objects.size(), 1.0));
      std::vector<double> taus;
      for (double k : th.vsd_taus_frac) taus.push_back(k * m.diameter_mm);
      int best = -1;
      for (size_t g = 0; g < f.objects.size(); ++g) {
        const auto& gt = f.objects[g];
        if (gt.obj_id != e.obj_id || (e.t - gt.t_cam_obj_mm).norm() > 2 * m.diameter_mm) continue;
        mssd[g] = metrics::mssd(e.R, e.t, gt.R_cam_obj, gt.t_cam_obj_mm, pts, m.syms);
        mspd[g] = metrics::mspd(e.R, e.t, gt.R_cam_obj, gt.t_cam_obj_mm, f.K, pts, m.syms);
        const auto v = metrics::vsd(est, gt_render[g], test, f.K, th.vsd_delta_mm, taus);
        for (size_t k = 0; k < v.size(); ++k) vsd[k][g] = v[k];
        if (best < 0 || mssd[g] < mssd[best]) best = static_cast<int>(g);
      }
      char row[256];
      if (best >= 0) {
        const auto& gt = f.objects[best];
        te_all.push_back(metrics::te_sym(e.R, e.t, gt.R_cam_obj, gt.t_cam_obj_mm, m.syms));
        re_all.push_back(metrics::re_sym(e.R, gt.R_cam_obj, m.syms) * 180 / M_PI);
        mssd_all.push_back(mssd[best]);
        within_tenth += mssd[best] <= 0.1 * m.diameter_mm;
        std::snprintf(row, sizeof(row), "%d,%d,%d,%.6f,%d,%.3f,%.3f,%.3f,%.3f,%.3f\n", key.first, key.second, e.obj_id,
                      e.score, best, te_all.back(), re_all.back(),
                      metrics::adds(e.R, e.t, gt.R_cam_obj, gt.t_cam_obj_mm, pts), mssd[best], mspd[best]);
      } else {
        std::snprintf(row, sizeof(row), "%d,%d,%d,%.6f,-1,,,,,\n", key.first, key.second, e.obj_id, e.score);
      }
      csv += row;
      im.est_score.push_back(e.score);
      im.est_obj.push_back(e.obj_id);
      im.mssd.push_back(mssd);
      im.mspd.push_back(mspd);
      for (size_t k = 0; k < vsd.size(); ++k) im.vsd[k].push_back(vsd[k]);
    }
    images.push_back(std::move(im));
  }
  EvalResult r;
  r.ar = metrics::bop_ar(images, th);
  for (const auto& [obj_id, model] : models) {  // every object of the dataset, as bop_toolkit's obj_recalls
    std::vector<metrics::ImageErrors> mine;
    for (const auto& im : images) mine.push_back(only_object(im, obj_id));
    r.per_object[obj_id] = metrics::bop_ar(mine, th);
  }
  r.average_time_per_image_s = read.average_time_per_image_s;
  r.warnings = warnings;
  r.vsd_delta_mm = vsd_delta_mm;
  const metrics::ArScores& s = r.ar;
  EstimateErrors& er = r.errors;
  er.matched = static_cast<int>(mssd_all.size());
  er.within_tenth_diameter = within_tenth;
  er.te_median_mm = quantile(te_all, 0.5), er.te_p90_mm = quantile(te_all, 0.9);
  er.re_median_deg = quantile(re_all, 0.5), er.re_p90_deg = quantile(re_all, 0.9);
  er.mssd_median_mm = quantile(mssd_all, 0.5), er.mssd_p90_mm = quantile(mssd_all, 0.9);
  std::ostringstream delta_os;
  delta_os << vsd_delta_mm;
  const std::string delta_text = delta_os.str();
  const json scores = {{"ar", s.ar}, {"ar_vsd", s.ar_vsd}, {"ar_mssd", s.ar_mssd}, {"ar_mspd", s.ar_mspd},
                       {"targets_in_scored_images", s.targets}, {"estimates", s.estimates},
                       {"images", images.size()},
                       {"estimate_errors",
                        {{"matched", er.matched}, {"mssd_within_0.1_diameter", er.within_tenth_diameter},
                         {"te_mm", {{"median", er.te_median_mm}, {"p90", er.te_p90_mm}}},
                         {"re_deg", {{"median", er.re_median_deg}, {"p90", er.re_p90_deg}}},
                         {"mssd_mm", {{"median", er.mssd_median_mm}, {"p90", er.mssd_p90_mm}}}}},
                       {"note", "targets: instances with visib_fract >= 0.1 in the images that have estimates; "
                                "BOP 2019 thresholds (VSD delta " + delta_text + " mm, taus and MSSD 0.05-0.5 x diameter, "
                                "MSPD 5-50 px x width/640); estimate_errors: each estimate against its "
                                "best-matching ground truth (least MSSD), nearest-rank quantiles"}};
  json scores_out = scores;
  json per_object = json::object();
  for (const auto& [obj_id, a] : r.per_object)
    per_object[std::to_string(obj_id)] = {{"ar", a.ar}, {"ar_vsd", a.ar_vsd}, {"ar_mssd", a.ar_mssd},
                                           {"ar_mspd", a.ar_mspd}, {"targets", a.targets}, {"estimates", a.estimates}};
  scores_out["per_object"] = per_object;
  // From the file's time column, as bop_toolkit (over every image of the
  // file, with a targets file too): the estimator's time, not eval's.
  scores_out["average_time_per_image_s"] = r.average_time_per_image_s;
  scores_out["vsd_delta_mm"] = vsd_delta_mm;
  if (!warnings.empty()) scores_out["warnings"] = warnings;  // absent when none: that output is unchanged
  scores_out["vsd_pixel_centres"] = o.vsd_integer_pixel_centres
                                        ? "integer: VSD renders sample pixel i at x = i of K (OpenCV)"
                                        : "bop_toolkit: VSD renders sample pixel i at x = i + 0.5 of K (its OpenGL renderers)";
  if (!o.targets.empty()) {  // absent without a targets file: that output is unchanged
    scores_out["targets_file"] = o.targets.string();
    scores_out["estimates_not_scored"] = not_scored;  // of images the file does not list
    scores_out["note"] = "targets: the images the targets file lists, whether or not they have estimates, and in "
                         "each the inst_count most visible instances of each listed object (bop_toolkit, "
                         "visib_gt_min -1); BOP 2019 thresholds (VSD delta " + delta_text + " mm, taus and MSSD 0.05-0.5 x diameter, "
                         "MSPD 5-50 px x width/640); estimate_errors: each scored estimate against its "
                         "best-matching ground truth (least MSSD), nearest-rank quantiles";
  }
  const std::string scores_json = scores_out.dump(2) + "\n";
  write_new_folder(o.out, {{"scores.json", scores_json}, {"errors.csv", csv}});
  return r;
}

}  // namespace binpick
