#include "bench/train/evaluate.hpp"

#include <algorithm>
#include <chrono>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "pipeline/types/error.hpp"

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
    if ((!used || !(*used)[g]) && boxes[g].image == d.image && boxes[g].cls == d.cls &&
        box_iou(d.r, boxes[g].r) >= best_iou) {
      best_iou = box_iou(d.r, boxes[g].r);
      best = static_cast<int>(g);
    }
  return best;
}

// Greedy matching by score: +1 TP, 0 a "don't care" match (neither), -1 FP.
std::vector<int> match(std::vector<Box>& dets, const std::vector<Box>& gts, const std::vector<Box>& dont_care,
                       double min_iou) {
  std::stable_sort(dets.begin(), dets.end(), [](const Box& a, const Box& b) { return a.score > b.score; });
  std::vector<char> used(gts.size(), 0);
  std::vector<int> out;
  for (const Box& d : dets) {
    const int g = best_match(d, gts, &used, min_iou);
    if (g >= 0) used[g] = 1;
    out.push_back(g >= 0 ? 1 : best_match(d, dont_care, nullptr, min_iou) >= 0 ? 0 : -1);
  }
  return out;
}

// All-point interpolated AP of one class.
double average_precision(std::vector<Box> dets, const std::vector<Box>& gts, const std::vector<Box>& dont_care,
                         double min_iou) {
  if (gts.empty()) return 0;
  std::vector<double> prec, rec;
  int tp = 0, fp = 0;
  for (const int m : match(dets, gts, dont_care, min_iou)) {
    if (m == 0) continue;
    (m > 0 ? tp : fp) += 1;
    prec.push_back(double(tp) / (tp + fp));
    rec.push_back(double(tp) / gts.size());
  }
  double ap = 0, prev_r = 0;
  for (size_t i = 0; i < prec.size(); ++i) {
    const double p_max = *std::max_element(prec.begin() + i, prec.end());
    ap += (rec[i] - prev_r) * p_max;
    prev_r = rec[i];
  }
  return ap;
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
  ev.ms_per_image = ms / images.size();
  const auto of_class = [](const std::vector<Box>& v, int c) {
    std::vector<Box> out;
    for (const Box& b : v)
      if (b.cls == c) out.push_back(b);
    return out;
  };
  int with_gt = 0;
  for (int c = 0; c < classes; ++c) {
    const std::vector<Box> gc = of_class(gts, c);
    ev.ap_per_class.push_back(average_precision(of_class(dets, c), gc, of_class(dont_care, c), min_iou));
    const double strict = average_precision(of_class(dets, c), gc, {}, min_iou);
    if (!gc.empty()) {
      ev.ap += ev.ap_per_class.back();
      ev.ap_strict += strict;
      ++with_gt;
    }
  }
  if (with_gt) ev.ap /= with_gt, ev.ap_strict /= with_gt;
  ev.dont_care = static_cast<int>(dont_care.size());
  // Precision and recall at the threshold (all classes together).
  std::vector<Box> kept;
  for (const Box& b : dets)
    if (b.score >= threshold) kept.push_back(b);
  int tp = 0, fp = 0;
  for (const int m : match(kept, gts, dont_care, min_iou)) (m > 0 ? tp : m < 0 ? fp : ev.dont_care_matched) += 1;
  ev.detections = static_cast<int>(kept.size());
  ev.precision = tp + fp == 0 ? 0 : double(tp) / (tp + fp);
  ev.recall = gts.empty() ? 0 : double(tp) / gts.size();
  return ev;
}

}  // namespace binpick
