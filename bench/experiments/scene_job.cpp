#include "bench/experiments/scene_job.hpp"

#include <chrono>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "bench/report/height_map.hpp"
#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"

namespace binpick {
namespace fs = std::filesystem;
using json = nlohmann::ordered_json;

ExperimentModels load_models(const ExperimentSpec& spec) {
  ExperimentModels out;
  std::map<std::string, int> by_path;
  for (const auto& req : spec.objects) {
    const std::string key = req.model_dir.string();
    if (!by_path.count(key)) {
      ObjectModel m;
      try {
        m = load_object_model(req.model_dir);
      } catch (const Error& e) {
        throw make_error(spec.config_file.string() + ": objects: model '" + req.model_ref + "'", e.what(), "");
      }
      by_path[key] = static_cast<int>(out.models.size());
      out.models.push_back(std::move(m));
    }
    for (int i = 0; i < req.count; ++i) out.drop_order.push_back(by_path[key]);
  }
  return out;
}

SceneResult run_scene(const ExperimentSpec& spec, const ExperimentModels& models, uint64_t seed,
                      const DropProgressFn& on_progress) {
  SceneResult r;
  r.seed = seed;
  const auto t0 = std::chrono::steady_clock::now();
  r.pile = std::make_unique<physics::Pile>(spec.bin, spec.physics, models.models);
  r.report = r.pile->drop(models.drop_order, seed, on_progress);
  r.wall_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

std::string scene_json(const ExperimentSpec& spec, const SceneResult& scene) {
  json j;
  j["format"] = "binpick.scene/1";
  j["units"] = {{"length", "mm"}, {"frame", "world: origin at the centre of the bin floor's top surface, z up"}};
  j["seed"] = scene.seed;
  const auto& b = spec.bin;
  j["bin"] = {{"inner_size_mm", {b.inner_x_mm, b.inner_y_mm}}, {"wall_height_mm", b.wall_height_mm},
              {"wall_thickness_mm", b.wall_thickness_mm}, {"floor_thickness_mm", b.floor_thickness_mm}};
  j["models"] = json::array();
  for (const auto& m : scene.pile->models())
    j["models"].push_back({{"class", m.class_name},
                           {"object_yaml", m.yaml_path.lexically_normal().string()},
                           {"diameter_mm", m.diameter_mm}});
  j["objects"] = json::array();
  for (const auto& o : scene.pile->objects()) {
    json T = json::array();
    for (double v : to_row_major(o.T_world_obj)) T.push_back(v);
    j["objects"].push_back({{"id", o.id}, {"class", o.class_name}, {"model", o.model_index},
                            {"T_world_obj", T}, {"at_rest", o.at_rest}, {"in_bin", o.in_bin}});
  }
  const auto& r = scene.report;
  j["settle"] = {{"settled", r.settled}, {"sim_time_s", r.sim_time_s}, {"steps", r.steps},
                 {"left_bin", r.left_bin}, {"not_at_rest", r.not_at_rest}};
  j["config_file"] = spec.config_file.string();
  j["config"] = json::parse(experiment_to_json(spec));
  return j.dump(1) + "\n";
}

std::vector<unsigned char> scene_topview_png(const SceneResult& scene) {
  const auto& b = scene.pile->bin();
  std::vector<PlacedMesh> meshes;
  for (const auto& o : scene.pile->objects())
    meshes.push_back({&scene.pile->models()[o.model_index].mesh, o.T_world_obj, o.id});
  const double x = b.inner_x_mm / 2 + b.wall_thickness_mm, y = b.inner_y_mm / 2 + b.wall_thickness_mm;
  HeightMap hm = render_height_map(meshes, -x, x, -y, y, 2.0, 0.0);
  // Walls at their height, so the bin outline is visible.
  for (int v = 0; v < hm.height_mm.rows; ++v)
    for (int u = 0; u < hm.height_mm.cols; ++u) {
      const double px = hm.origin_x_mm + (u + 0.5) / hm.px_per_mm, py = hm.origin_y_mm - (v + 0.5) / hm.px_per_mm;
      if (std::abs(px) > b.inner_x_mm / 2 || std::abs(py) > b.inner_y_mm / 2) {
        hm.height_mm.at<float>(v, u) = static_cast<float>(b.wall_height_mm);
        hm.id.at<int>(v, u) = -2;
      }
    }
  double top = 0;
  for (const auto& o : scene.pile->objects()) top = std::max(top, o.T_world_obj.translation().z());
  return height_map_png(hm, 0.0, std::max(b.wall_height_mm, top + 20.0));
}

void write_scene(const fs::path& out_dir, const ExperimentSpec& spec, const SceneResult& scene) {
  // Build everything in memory first: a failure leaves no output behind.
  const std::string js = scene_json(spec, scene);
  const std::vector<unsigned char> png = scene_topview_png(scene);
  const auto created = create_directories_tracked(out_dir);
  try {
    write_file_atomic(out_dir / "topview.png", png);
    write_file_atomic(out_dir / "scene.json", js);
  } catch (...) {
    std::error_code ec;
    fs::remove(out_dir / "topview.png", ec);
    remove_created_directories(created);
    throw;
  }
}

std::string scene_summary(const ExperimentSpec& spec, const SceneResult& scene) {
  const auto objs = scene.pile->objects();
  int in_bin = 0, at_rest = 0;
  for (const auto& o : objs) {
    in_bin += o.in_bin;
    at_rest += o.at_rest;
  }
  std::ostringstream s;
  s << "scene " << spec.name << " (seed " << scene.seed << "): " << objs.size() << " objects, " << in_bin
    << " in the bin, " << at_rest << " at rest\n";
  s << "  settled: " << (scene.report.settled ? "yes" : "NO") << " after " << scene.report.sim_time_s
    << " s simulated (" << scene.report.steps << " steps at " << spec.physics.substep_hz << " Hz)\n";
  s << "  wall time: " << scene.wall_time_s << " s\n";
  if (!scene.report.left_bin.empty()) {
    s << "  left the bin:";
    for (int id : scene.report.left_bin) s << " " << id;
    s << "\n";
  }
  if (!scene.report.not_at_rest.empty()) {
    s << "  still moving:";
    for (int id : scene.report.not_at_rest) s << " " << id;
    s << "\n";
  }
  return s.str();
}

}  // namespace binpick
