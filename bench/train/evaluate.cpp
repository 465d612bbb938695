#include "bench/train/evaluate.hpp"

#include <algorithm>
#include <chrono>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "pipeline/types/error.hpp"
#include "pipeline/types/rng.hpp"

namespace binpick {
namespace fs = std::filesystem;

namespace {

struct Box {
  int image, cls;
  cv::Rect2d r;
  double score = 1;
};


std::vector<Box> read_labels(const fs::path& file, int image, cv::Size size, int classes) {
  std::vector<Box> out;
  std::ifstream in(file);
  if (!in) return out;  // darknet: no label file = no objects
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    std::istringstream s(line);
    int c;
    double cx, cy, w, h;
    if (!(s >> c >> cx >> cy >> w >> h))
      throw make_error(file.string() + ":" + std::to_string(n), "not a darknet label (class cx cy w h)",
                       "Regenerate the dataset with binpick dataset --format darknet");
    for (double v : {cx, cy, w, h})
      if (!(v >= 0 && v <= 1))
        throw make_error(file.string() + ":" + std::to_string(n), "label value " + std::to_string(v) + " outside [0, 1]",
                         "Darknet labels are normalised by the image size; fix or regenerate the labels");
    if (c < 0 || c >= classes)
      throw make_error(file.string() + ":" + std::to_string(n), "class " + std::to_string(c) + " unknown (" +
                                                                    std::to_string(classes) + " classes)",
                       "Use the dataset's obj.names");
    out.push_back({image, c, cv::Rect2d((cx - w / 2) * size.width, (cy - h / 2) * size.height, w * size.width,
                                        h * size.height)});
  }
  return out;
}

int best_match(const Box& d, const std::vector<Box>& boxes, const std::vector<char>* used, double min_iou) {
  int best = -1;
  double best_iou = min_iou;
  for (size_t g = 0; g < boxes.size(); ++g)
    if ((!used || !(*used)[g]) && boxes[g].cls == d.cls && box_iou(d.r, boxes[g].r) >= best_iou) {
      best_iou = box_iou(d.r, boxes[g].r);
      best = static_cast<int>(g);
    }
  return best;
}

// A detection's outcome under greedy matching by score within its image
// (matches never cross images, so this is the dataset-wide greedy match).
struct Scored {
  double score;
  int outcome;   // +1 TP, 0 a "don't care" match (neither), -1 FP
  size_t order;  // detection order over the dataset: ties keep it
};

// One image's boxes of one class.
std::vector<Scored> match_image(std::vector<std::pair<Box, size_t>> dets, const std::vector<Box>& gts,
                                const std::vector<Box>& dont_care, double min_iou) {
  std::stable_sort(dets.begin(), dets.end(), [](const auto& a, const auto& b) { return a.first.score > b.first.score; });
  std::vector<char> used(gts.size(), 0);
  std::vector<Scored> out;
  for (const auto& [d, order] : dets) {
    const int g = best_match(d, gts, &used, min_iou);
    if (g >= 0) used[g] = 1;
    out.push_back({d.score, g >= 0 ? 1 : best_match(d, dont_care, nullptr, min_iou) >= 0 ? 0 : -1, order});
  }
  return out;
}

// All-point interpolated AP of one class from its detections' outcomes;
// `strict`: a "don't care" match is an FP.
double average_precision(std::vector<Scored> dets, int ground_truth, bool strict) {
  if (ground_truth == 0) return 0;
  std::sort(dets.begin(), dets.end(),
            [](const Scored& a, const Scored& b) { return a.score != b.score ? a.score > b.score : a.order < b.order; });
  std::vector<double> prec, rec;
  int tp = 0, fp = 0;
  for (const Scored& d : dets) {
    const int m = strict && d.outcome == 0 ? -1 : d.outcome;
    if (m == 0) continue;
    (m > 0 ? tp : fp) += 1;
    prec.push_back(double(tp) / (tp + fp));
    rec.push_back(double(tp) / ground_truth);
  }
  // Interpolated precision: the best at this recall or beyond.
  for (size_t i = prec.size(); i-- > 1;) prec[i - 1] = std::max(prec[i - 1], prec[i]);
  double ap = 0, prev_r = 0;
  for (size_t i = 0; i < prec.size(); ++i) {
    ap += (rec[i] - prev_r) * prec[i];
    prev_r = rec[i];
  }
  return ap;
}

// The pile an image comes from: binpick names them SCENE_FRAME[_tN].png.
// Other names: each image on its own.
std::string pile_of(const std::string& image) {
  const std::string stem = fs::path(image).stem().string();
  const size_t cut = stem.find('_');
  return cut == std::string::npos || cut == 0 ? image : stem.substr(0, cut);
}

// DIR/images/X.png -> DIR/<folder>/X.txt
fs::path beside(const fs::path& image, const std::string& folder) {
  std::string s = image.string();
  const size_t pos = s.rfind("images/");
  if (pos != std::string::npos) s.replace(pos, 7, folder + "/");
  return fs::path(s).replace_extension(".txt");
}

}  // namespace

DetectionEval evaluate_detector(Detector& det, const fs::path& dataset, const std::string& list, int classes,
                                double min_iou, double threshold) {
  const fs::path list_file = dataset / list;
  if (!fs::is_directory(dataset)) throw make_error(dataset.string(), "dataset folder not found", "Check the path");
  std::ifstream in(list_file);
  if (!in) throw make_error(list_file.string(), "image list not found", "Make the dataset with --format darknet");
  std::vector<std::string> images;
  for (std::string line; std::getline(in, line);)
    if (!line.empty()) images.push_back(line);
  if (images.empty()) throw make_error(list_file.string(), "lists no images", "Make a dataset with more scenes");
  DetectionEval ev;
  std::vector<Box> gts, dets, dont_care;
  double ms = 0;
  for (size_t i = 0; i < images.size(); ++i) {
    const fs::path img_path = dataset / images[i];
    const cv::Mat img = cv::imread(img_path.string(), cv::IMREAD_COLOR);
    if (img.empty()) throw make_error(img_path.string(), "cannot read the image", "Regenerate the dataset");
    for (Box& b : read_labels(beside(img_path, "labels"), int(i), img.size(), classes)) gts.push_back(b);
    for (Box& b : read_labels(beside(img_path, "ignore"), int(i), img.size(), classes)) dont_care.push_back(b);
    Frame f;
    f.camera.width = img.cols;
    f.camera.height = img.rows;
    const auto t0 = std::chrono::steady_clock::now();
    // imread's BGR Mat has the encoder's channel order (the PNG's RGB is ch3, ch2, ch1).
    const std::vector<Detection> d = det.detect(img, f);
    ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    for (const Detection& x : d) dets.push_back({int(i), x.class_id, cv::Rect2d(x.box), x.score});
  }
  ev.images = static_cast<int>(images.size());
  ev.ground_truth = static_cast<int>(gts.size());
  ev.dont_care = static_cast<int>(dont_care.size());
  ev.ms_per_image = ms / images.size();
  // Each image's outcomes per class, then AP over all images, and over
  // resampled piles for its interval.
  const auto on = [](const std::vector<Box>& v, int image, int c) {
    std::vector<Box> out;
    for (const Box& b : v)
      if (b.image == image && b.cls == c) out.push_back(b);
    return out;
  };
  std::vector<std::vector<std::vector<Scored>>> scored(images.size(), std::vector<std::vector<Scored>>(classes));
  std::vector<std::vector<int>> gt_count(images.size(), std::vector<int>(classes, 0));
  for (size_t i = 0; i < images.size(); ++i)
    for (int c = 0; c < classes; ++c) {
      std::vector<std::pair<Box, size_t>> di;
      for (size_t k = 0; k < dets.size(); ++k)
        if (dets[k].image == int(i) && dets[k].cls == c) di.emplace_back(dets[k], k);
      const std::vector<Box> gi = on(gts, int(i), c);
      gt_count[i][c] = static_cast<int>(gi.size());
      scored[i][c] = match_image(std::move(di), gi, on(dont_care, int(i), c), min_iou);
    }
  // Mean AP over the classes with ground truth, of the images listed (with repeats).
  const auto mean_ap = [&](const std::vector<size_t>& list, bool strict, std::vector<double>* per_class) {
    double sum = 0;
    int with_gt = 0;
    for (int c = 0; c < classes; ++c) {
      std::vector<Scored> all;
      int n_gt = 0;
      for (size_t copy = 0; copy < list.size(); ++copy) {
        n_gt += gt_count[list[copy]][c];
        for (Scored x : scored[list[copy]][c]) {
          x.order += copy * dets.size();  // a repeated image ranks after the earlier copy at equal score
          all.push_back(x);
        }
      }
      const double ap = average_precision(std::move(all), n_gt, strict);
      if (per_class) per_class->push_back(ap);
      if (n_gt > 0) sum += ap, ++with_gt;
    }
    return with_gt ? sum / with_gt : 0.0;
  };
  std::vector<size_t> every(images.size());
  for (size_t i = 0; i < every.size(); ++i) every[i] = i;
  ev.ap = mean_ap(every, false, &ev.ap_per_class);
  ev.ap_strict = mean_ap(every, true, nullptr);
  // Precision and recall at the threshold (all classes together): a
  // detection's greedy match depends only on those scored above it.
  int tp = 0, fp = 0;
  for (const auto& per_image : scored)
    for (const auto& per_class : per_image)
      for (const Scored& x : per_class)
        if (x.score >= threshold) {
          ++ev.detections;
          (x.outcome > 0 ? tp : x.outcome < 0 ? fp : ev.dont_care_matched) += 1;
        }
  ev.precision = tp + fp == 0 ? 0 : double(tp) / (tp + fp);
  ev.recall = gts.empty() ? 0 : double(tp) / gts.size();
  // 95 % percentile bootstrap of AP over piles: the frames of one pile are
  // alike, so whole piles are resampled (seeded: the same data gives the same interval).
  std::map<std::string, std::vector<size_t>> piles;
  for (size_t i = 0; i < images.size(); ++i) piles[pile_of(images[i])].push_back(i);
  std::vector<const std::vector<size_t>*> pile_list;
  for (const auto& [name, members] : piles) pile_list.push_back(&members);
  ev.piles = static_cast<int>(pile_list.size());
  Rng rng(0xA9B007);
  std::vector<double> aps;
  for (int b = 0; b < kApBootstrapResamples; ++b) {
    std::vector<size_t> list;
    for (size_t k = 0; k < pile_list.size(); ++k) {
      const size_t pick = std::min(pile_list.size() - 1, static_cast<size_t>(rng.uniform() * pile_list.size()));
      list.insert(list.end(), pile_list[pick]->begin(), pile_list[pick]->end());
    }
    aps.push_back(mean_ap(list, false, nullptr));
  }
  std::sort(aps.begin(), aps.end());
  ev.ap_lo = aps[size_t(0.025 * aps.size())];
  ev.ap_hi = aps[size_t(0.975 * aps.size()) - 1];
  return ev;
}

NmsChoice choose_nms_iou(const fs::path& model_dir, YoloParams base, const fs::path& dataset, const std::string& list,
                         int classes, const std::vector<float>& grid) {
  if (grid.empty()) throw make_error("NMS sweep", "no overlaps to try", "Pass at least one NMS overlap");
  NmsChoice c;
  double best_ap = -1;
  for (const float iou : grid) {
    base.nms_iou = iou;
    const std::unique_ptr<YoloDetector> det = YoloDetector::from_dir(model_dir, base);
    c.evals.emplace_back(iou, evaluate_detector(*det, dataset, list, classes));
    if (c.evals.back().second.ap > best_ap) best_ap = c.evals.back().second.ap, c.best = iou;
  }
  return c;
}

}  // namespace binpick
