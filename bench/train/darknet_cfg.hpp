#pragma once
// The detector network binpick trains with darknet: a YOLOv2-tiny-style
// backbone (3x3 conv + batch norm + leaky, 2x2 max pools) with a YOLOv3-style
// [yolo] head. Debian's darknet has an empty backward_region_layer, so the
// paper's YOLOv2 [region] head never learns on CPU (TOOLCHAIN.md); this head
// is the one deviation from the paper's network.
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace binpick {

struct YoloNetSpec {
  int width = 224, height = 192;  // multiples of 32: the working area at ~native resolution
  int classes = 1;
  std::vector<int> filters = {16, 32, 64, 128, 256};  // one 3x3 conv per entry
  // 2x2 max pools after the first `pools` convs: output stride 2^pools. At
  // stride 32 a cell is wider than a ring (20-35 px), so two rings often
  // share a cell and anchor and darknet's [yolo] layer keeps only one of
  // them: 14 % of the hex training labels (1764 of 12619); at 16, 2 % (246).
  int pools = 4;
  // YOLOv2's passthrough (its "reorg" layer): the features before the last
  // pool, squeezed by a 1x1 conv to `passthrough_filters` and stacked 2x2
  // into channels, join the last backbone features; one 3x3 conv over both
  // (in place of the extra 3x3 conv) feeds the head. The finer grid carries
  // the position of a ring within its cell, which a 16 px cell blurs.
  bool passthrough = false;
  int passthrough_filters = 32;
  // Anchors (w, h in net input pixels) for the one [yolo] scale: rings of
  // about 20-40 px, upright or tilted.
  std::vector<int> anchors = {18, 18, 26, 26, 36, 36};
  // Training: iterations (darknet's max_batches; the rate drops 10x at 80 %
  // and 90 %), images per iteration.
  int iterations = 2000;
  int batch = 16;
  int burn_in = 100;
  double learning_rate = 0.001;  // darknet's base rate (after burn-in)
};

// The cfg text for darknet and OpenCV DNN.
std::string yolo_cfg(const YoloNetSpec& spec);
// Number of float parameters of the weights file for this cfg.
size_t yolo_parameter_count(const YoloNetSpec& spec);
// A darknet weights file (version 0.2 header) with seeded random values:
// for benchmarks and tests of the loading path, not for detection.
void write_random_yolo_weights(const YoloNetSpec& spec, const std::filesystem::path& file, uint64_t seed);

}  // namespace binpick
