#include "bench/dataset/coco_rle.hpp"

namespace binpick {

std::vector<uint32_t> rle_counts(const cv::Mat& m) {
  std::vector<uint32_t> counts;
  uchar prev = 0;
  uint32_t run = 0;
  for (int u = 0; u < m.cols; ++u)  // column-major (Fortran order)
    for (int v = 0; v < m.rows; ++v) {
      const uchar b = m.at<uchar>(v, u) ? 1 : 0;
      if (b != prev) {
        counts.push_back(run);
        run = 0;
        prev = b;
      }
      ++run;
    }
  counts.push_back(run);
  return counts;
}

std::string rle_to_string(const std::vector<uint32_t>& cnts) {
  std::string s;
  for (size_t i = 0; i < cnts.size(); ++i) {
    long x = static_cast<long>(cnts[i]);
    if (i > 2) x -= static_cast<long>(cnts[i - 2]);
    bool more = true;
    while (more) {
      long c = x & 0x1f;
      x >>= 5;
      more = (c & 0x10) ? x != -1 : x != 0;
      if (more) c |= 0x20;
      s.push_back(static_cast<char>(c + 48));
    }
  }
  return s;
}

std::vector<uint32_t> rle_from_string(const std::string& s) {
  std::vector<uint32_t> cnts;
  size_t p = 0;
  while (p < s.size()) {
    long x = 0;
    int k = 0;
    bool more = true;
    while (more) {
      const long c = static_cast<long>(s[p]) - 48;
      x |= (c & 0x1f) << (5 * k);
      more = c & 0x20;
      ++p;
      ++k;
      if (!more && (c & 0x10)) x |= -1L << (5 * k);
    }
    if (cnts.size() > 2) x += static_cast<long>(cnts[cnts.size() - 2]);
    cnts.push_back(static_cast<uint32_t>(x));
  }
  return cnts;
}

cv::Mat rle_decode(const std::vector<uint32_t>& counts, int h, int w) {
  cv::Mat m(h, w, CV_8U, cv::Scalar(0));
  size_t idx = 0;
  uchar val = 0;
  for (uint32_t c : counts) {
    for (uint32_t k = 0; k < c && idx < size_t(h) * w; ++k, ++idx)
      if (val) m.at<uchar>(static_cast<int>(idx % h), static_cast<int>(idx / h)) = 255;
    val ^= 1;
  }
  return m;
}

}  // namespace binpick
