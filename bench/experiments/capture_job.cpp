#include "bench/experiments/capture_job.hpp"

#include <chrono>

#include "pipeline/sources/file_source.hpp"
#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"

namespace binpick {
namespace fs = std::filesystem;

void write_recording(const fs::path& dir, const std::vector<Frame>& frames) {
  check_new_output_folder(dir);
  const auto files = bop_scene_files(frames);  // everything encoded before the first write
  std::vector<FolderFile> ff;
  for (const auto& [name, bytes] : files) ff.push_back({name, bytes_of(bytes)});
  write_new_folder(dir, ff, {"depth", "ir"});
}

CaptureReport run_capture(const CaptureOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  if (o.out.empty()) throw make_error("--out", "missing", "Pass an output folder");
  if (o.frames < 1) throw make_error("--frames " + std::to_string(o.frames), "must be >= 1", "");
  check_new_output_folder(o.out);  // before the device: a capture must not fail only at its end
  Freenect2Source source(o.kinect);
  std::vector<Frame> frames;
  for (int k = 0; k < o.frames; ++k) frames.push_back(source.next());
  write_recording(o.out, frames);
  CaptureReport r;
  r.frames = o.frames;
  r.serial = source.serial();
  r.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

}  // namespace binpick
