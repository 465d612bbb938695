#pragma once
// COCO run-length encoding of binary masks, as pycocotools writes it:
// column-major runs starting with a run of zeros, compressed to the ASCII
// form of maskApi.c rleToString.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace binpick {

std::vector<uint32_t> rle_counts(const cv::Mat& mask_u8);      // uncompressed counts
std::string rle_to_string(const std::vector<uint32_t>& counts);  // compressed "counts" string
std::vector<uint32_t> rle_from_string(const std::string& s);     // inverse (tests, readers)
cv::Mat rle_decode(const std::vector<uint32_t>& counts, int height, int width);

}  // namespace binpick
