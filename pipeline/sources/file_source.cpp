#include "pipeline/sources/file_source.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"
#include "pipeline/types/parse_id.hpp"

namespace binpick {
namespace fs = std::filesystem;

FileSource::FileSource(const fs::path& dir) : dir_(dir) {
  const fs::path cam_file = dir / "scene_camera.json";
  std::error_code ec;
  if (!fs::is_regular_file(cam_file, ec))
    throw make_error(cam_file.string(), "not found", "Pass a BOP scene folder (it holds scene_camera.json and depth/)");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(read_file(cam_file));
  } catch (const nlohmann::json::exception& e) {
    throw make_error(cam_file.string(), std::string("malformed JSON: ") + e.what(), "Regenerate or fix the file");
  }
  std::vector<std::pair<int, Cam>> entries;
  for (auto it = j.begin(); it != j.end(); ++it) {
    Cam c;
    const std::string where = cam_file.string() + ": image " + it.key();
    const int id = parse_id(it.key());
    if (id < 0)
      throw make_error(where, "the key is not an image id", "Keys of scene_camera.json are image ids, e.g. \"0\"");
    try {
      const auto& K = it.value().at("cam_K");
      c.camera.fx = K.at(0).get<double>();
      c.camera.cx = K.at(2).get<double>();
      c.camera.fy = K.at(4).get<double>();
      c.camera.cy = K.at(5).get<double>();
      c.depth_scale = it.value().value("depth_scale", 1.0);
      c.camera.k1 = c.camera.k2 = c.camera.k3 = c.camera.p1 = c.camera.p2 = 0;
      if (it.value().contains("cam_dist")) {
        const auto& d = it.value()["cam_dist"];
        c.camera.k1 = d.at(0).get<double>();
        c.camera.k2 = d.at(1).get<double>();
        c.camera.p1 = d.at(2).get<double>();
        c.camera.p2 = d.at(3).get<double>();
        c.camera.k3 = d.at(4).get<double>();
      }
    } catch (const std::exception& e) {
      throw make_error(where, std::string("bad entry: ") + e.what(), "Each entry needs cam_K (9 numbers) and depth_scale");
    }
    const CameraModel& k = c.camera;
    if (!(k.fx > 0) || !(k.fy > 0) || !std::isfinite(k.fx) || !std::isfinite(k.fy) || !std::isfinite(k.cx) ||
        !std::isfinite(k.cy))
      throw make_error(where, "cam_K needs fx, fy > 0 and finite cx, cy",
                       "cam_K is [fx, 0, cx, 0, fy, cy, 0, 0, 1] in pixels");
    // Up to 100 mm a unit: 6.5 km at 65535, past any sensor's range.
    if (!(c.depth_scale > 0 && c.depth_scale <= 100))
      throw make_error(where, "depth_scale must be > 0 and <= 100 (mm per PNG unit)", "BOP's is e.g. 0.1 or 1");
    entries.emplace_back(id, c);
  }
  if (entries.empty())
    throw make_error(cam_file.string(), "lists no images", "Pass a BOP scene folder with at least one frame");
  // A scene with ir/ has an IR image for every frame; a missing one is a
  // lost file, not a frame without IR.
  has_ir_ = fs::is_directory(dir / "ir", ec) && !fs::is_empty(dir / "ir", ec);
  std::sort(entries.begin(), entries.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  for (auto& [id, c] : entries) {
    ids_.push_back(id);
    cams_.push_back(c);
  }
}

Frame FileSource::read(int im_id) const {
  const auto it = std::find(ids_.begin(), ids_.end(), im_id);
  if (it == ids_.end())
    throw make_error((dir_ / "scene_camera.json").string(), "no image " + std::to_string(im_id), "Check the image id");
  const Cam& c = cams_[static_cast<size_t>(it - ids_.begin())];
  char name[32];
  std::snprintf(name, sizeof(name), "%06d.png", im_id);
  Frame f;
  f.camera = c.camera;
  const fs::path dpath = dir_ / "depth" / name;
  const cv::Mat d16 = cv::imread(dpath.string(), cv::IMREAD_UNCHANGED);
  if (d16.empty() || d16.type() != CV_16U)
    throw make_error(dpath.string(), "missing or not a 16-bit depth PNG", "BOP depth images are uint16 PNGs");
  d16.convertTo(f.depth_mm, CV_32F, c.depth_scale);
  f.camera.width = d16.cols;
  f.camera.height = d16.rows;
  if (f.camera.has_distortion())
    if (const auto px = f.camera.border_pixel_without_finite_ray())
      throw make_error((dir_ / "scene_camera.json").string() + ": image " + std::to_string(im_id),
                       "cam_dist gives pixel (" + std::to_string(px->x()) + ", " + std::to_string(px->y()) +
                           ") no finite ray",
                       "cam_dist is OpenCV's [k1, k2, p1, p2, k3]; check its values");
  const fs::path ipath = dir_ / "ir" / name;
  std::error_code ec;
  if (has_ir_ || fs::exists(ipath, ec)) {
    const cv::Mat ir = cv::imread(ipath.string(), cv::IMREAD_UNCHANGED);
    if (ir.empty() || ir.size() != d16.size() || ir.type() != CV_16U)
      throw make_error(ipath.string(), "missing, unreadable, or not a 16-bit IR PNG of the depth image's size",
                       "IR images are uint16 PNGs (Kinect v2 amplitude, 0-65535), one per depth image");
    ir.convertTo(f.ir, CV_32F);
  } else {
    f.ir = cv::Mat(d16.size(), CV_32F, cv::Scalar(0));
  }
  f.timestamp_s = im_id / 30.0;  // Kinect v2 frame rate; BOP stores no time stamps
  f.source_id = dir_.string() + "#" + std::to_string(im_id);
  return f;
}

cv::Mat bop_depth16(const cv::Mat& depth_mm, double depth_scale) {
  cv::Mat d16(depth_mm.size(), CV_16U);
  for (int v = 0; v < depth_mm.rows; ++v)
    for (int u = 0; u < depth_mm.cols; ++u)
      d16.at<uint16_t>(v, u) =
          static_cast<uint16_t>(std::lround(std::clamp(depth_mm.at<float>(v, u) / depth_scale, 0.0, 65535.0)));
  return d16;
}

std::vector<std::pair<std::string, std::vector<unsigned char>>> bop_scene_files(const std::vector<Frame>& frames,
                                                                                 double depth_scale) {
  if (frames.empty()) throw make_error("recording", "no frames", "Record at least one frame");
  if (!(depth_scale > 0)) throw make_error("recording", "depth_scale must be > 0", "");
  std::vector<std::pair<std::string, std::vector<unsigned char>>> files;
  nlohmann::ordered_json cams;
  for (size_t i = 0; i < frames.size(); ++i) {
    const Frame& f = frames[i];
    if (f.depth_mm.type() != CV_32F || f.ir.type() != CV_32F || f.depth_mm.size() != f.ir.size() ||
        f.depth_mm.empty())
      throw make_error("recording frame " + std::to_string(i), "depth and IR must be CV_32F images of one size",
                       "Pass frames as a source gives them");
    const CameraModel& c = f.camera;
    cams[std::to_string(i)] = {{"cam_K", {c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0}},
                               {"depth_scale", depth_scale},
                               {"cam_dist", {c.k1, c.k2, c.p1, c.p2, c.k3}}};
    char name[32];
    std::snprintf(name, sizeof(name), "%06zu.png", i);
    cv::Mat ir16;
    f.ir.convertTo(ir16, CV_16U);  // saturating round
    for (const auto& [folder, img] : {std::pair<const char*, cv::Mat>{"depth/", bop_depth16(f.depth_mm, depth_scale)},
                                      std::pair<const char*, cv::Mat>{"ir/", ir16}}) {
      std::vector<unsigned char> png;
      if (!cv::imencode(".png", img, png)) throw make_error("recording frame " + std::to_string(i), "PNG encoding failed", "");
      files.emplace_back(std::string(folder) + name, std::move(png));
    }
  }
  const std::string js = cams.dump(2) + "\n";
  files.emplace_back("scene_camera.json", std::vector<unsigned char>(js.begin(), js.end()));
  return files;
}

bool FileSource::next(Frame& frame) {
  if (next_ >= ids_.size()) return false;
  frame = read(ids_[next_++]);
  return true;
}

}  // namespace binpick
