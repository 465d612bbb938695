#include "bench/train/darknet_cfg.hpp"

#include <cmath>
#include <algorithm>
#include <fstream>
#include <sstream>

#include "pipeline/types/error.hpp"
#include "pipeline/types/rng.hpp"

namespace binpick {
namespace {

struct Conv {
  int in, out, size;
  bool bn;
};

// The conv layers in file order: the backbone, one 3x3 conv, the 1x1 head.
std::vector<Conv> convs(const YoloNetSpec& s) {
  std::vector<Conv> c;
  int in = 3;
  for (int f : s.filters) {
    c.push_back({in, f, 3, true});
    in = f;
  }
  if (s.passthrough) {
    const int fine = s.filters[static_cast<size_t>(s.pools) - 1];  // the conv before the last pool
    c.push_back({fine, s.passthrough_filters, 1, true});
    c.push_back({in + 4 * s.passthrough_filters, in, 3, true});  // over the route of both
  } else {
    c.push_back({in, in, 3, true});  // one more 3x3 at the output stride before the head
  }
  c.push_back({in, static_cast<int>(s.anchors.size() / 2) * (5 + s.classes), 1, false});
  return c;
}

}  // namespace

std::string yolo_cfg(const YoloNetSpec& s) {
  if (s.pools < 0 || s.pools > static_cast<int>(s.filters.size()))
    throw make_error("yolo cfg", "pools must be between 0 and the number of backbone convs", "");
  if (s.width % 32 || s.height % 32 || s.width <= 0 || s.height <= 0)
    throw make_error("yolo cfg", "width and height must be positive multiples of 32", "Use e.g. 224 x 192");
  if (s.iterations < 1 || s.batch < 1) throw make_error("yolo cfg", "iterations and batch must be >= 1", "");
  if (!(s.learning_rate > 0) || s.learning_rate > 1)
    throw make_error("yolo cfg", "learning rate must be in (0, 1]", "Use e.g. 0.001 (0.0002 to fine-tune)");
  if (s.classes < 1 || s.anchors.empty() || s.anchors.size() % 2)
    throw make_error("yolo cfg", "need >= 1 class and anchor pairs", "");
  if (s.passthrough && (s.pools < 1 || s.pools >= static_cast<int>(s.filters.size()) || s.passthrough_filters < 1))
    throw make_error("yolo cfg", "the passthrough needs a pool, a conv after the last pool and >= 1 filter", "");
  std::ostringstream o;
  o << "# binpick detector: YOLOv2-tiny-style backbone, [yolo] head (see bench/train/darknet_cfg.hpp)\n"
    << "[net]\nbatch=" << s.batch << "\nsubdivisions=1\nwidth=" << s.width << "\nheight=" << s.height << "\nchannels=3\n"
    << "momentum=0.9\ndecay=0.0005\nangle=0\nsaturation=1\nexposure=1\nhue=0\n"
    << "learning_rate=" << s.learning_rate << "\nburn_in=" << s.burn_in << "\nmax_batches=" << s.iterations << "\npolicy=steps\nsteps="
    << std::max(1, s.iterations * 8 / 10) << "," << std::max(1, s.iterations * 9 / 10) << "\nscales=.1,.1\n\n";
  const std::vector<Conv> c = convs(s);
  const size_t backbone = s.filters.size();
  for (size_t i = 0; i < backbone; ++i) {
    o << "[convolutional]\nbatch_normalize=1\nfilters=" << c[i].out << "\nsize=3\nstride=1\npad=1\nactivation=leaky\n\n";
    if (static_cast<int>(i) < s.pools) o << "[maxpool]\nsize=2\nstride=2\n\n";
  }
  if (s.passthrough) {
    // darknet layer indices: conv i is layer i + (pools before it).
    const auto layer = [&](int i) { return i + std::min(i, s.pools); };
    const int last = layer(static_cast<int>(backbone) - 1);
    o << "[route]\nlayers=" << layer(s.pools - 1) << "\n\n"
      << "[convolutional]\nbatch_normalize=1\nfilters=" << s.passthrough_filters
      << "\nsize=1\nstride=1\npad=1\nactivation=leaky\n\n"
      << "[reorg]\nstride=2\n\n"
      << "[route]\nlayers=-1," << last << "\n\n";
  }
  o << "[convolutional]\nbatch_normalize=1\nfilters=" << c[c.size() - 2].out
    << "\nsize=3\nstride=1\npad=1\nactivation=leaky\n\n"
    << "[convolutional]\nsize=1\nstride=1\npad=1\nfilters=" << c.back().out << "\nactivation=linear\n\n"
    << "[yolo]\nmask=";
  const int n = static_cast<int>(s.anchors.size() / 2);
  for (int i = 0; i < n; ++i) o << (i ? "," : "") << i;
  o << "\nanchors=";
  for (size_t i = 0; i < s.anchors.size(); ++i) o << (i ? "," : "") << s.anchors[i];
  o << "\nclasses=" << s.classes << "\nnum=" << n << "\njitter=.1\nignore_thresh=.7\ntruth_thresh=1\nrandom=0\n";
  return o.str();
}

size_t yolo_parameter_count(const YoloNetSpec& s) {
  size_t n = 0;
  for (const Conv& c : convs(s)) n += static_cast<size_t>(c.out) * (c.bn ? 4 : 1) + size_t(c.out) * c.in * c.size * c.size;
  return n;
}

void write_random_yolo_weights(const YoloNetSpec& s, const std::filesystem::path& file, uint64_t seed) {
  std::ofstream out(file, std::ios::binary);
  if (!out) throw make_error(file.string(), "cannot write", "Check the folder");
  const int32_t header[3] = {0, 2, 0};
  const uint64_t seen = 0;
  out.write(reinterpret_cast<const char*>(header), sizeof(header));
  out.write(reinterpret_cast<const char*>(&seen), sizeof(seen));
  Rng rng(seed);
  const auto put = [&](size_t n, float lo, float hi) {
    for (size_t i = 0; i < n; ++i) {
      const float v = lo + (hi - lo) * static_cast<float>(rng.uniform());
      out.write(reinterpret_cast<const char*>(&v), sizeof(v));
    }
  };
  for (const Conv& c : convs(s)) {
    put(c.out, -0.1f, 0.1f);  // biases
    if (c.bn) {
      put(c.out, 0.9f, 1.1f);   // scales
      put(c.out, -0.1f, 0.1f);  // rolling mean
      put(c.out, 0.9f, 1.1f);   // rolling variance
    }
    const float a = 1.0f / std::sqrt(static_cast<float>(c.in * c.size * c.size));
    put(size_t(c.out) * c.in * c.size * c.size, -a, a);
  }
}

}  // namespace binpick
