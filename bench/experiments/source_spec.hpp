#pragma once
// `--source` of `binpick run` and `binpick noise`: sim:CONFIG.yaml,
// file:DIR (a recorded BOP scene or dataset) or kinect[:SERIAL].
#include <filesystem>
#include <string>

#include "pipeline/types/error.hpp"

namespace binpick {

struct SourceSpec {
  bool sim = false, file = false, kinect = false;
  std::filesystem::path path;  // sim: the config; file: the folder
  std::string serial;          // kinect: empty for the first device
};

inline SourceSpec parse_source(const std::string& text) {
  SourceSpec s;
  s.sim = text.rfind("sim:", 0) == 0;
  s.file = text.rfind("file:", 0) == 0;
  s.kinect = text == "kinect" || text.rfind("kinect:", 0) == 0;
  if (!s.sim && !s.file && !s.kinect)
    throw make_error("--source " + text, "unknown source", "Use file:DIR, sim:CONFIG.yaml or kinect[:SERIAL]");
  if (s.sim) s.path = text.substr(4);
  if (s.file) s.path = text.substr(5);
  if (s.kinect && text.size() > 7) s.serial = text.substr(7);
  if ((s.sim || s.file) && s.path.empty())
    throw make_error("--source " + text, s.sim ? "names no config" : "names no folder",
                     s.sim ? "Use sim:CONFIG.yaml" : "Use file:DIR, a recorded scene or dataset folder");
  return s;
}

}  // namespace binpick
