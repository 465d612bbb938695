#include "bench/dataset/bop_reader.hpp"

#include <cstdio>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "pipeline/sources/file_source.hpp"
#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"

namespace binpick {
namespace fs = std::filesystem;

namespace {

nlohmann::json load(const fs::path& p) {
  std::error_code ec;
  if (!fs::exists(p, ec)) throw make_error(p.string(), "file not found", "Is this a BOP scene folder?");
  try {
    return nlohmann::json::parse(read_file(p));
  } catch (const nlohmann::json::exception& e) {
    throw make_error(p.string(), std::string("malformed JSON: ") + e.what(), "Regenerate the file");
  }
}

std::string id6(int i) {
  char b[16];
  std::snprintf(b, sizeof(b), "%06d", i);
  return b;
}

cv::Rect rect(const nlohmann::json& j) { return {j[0].get<int>(), j[1].get<int>(), j[2].get<int>(), j[3].get<int>()}; }

}  // namespace

BopFrame read_bop_frame(const fs::path& dir, int im_id) {
  const std::string key = std::to_string(im_id);
  const auto cam = load(dir / "scene_camera.json");
  const auto gt = load(dir / "scene_gt.json");
  const auto info = load(dir / "scene_gt_info.json");
  if (!cam.contains(key) || !gt.contains(key))
    throw make_error((dir / "scene_gt.json").string(), "no image " + key, "Check the image id");
  BopFrame f;
  // The images and camera come through the pipeline's own FileSource.
  const Frame frame = FileSource(dir).read(im_id);
  f.K = frame.camera.K();
  f.depth_scale = cam[key].value("depth_scale", 1.0);
  f.depth_mm = frame.depth_mm;
  f.ir = frame.ir;
  for (size_t g = 0; g < gt[key].size(); ++g) {
    const auto& e = gt[key][g];
    BopObjectGt o;
    o.obj_id = e["obj_id"].get<int>();
    for (int i = 0; i < 9; ++i) o.R_cam_obj(i / 3, i % 3) = e["cam_R_m2c"][i].get<double>();
    for (int i = 0; i < 3; ++i) o.t_cam_obj_mm[i] = e["cam_t_m2c"][i].get<double>();
    if (info.contains(key) && g < info[key].size()) {
      const auto& n = info[key][g];
      o.bbox_obj = rect(n["bbox_obj"]);
      o.bbox_visib = rect(n["bbox_visib"]);
      o.px_count_all = n["px_count_all"].get<int>();
      o.px_count_valid = n["px_count_valid"].get<int>();
      o.px_count_visib = n["px_count_visib"].get<int>();
      o.visib_fract = n["visib_fract"].get<double>();
    }
    o.mask_visib = cv::imread((dir / "mask_visib" / (id6(im_id) + "_" + id6(static_cast<int>(g)) + ".png")).string(),
                              cv::IMREAD_GRAYSCALE);
    f.objects.push_back(std::move(o));
  }
  return f;
}

}  // namespace binpick
