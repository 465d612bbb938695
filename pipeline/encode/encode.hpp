#pragma once
// Section 2.1 of the paper: the 3-channel encoded image built from Kinect
// depth and IR.
//
//   ch1 = (Depth_input - Depth_min) / (Depth_max - Depth_min)          (Eq. 1)
//   ch2 = IR normalized: IR / ir_max
//   ch3 = ch2 with the background removed by thresholds                  (Eq. 2)
//
// Reading of Eq. 2 (the paper gives no formula): a pixel is background, and
// ch3 = 0, when its depth is invalid, outside the working area
// [Depth_min, Depth_max], or darker than ir_threshold; elsewhere ch3 = ch2.
// The depth-based filter (2.2) then zeroes ch3 further where depth > t.
//
// Each channel is clamped to [0, 1] and stored as 8 bits. The cv::Mat's
// channel k holds ch(k+1). cv::imwrite treats it as BGR, so the PNG's RGB
// is (ch3, ch2, ch1): darknet (which loads RGB) sees that order, and an
// OpenCV DNN detector must pass swapRB = true to see the same.
#include <opencv2/core.hpp>

namespace binpick {

struct EncodeParams {
  double depth_min_mm = 550;   // working area start (Depth_min)
  double depth_max_mm = 720;   // working area end (Depth_max)
  double ir_max = 30000;       // IR value that maps to 1 in ch2 / ch3
  double ir_threshold = 1500;  // Eq. 2: darker pixels are background in ch3
};

// Encoded image, CV_8UC3; channel k (0-based, as stored in the cv::Mat) holds ch(k+1).
cv::Mat encode_frame(const cv::Mat& depth_mm, const cv::Mat& ir, const EncodeParams& p);

// Section 2.2: ch3 pixels deeper than t_mm (or with invalid depth) set to 0.
// Returns the number of ch3 pixels that the filter changed.
int depth_filter(cv::Mat& encoded, const cv::Mat& depth_mm, double t_mm);

}  // namespace binpick
