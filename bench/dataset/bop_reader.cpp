#include "bench/dataset/bop_reader.hpp"

#include <cstdio>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "pipeline/sources/file_source.hpp"
#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"
#include "pipeline/types/pose.hpp"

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

cv::Rect rect(const nlohmann::json& j) {
  return {j.at(0).get<int>(), j.at(1).get<int>(), j.at(2).get<int>(), j.at(3).get<int>()};
}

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
  if (!gt[key].is_array())
    throw make_error((dir / "scene_gt.json").string(), "image " + key + ": not a list of instances",
                     "Each image lists its instances: [{obj_id, cam_R_m2c, cam_t_m2c}, ...]");
  // scene_gt_info.json describes the same instances, one entry each, in
  // order (an image without instances may leave it out).
  const size_t n_info = info.contains(key) && info[key].is_array() ? info[key].size() : 0;
  if (n_info != gt[key].size())
    throw make_error((dir / "scene_gt_info.json").string(),
                     "image " + key + ": " + std::to_string(n_info) + " entries for the " +
                         std::to_string(gt[key].size()) + " of scene_gt.json",
                     "Regenerate scene_gt_info.json (bop_toolkit's calc_gt_info.py) for this scene");
  for (size_t g = 0; g < gt[key].size(); ++g) {
    BopObjectGt o;
    const std::string where = "image " + key + ", instance " + std::to_string(g);
    try {
      const auto& e = gt[key][g];
      o.obj_id = e.at("obj_id").get<int>();
      for (int i = 0; i < 9; ++i) o.R_cam_obj(i / 3, i % 3) = e.at("cam_R_m2c").at(i).get<double>();
      for (int i = 0; i < 3; ++i) o.t_cam_obj_mm[i] = e.at("cam_t_m2c").at(i).get<double>();
    } catch (const nlohmann::json::exception& ex) {
      throw make_error((dir / "scene_gt.json").string() + ": " + where, std::string("bad entry: ") + ex.what(),
                       "Each entry needs obj_id, cam_R_m2c (9 numbers) and cam_t_m2c (3 numbers)");
    }
    // Ground truth is held to what the estimates are (eval's CSV reader): a
    // garbled matrix would score every estimate of the instance wrongly.
    if (orthonormality_error(o.R_cam_obj) > 1e-3 || o.R_cam_obj.determinant() < 0)
      throw make_error((dir / "scene_gt.json").string() + ": " + where,
                       "cam_R_m2c is not a rotation (|R^T R - I| up to " +
                           std::to_string(orthonormality_error(o.R_cam_obj)) + ", det " +
                           std::to_string(o.R_cam_obj.determinant()) + ")",
                       "cam_R_m2c is the row-major rotation from the model to the camera");
    try {
      const auto& n = info[key][g];
      o.bbox_obj = rect(n.at("bbox_obj"));
      o.bbox_visib = rect(n.at("bbox_visib"));
      o.px_count_all = n.at("px_count_all").get<int>();
      o.px_count_valid = n.at("px_count_valid").get<int>();
      o.px_count_visib = n.at("px_count_visib").get<int>();
      o.visib_fract = n.at("visib_fract").get<double>();
    } catch (const nlohmann::json::exception& ex) {
      throw make_error((dir / "scene_gt_info.json").string() + ": " + where, std::string("bad entry: ") + ex.what(),
                       "Each entry needs bbox_obj, bbox_visib (4 integers), px_count_all, px_count_valid, "
                       "px_count_visib and visib_fract");
    }
    o.mask_visib = cv::imread((dir / "mask_visib" / (id6(im_id) + "_" + id6(static_cast<int>(g)) + ".png")).string(),
                              cv::IMREAD_GRAYSCALE);
    f.objects.push_back(std::move(o));
  }
  return f;
}

}  // namespace binpick
