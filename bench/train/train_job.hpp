#pragma once
// `binpick train`: train binpick's YOLO detector with Debian's darknet on a
// binpick Darknet dataset and keep the checkpoint with the best validation AP.
//   OUT/NAME.cfg      the generated network (bench/train/darknet_cfg.hpp)
//   OUT/NAME.weights  the best checkpoint by AP@0.5 on the dataset's valid.txt
//   OUT/NAME.names    the classes
//   OUT/roi.txt       the working area the net sees (from the dataset; YoloDetector::from_dir reads it)
//   OUT/nms.txt       the NMS overlap with the best AP for that checkpoint, on the same split (from_dir reads it)
//   OUT/train.log     darknet's output, as it ran
//   OUT/loss.png      the average loss per iteration
//   OUT/eval.json     AP per checkpoint, the chosen one, the command
// darknet writes a checkpoint every 100 iterations up to 1000 (then every
// 10000) and a final one; each is evaluated through the pipeline's
// YoloDetector (OpenCV DNN), as the pipeline will run it.
#include <filesystem>
#include <string>

#include "bench/train/darknet_cfg.hpp"
#include "pipeline/detect/yolo_detector.hpp"

namespace binpick {

struct TrainOptions {
  std::filesystem::path dataset, out;
  YoloNetSpec net;               // classes are taken from the dataset; width/height <= 0: auto (roi.txt)
  // Fine-tuning: start from these weights (e.g. a shipped model's) instead
  // of random ones; darknet's -clear restarts its iteration count, so the
  // schedule (burn-in, rate steps, checkpoints) runs from 0.
  std::filesystem::path init_weights;
  std::string command;           // written into eval.json
  std::string darknet = "darknet";
};

struct TrainReport {
  int iterations_run = 0;
  int checkpoints = 0;
  int best_iteration = 0;
  double best_ap = 0;             // at darknet's NMS overlap, 0.45
  float nms_iou = kDefaultNmsIou;  // then chosen on the same split
  double best_ap_at_nms = 0;
  double final_loss = 0;
  double wall_s = 0;
};

// The Darknet part of a binpick dataset: DIR/darknet, or DIR itself when it
// holds obj.names (a bare Darknet split).
std::filesystem::path darknet_folder(const std::filesystem::path& dataset);

// nms.txt's text: the overlap to 2 decimals.
std::string nms_text(float nms_iou);

// Throws binpick::Error for a missing or empty dataset, labels outside
// [0, 1], darknet not installed, or a darknet run that fails.
TrainReport run_training(const TrainOptions& options);

}  // namespace binpick
