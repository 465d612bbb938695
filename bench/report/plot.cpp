#include "bench/report/plot.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace binpick::plot {

namespace {
std::vector<unsigned char> png(const cv::Mat& img) {
  std::vector<unsigned char> buf;
  cv::imencode(".png", img, buf);
  return buf;
}
void text(cv::Mat& img, const std::string& s, cv::Point at, double size = 0.45) {
  cv::putText(img, s, at, cv::FONT_HERSHEY_SIMPLEX, size, {0, 0, 0}, 1, cv::LINE_AA);
}
}  // namespace

std::vector<unsigned char> bars(const std::string& title, const std::vector<std::string>& labels,
                                const std::vector<double>& values, double y_max) {
  const int bw = 70, L = 50, B = 110, T = 40, H = 260;
  const int W = L + 20 + bw * static_cast<int>(std::max<size_t>(1, values.size()));
  cv::Mat img(T + H + B, W, CV_8UC3, cv::Scalar(255, 255, 255));
  text(img, title, {10, 25}, 0.55);
  cv::line(img, {L, T}, {L, T + H}, {0, 0, 0});
  cv::line(img, {L, T + H}, {W - 10, T + H}, {0, 0, 0});
  for (int k = 0; k <= 4; ++k) {
    const int y = T + H - H * k / 4;
    cv::line(img, {L - 4, y}, {W - 10, y}, {220, 220, 220});
    char b[16];
    std::snprintf(b, sizeof(b), "%g", y_max * k / 4);
    text(img, b, {5, y + 4}, 0.4);
  }
  for (size_t i = 0; i < values.size(); ++i) {
    const int x = L + 10 + bw * static_cast<int>(i);
    const int h = static_cast<int>(H * std::clamp(values[i] / y_max, 0.0, 1.0));
    cv::rectangle(img, {x, T + H - h}, {x + bw - 16, T + H}, {200, 140, 60}, -1);
    char b[16];
    std::snprintf(b, sizeof(b), "%.1f", values[i]);
    text(img, b, {x, T + H - h - 5}, 0.4);
    // Labels run downwards, one word a line.
    std::string rest = labels[i];
    int line = 0;
    while (!rest.empty() && line < 5) {
      const size_t sp = rest.find(' ');
      text(img, rest.substr(0, sp), {x, T + H + 18 + 16 * line++}, 0.38);
      rest = sp == std::string::npos ? "" : rest.substr(sp + 1);
    }
  }
  return png(img);
}

std::vector<unsigned char> histograms(const std::vector<std::pair<std::string, std::vector<double>>>& panels) {
  const int pw = 300, ph = 220, bins = 20;
  cv::Mat img(ph, pw * static_cast<int>(std::max<size_t>(1, panels.size())), CV_8UC3, cv::Scalar(255, 255, 255));
  for (size_t p = 0; p < panels.size(); ++p) {
    std::vector<double> v;
    for (double x : panels[p].second)
      if (!std::isnan(x)) v.push_back(x);
    const int x0 = static_cast<int>(p) * pw + 30, y0 = ph - 40, hh = ph - 80, ww = pw - 50;
    text(img, panels[p].first + " (n=" + std::to_string(v.size()) + ")", {x0 - 20, 20});
    cv::line(img, {x0, y0}, {x0 + ww, y0}, {0, 0, 0});
    if (v.empty()) continue;
    std::sort(v.begin(), v.end());
    const double hi = std::max(1e-9, v[static_cast<size_t>(0.95 * (v.size() - 1))]);
    std::vector<int> count(bins, 0);
    for (double x : v) ++count[std::min(bins - 1, static_cast<int>(x / hi * bins))];
    const int cmax = *std::max_element(count.begin(), count.end());
    for (int b = 0; b < bins; ++b) {
      const int h = hh * count[b] / std::max(1, cmax);
      cv::rectangle(img, {x0 + ww * b / bins, y0 - h}, {x0 + ww * (b + 1) / bins - 1, y0}, {60, 160, 60}, -1);
    }
    char b[48];
    std::snprintf(b, sizeof(b), "0 .. %.2f (last bin: more)", hi);
    text(img, b, {x0, y0 + 18}, 0.38);
    std::snprintf(b, sizeof(b), "max count %d", cmax);
    text(img, b, {x0, 40}, 0.38);
  }
  return png(img);
}

}  // namespace binpick::plot
