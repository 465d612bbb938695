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

// All-point interpolated AP of one class.
double average_precision(std::vector<Box> dets, const std::vector<Box>& gts, double min_iou) {
  if (gts.empty()) return 0;
  std::stable_sort(dets.begin(), dets.end(), [](const Box& a, const Box& b) { return a.score > b.score; });
  std::vector<char> used(gts.size(), 0);
  std::vector<double> prec, rec;
  int tp = 0, fp = 0;
  for (const Box& d : dets) {
    int best = -1;
    double best_iou = min_iou;
    for (size_t g = 0; g < gts.size(); ++g)
      if (!used[g] && gts[g].image == d.image && box_iou(d.r, gts[g].r) >= best_iou) {
        best_iou = box_iou(d.r, gts[g].r);
        best = static_cast<int>(g);
      }
    if (best >= 0) {
      used[best] = 1;
      ++tp;
    } else {
      ++fp;
    }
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
  std::vector<Box> gts, dets;
  double ms = 0;
  for (size_t i = 0; i < images.size(); ++i) {
    const fs::path img_path = dataset / images[i];
    const cv::Mat img = cv::imread(img_path.string(), cv::IMREAD_COLOR);
    if (img.empty()) throw make_error(img_path.string(), "cannot read the image", "Regenerate the dataset");
    fs::path label = dataset / images[i];
    std::string ls = label.string();
    const size_t pos = ls.rfind("images/");
    if (pos != std::string::npos) ls.replace(pos, 7, "labels/");
    label = fs::path(ls).replace_extension(".txt");
    for (Box& b : read_labels(label, int(i), img.size(), classes)) gts.push_back(b);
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
  int with_gt = 0;
  for (int c = 0; c < classes; ++c) {
    std::vector<Box> dc, gc;
    for (const Box& b : dets)
      if (b.cls == c) dc.push_back(b);
    for (const Box& b : gts)
      if (b.cls == c) gc.push_back(b);
    ev.ap_per_class.push_back(average_precision(dc, gc, min_iou));
    if (!gc.empty()) {
      ev.ap += ev.ap_per_class.back();
      ++with_gt;
    }
  }
  if (with_gt) ev.ap /= with_gt;
  // Precision and recall at the threshold (all classes together).
  std::vector<Box> kept;
  for (const Box& b : dets)
    if (b.score >= threshold) kept.push_back(b);
  std::stable_sort(kept.begin(), kept.end(), [](const Box& a, const Box& b) { return a.score > b.score; });
  std::vector<char> used(gts.size(), 0);
  int tp = 0;
  for (const Box& d : kept) {
    int best = -1;
    double best_iou = min_iou;
    for (size_t g = 0; g < gts.size(); ++g)
      if (!used[g] && gts[g].image == d.image && gts[g].cls == d.cls && box_iou(d.r, gts[g].r) >= best_iou) {
        best_iou = box_iou(d.r, gts[g].r);
        best = static_cast<int>(g);
      }
    if (best >= 0) {
      used[best] = 1;
      ++tp;
    }
  }
  ev.detections = static_cast<int>(kept.size());
  ev.precision = kept.empty() ? 0 : double(tp) / kept.size();
  ev.recall = gts.empty() ? 0 : double(tp) / gts.size();
  return ev;
}

}  // namespace binpick
