// OpenCV DNN appears only in this file.
#include "pipeline/detect/yolo_detector.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <opencv2/dnn.hpp>
#include <regex>
#include <sstream>
#include <tuple>

#include "pipeline/types/error.hpp"
#include "pipeline/types/parse_id.hpp"

namespace binpick {
namespace fs = std::filesystem;

struct YoloDetector::Impl {
  cv::dnn::Net net;
  std::vector<std::string> outputs;
};

namespace {

std::string read_text(const fs::path& p, const std::string& what) {
  std::ifstream in(p);
  if (!in) throw make_error(p.string(), "cannot read the " + what, "Check the path and its permissions");
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// [net] width / height of a Darknet cfg.
cv::Size cfg_input_size(const fs::path& cfg) {
  const std::string text = read_text(cfg, "Darknet cfg");
  std::smatch w, h;
  static const std::regex rw(R"((^|\n)\s*width\s*=\s*(\d+))"), rh(R"((^|\n)\s*height\s*=\s*(\d+))");
  if (text.find("[net]") == std::string::npos || !std::regex_search(text, w, rw) || !std::regex_search(text, h, rh))
    throw make_error(cfg.string(), "not a Darknet cfg: no [net] section with width and height",
                     "Pass the cfg the weights were trained with");
  // The sizes binpick train makes (and far past any YOLO's): a larger one
  // is a broken file, and would ask the net for gigabytes.
  const int width = parse_id(w[2]), height = parse_id(h[2]);
  if (width < 32 || height < 32 || width > 4096 || height > 4096)
    throw make_error(cfg.string(), "[net] width " + w[2].str() + " and height " + h[2].str() + ": each must be from 32 to 4096",
                     "Pass the cfg the weights were trained with");
  return {width, height};
}

fs::path one_file(const fs::path& dir, const std::string& ext) {
  std::vector<fs::path> found;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.path().extension() == ext) found.push_back(e.path());
  if (ec && ec != std::errc::no_such_file_or_directory)
    throw make_error(dir.string(), "cannot read the detector folder: " + ec.message(), "Check its permissions");
  if (found.size() != 1)
    throw make_error(dir.string(), "a detector folder needs exactly one *" + ext + " file, found " +
                                       std::to_string(found.size()),
                     "See pipeline/detect/yolo_detector.hpp for the layout");
  return found[0];
}

// OpenCV's importer reads as many floats as the cfg needs and ignores the
// rest, or reads past a short file. The weights must hold exactly what the
// cfg needs: darknet's header (major, minor, revision, then `seen` as 8 bytes
// from version 0.2 on) and one float per network parameter.
void check_weights_fit(const cv::dnn::Net& net, const fs::path& cfg, const fs::path& weights) {
  std::ifstream in(weights, std::ios::binary);
  int32_t v[3] = {0, 0, 0};
  in.read(reinterpret_cast<char*>(v), sizeof(v));
  const uintmax_t header = 12 + ((v[0] * 10 + v[1]) >= 2 ? 8 : 4);
  size_t params = 0;
  for (const std::string& name : net.getLayerNames()) {
    const cv::Ptr<cv::dnn::Layer> layer = net.getLayer(name);
    if (layer->type == "Region") continue;  // its blob holds the cfg's anchors, not weights
    for (const cv::Mat& b : layer->blobs) params += b.total();
  }
  const uintmax_t size = fs::file_size(weights);
  if (size != header + 4 * params)
    throw make_error(weights.string(), "holds " + std::to_string(size < header ? 0 : (size - header) / 4) +
                                           " parameters but " + cfg.string() + " needs " + std::to_string(params),
                     "Use the weights trained with this cfg");
}

// OpenCV's importer applies a [yolo] or [region] section's `thresh` (0.2
// when the cfg has none) inside the net: class scores below it come out as
// 0, so a lower YoloParams::score_threshold saw nothing below 0.2, and AP
// (at 0.005) was summed over a precision-recall curve cut short there.
// Every such section gets thresh = score_threshold instead. Shipped
// models, 60-pile valid splits: AP@0.5 hex 0.917 -> 0.946, circular 0.912
// -> 0.954; at the pipeline's 0.25 the detections are the same.
std::string with_head_threshold(const std::string& cfg, float thresh) {
  std::istringstream in(cfg);
  std::ostringstream out;
  bool head = false;
  for (std::string line; std::getline(in, line);) {
    const size_t b = line.find_first_not_of(" \t\r");
    const std::string t = b == std::string::npos ? "" : line.substr(b);
    if (!t.empty() && t[0] == '[') {
      head = t.rfind("[yolo]", 0) == 0 || t.rfind("[region]", 0) == 0;
      out << line << "\n";
      if (head) out << "thresh=" << thresh << "\n";
      continue;
    }
    const size_t eq = t.find('=');
    if (head && eq != std::string::npos) {
      std::string key = t.substr(0, eq);
      key.erase(key.find_last_not_of(" \t") + 1);
      if (key == "thresh") continue;  // replaced above
    }
    out << line << "\n";
  }
  return out.str();
}

std::vector<char> read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw make_error(p.string(), "cannot read the weights", "Check the path and its permissions");
  return std::vector<char>(std::istreambuf_iterator<char>(in), {});
}

}  // namespace

YoloDetector::YoloDetector(const fs::path& cfg, const fs::path& weights, std::vector<std::string> names,
                           YoloParams params)
    : impl_(std::make_unique<Impl>()), names_(std::move(names)), p_(params) {
  if (p_.nms_iou < 0) p_.nms_iou = kDefaultNmsIou;
  if (!(p_.nms_iou > 0 && p_.nms_iou < 1))
    throw make_error(cfg.string(), "NMS overlap " + std::to_string(p_.nms_iou) + " is outside (0, 1)",
                     "Give a box IoU such as 0.45");
  for (const auto& f : {cfg, weights})
    if (!fs::is_regular_file(f)) throw make_error(f.string(), "file not found", "Check the detector path");
  if (names_.empty()) throw make_error(cfg.string(), "no class names", "Give the *.names file one name per line");
  input_ = cfg_input_size(cfg);
  try {
    const std::string cfg_text = with_head_threshold(read_text(cfg, "Darknet cfg"), p_.score_threshold);
    const std::vector<char> weight_bytes = read_bytes(weights);
    impl_->net = cv::dnn::readNetFromDarknet(cfg_text.data(), cfg_text.size(), weight_bytes.data(), weight_bytes.size());
    impl_->net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
    impl_->net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
    impl_->outputs = impl_->net.getUnconnectedOutLayersNames();
    check_weights_fit(impl_->net, cfg, weights);
    // One forward pass now, so that a cfg / weights mismatch fails here, not mid-run.
    cv::Mat probe(input_, CV_8UC3, cv::Scalar(0, 0, 0));
    impl_->net.setInput(cv::dnn::blobFromImage(probe, 1 / 255.0, input_, cv::Scalar(), true, false));
    std::vector<cv::Mat> outs;
    impl_->net.forward(outs, impl_->outputs);
    for (const cv::Mat& o : outs)
      if (o.dims != 2 || o.cols != 5 + static_cast<int>(names_.size()))
        throw make_error(cfg.string(), "the network's output has " + std::to_string(o.cols - 5) +
                                           " classes but the names file lists " + std::to_string(names_.size()),
                         "Use the *.names the model was trained with");
  } catch (const cv::Exception& e) {
    throw make_error(cfg.string() + " + " + weights.string(),
                     "OpenCV DNN cannot load this network (" + std::string(e.err) + ")",
                     "Check that the weights were trained with this cfg");
  }
}

YoloDetector::~YoloDetector() = default;

cv::Rect read_roi(const fs::path& file) {
  std::istringstream in(read_text(file, "working area"));
  cv::Rect r;
  std::string extra;
  if (!(in >> r.x >> r.y >> r.width >> r.height) || (in >> extra) || r.x < 0 || r.y < 0 || r.width <= 0 ||
      r.height <= 0)
    throw make_error(file.string(), "not a working area (expected 'x y w h': integers, x, y >= 0, w, h > 0)",
                     "Copy roi.txt from the dataset the model was trained on");
  return r;
}

float read_nms_iou(const fs::path& file) {
  std::istringstream in(read_text(file, "NMS overlap"));
  float v = 0;
  std::string extra;
  if (!(in >> v) || (in >> extra) || !(v > 0 && v < 1))
    throw make_error(file.string(), "not an NMS overlap (expected one number in (0, 1), e.g. 0.45)",
                     "Rewrite it with binpick eval-detector --choose-nms, or delete it for the default 0.45");
  return v;
}

std::unique_ptr<YoloDetector> YoloDetector::from_dir(const fs::path& dir, YoloParams params) {
  if (!fs::is_directory(dir)) throw make_error(dir.string(), "detector folder not found", "Check the path");
  const fs::path names_file = one_file(dir, ".names");
  std::vector<std::string> names;
  std::istringstream in(read_text(names_file, "class names"));
  for (std::string line; std::getline(in, line);)
    if (!line.empty()) names.push_back(line);
  if (params.roi.empty() && fs::is_regular_file(dir / "roi.txt")) params.roi = read_roi(dir / "roi.txt");
  if (params.nms_iou < 0 && fs::is_regular_file(dir / "nms.txt")) params.nms_iou = read_nms_iou(dir / "nms.txt");
  return std::make_unique<YoloDetector>(one_file(dir, ".cfg"), one_file(dir, ".weights"), names, params);
}

std::vector<Detection> YoloDetector::detect(const cv::Mat& encoded, const Frame&) {
  const cv::Rect full(0, 0, encoded.cols, encoded.rows);
  const cv::Rect roi = p_.roi.empty() ? full : (p_.roi & full);
  if (roi.empty()) {
    const cv::Rect& r = p_.roi;
    throw make_error("detector", "its working area (roi.txt: " + std::to_string(r.x) + " " + std::to_string(r.y) + " " +
                                     std::to_string(r.width) + " " + std::to_string(r.height) + ") lies outside the " +
                                     std::to_string(encoded.cols) + "x" + std::to_string(encoded.rows) + " frame",
                     "Use the roi.txt of the dataset the model was trained on, with frames of that camera");
  }
  impl_->net.setInput(cv::dnn::blobFromImage(encoded(roi), 1 / 255.0, input_, cv::Scalar(), true, false));
  std::vector<cv::Mat> outs;
  impl_->net.forward(outs, impl_->outputs);
  const int nc = static_cast<int>(names_.size());
  std::vector<std::vector<cv::Rect>> boxes(nc);
  std::vector<std::vector<float>> scores(nc);
  float peak = 0;  // highest objectness
  for (const cv::Mat& o : outs)
    for (int r = 0; r < o.rows; ++r) {
      const float* row = o.ptr<float>(r);
      peak = std::max(peak, row[4]);
      const int c = static_cast<int>(std::max_element(row + 5, row + 5 + nc) - (row + 5));
      const float s = row[5 + c];
      if (!(s >= p_.score_threshold)) continue;
      const float cx = row[0] * roi.width, cy = row[1] * roi.height, w = row[2] * roi.width, h = row[3] * roi.height;
      const cv::Rect b = cv::Rect(cvRound(roi.x + cx - w / 2), cvRound(roi.y + cy - h / 2), cvRound(w), cvRound(h)) & full;
      if (b.area() == 0) continue;
      boxes[c].push_back(b);
      scores[c].push_back(s);
    }
  const auto logit = [](double x) {
    x = std::clamp(x, 1e-6, 1 - 1e-6);
    return std::log(x / (1 - x));
  };
  margin_ = logit(peak) - logit(p_.score_threshold);
  std::vector<Detection> out;
  for (int c = 0; c < nc; ++c) {
    std::vector<int> keep;
    cv::dnn::NMSBoxes(boxes[c], scores[c], p_.score_threshold, p_.nms_iou, keep);
    for (int k : keep) out.push_back({boxes[c][k], c, scores[c][k]});
  }
  std::sort(out.begin(), out.end(), [](const Detection& a, const Detection& b) {
    return a.score != b.score ? a.score > b.score
                              : std::tie(a.box.y, a.box.x, a.class_id) < std::tie(b.box.y, b.box.x, b.class_id);
  });
  return out;
}

}  // namespace binpick
