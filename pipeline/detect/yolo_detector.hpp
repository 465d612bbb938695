#pragma once
// The paper's detector (2.3): a Darknet network (cfg + weights) run through
// OpenCV DNN (cv::dnn::readNetFromDarknet), with a score threshold and
// per-class non-maximum suppression. It sees the encoded image as darknet saw
// it in training: RGB = (ch3, ch2, ch1), see pipeline/encode.
//
// A model folder (assets/detectors/NAME) holds exactly one *.cfg, one
// *.weights and one *.names (a class name per line, in class-id order), and
// optionally roi.txt ("x y w h", pixels): the part of the frame the net was
// trained on (the bin's working area), used unless YoloParams::roi is set,
// and nms.txt (one number): the NMS overlap chosen for this model on its
// validation split (`binpick train`, `binpick eval-detector --choose-nms`),
// used unless YoloParams::nms_iou is set.
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/detect/detector.hpp"

namespace binpick {

struct YoloParams {
  float score_threshold = 0.25f;
  // Box IoU above which a lower-scoring box of the same class is dropped.
  // < 0: the model folder's nms.txt, else kDefaultNmsIou (darknet's).
  float nms_iou = -1;
  // Part of the image fed to the net (the bin's working area), resized to the
  // cfg's width x height. Empty: the whole image.
  cv::Rect roi;
};

inline constexpr float kDefaultNmsIou = 0.45f;

// Reads nms.txt (one number in (0, 1)); throws binpick::Error naming the
// file otherwise.
float read_nms_iou(const std::filesystem::path& file);

// Reads roi.txt ("x y w h", integers, positive size); throws binpick::Error
// naming the file otherwise.
cv::Rect read_roi(const std::filesystem::path& file);

class YoloDetector : public Detector {
 public:
  // Throws binpick::Error naming the files for a missing file, an unreadable
  // cfg, or weights that do not fit the cfg.
  YoloDetector(const std::filesystem::path& cfg, const std::filesystem::path& weights,
               std::vector<std::string> class_names, YoloParams params = {});
  ~YoloDetector() override;
  // From a model folder (see above).
  static std::unique_ptr<YoloDetector> from_dir(const std::filesystem::path& dir, YoloParams params = {});

  std::vector<Detection> detect(const cv::Mat& encoded, const Frame& frame) override;
  std::string name() const override { return "yolo"; }
  // From the highest objectness of any cell and anchor: a class score is at
  // most its objectness, and OpenCV DNN's region layer returns class scores
  // below its own threshold (0.2 here) as 0, so objectness is what still
  // says how near a half-revealed ring is.
  double last_logit_margin() const override { return margin_; }
  const std::vector<std::string>& class_names() const { return names_; }
  const cv::Rect& roi() const { return p_.roi; }
  float nms_iou() const { return p_.nms_iou; }
  cv::Size input_size() const { return input_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::vector<std::string> names_;
  YoloParams p_;
  cv::Size input_;
  double margin_ = std::nan("");
};

}  // namespace binpick
