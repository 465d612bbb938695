#pragma once
// Small PNG plots for the reports, drawn with OpenCV (no Python needed).
#include <string>
#include <utility>
#include <vector>

namespace binpick::plot {

// A bar chart: one bar per label, values in [0, y_max], the value on each bar.
std::vector<unsigned char> bars(const std::string& title, const std::vector<std::string>& labels,
                                const std::vector<double>& values, double y_max);

// One histogram panel per (title, samples); NaNs are skipped; 20 bins from 0
// to the 95th percentile (the rest in the last bin).
std::vector<unsigned char> histograms(const std::vector<std::pair<std::string, std::vector<double>>>& panels);

}  // namespace binpick::plot
