#include "bench/config/sensor_profile.hpp"

#include <nlohmann/json.hpp>

#include "pipeline/config/yaml_reader.hpp"
#include "pipeline/types/error.hpp"

namespace binpick {
namespace {

// Reads the switch and scale of an effect section; returns the section so
// the caller reads the effect's own parameters from it.
YamlMap effect(YamlMap& y, const char* key, sensor::Effect& e) {
  YamlMap m = y.map(key);
  e.enabled = m.boolean("enabled", e.enabled);  // the effect's default when the profile is silent
  // Bounded: far past the defaults the jittered rays overflow.
  e.scale = m.number("scale", 1.0, NumberRange::closed(0, 100));
  return m;
}

sensor::ToFParams from_yaml(YamlMap y) {
  sensor::ToFParams p;
  const sensor::ToFParams d;
  YamlMap c = y.map("camera");
  p.camera.width = static_cast<int>(c.integer("width", d.camera.width, 1, 8192));
  p.camera.height = static_cast<int>(c.integer("height", d.camera.height, 1, 8192));
  p.camera.fx = c.number("fx", d.camera.fx, NumberRange::positive());
  p.camera.fy = c.number("fy", d.camera.fy, NumberRange::positive());
  // The principal point lies in the image.
  p.camera.cx = c.number("cx", d.camera.cx, NumberRange::closed(0, p.camera.width));
  p.camera.cy = c.number("cy", d.camera.cy, NumberRange::closed(0, p.camera.height));
  p.camera.k1 = c.number("k1", d.camera.k1);
  p.camera.k2 = c.number("k2", d.camera.k2);
  p.camera.k3 = c.number("k3", d.camera.k3);
  p.camera.p1 = c.number("p1", d.camera.p1);
  p.camera.p2 = c.number("p2", d.camera.p2);
  p.samples_per_pixel = static_cast<int>(y.integer("samples_per_pixel", d.samples_per_pixel, 1, 64));
  p.ir_at_1m = y.number("ir_at_1m", d.ir_at_1m, NumberRange::positive());
  const auto f = y.numbers("modulation_mhz", std::vector<double>{80, 16, 120}, 3, NumberRange::positive());
  p.modulation_mhz = {f[0], f[1], f[2]};
  YamlMap m_ir_shot_noise = effect(y, "ir_shot_noise", p.ir_shot_noise);
  p.ir_shot_gain = m_ir_shot_noise.number("gain", d.ir_shot_gain, NumberRange::positive());
  effect(y, "axial_noise", p.axial_noise);
  YamlMap m_amplitude_noise = effect(y, "amplitude_noise", p.amplitude_noise);
  p.amplitude_noise_k = m_amplitude_noise.number("k_mm", d.amplitude_noise_k, NumberRange::non_negative());
  p.amplitude_noise_floor_mm = m_amplitude_noise.number("floor_mm", d.amplitude_noise_floor_mm, NumberRange::non_negative());
  YamlMap m_lateral_noise = effect(y, "lateral_noise", p.lateral_noise);
  p.lateral_sigma_px = m_lateral_noise.number("sigma_px", d.lateral_sigma_px, NumberRange::non_negative());
  effect(y, "mixed_pixels", p.mixed_pixels);
  YamlMap m_multipath = effect(y, "multipath", p.multipath);
  p.multipath_rays = static_cast<int>(m_multipath.integer("rays", d.multipath_rays, 1, 64));
  p.multipath_static = m_multipath.boolean("static", d.multipath_static);
  YamlMap m_low_amplitude = effect(y, "low_amplitude", p.low_amplitude);
  p.ab_threshold = m_low_amplitude.number("ab_threshold", d.ab_threshold, NumberRange::non_negative());
  YamlMap m_range_limits = effect(y, "range_limits", p.range_limits);
  p.min_range_mm = m_range_limits.number("min_mm", d.min_range_mm, NumberRange::non_negative());
  p.max_range_mm = m_range_limits.number("max_mm", d.max_range_mm, NumberRange::positive());
  if (p.min_range_mm >= p.max_range_mm)
    throw make_error(m_range_limits.where("min_mm"), "must be smaller than max_mm, or no depth is valid",
                     "Kinect v2: min_mm 500, max_mm 4500");
  YamlMap m_bilateral = effect(y, "bilateral_filter", p.bilateral_filter);
  p.bilateral_exp = m_bilateral.number("exp", d.bilateral_exp, NumberRange::closed(0, 100));
  p.bilateral_ab_threshold = m_bilateral.number("ab_threshold", d.bilateral_ab_threshold, NumberRange::non_negative());
  p.bilateral_max_edge = m_bilateral.number("max_edge", d.bilateral_max_edge, NumberRange::positive());
  YamlMap m_flying_pixel_filter = effect(y, "flying_pixel_filter", p.flying_pixel_filter);
  p.edge_ab_avg_min_value = m_flying_pixel_filter.number("edge_ab_avg_min_value", d.edge_ab_avg_min_value, NumberRange::non_negative());
  p.edge_ab_std_dev_threshold = m_flying_pixel_filter.number("edge_ab_std_dev_threshold", d.edge_ab_std_dev_threshold, NumberRange::non_negative());
  p.edge_close_delta_mm = m_flying_pixel_filter.number("edge_close_delta_mm", d.edge_close_delta_mm, NumberRange::non_negative());
  p.edge_far_delta_mm = m_flying_pixel_filter.number("edge_far_delta_mm", d.edge_far_delta_mm, NumberRange::non_negative());
  p.edge_max_delta_mm = m_flying_pixel_filter.number("edge_max_delta_mm", d.edge_max_delta_mm, NumberRange::non_negative());
  p.edge_avg_delta_mm = m_flying_pixel_filter.number("edge_avg_delta_mm", d.edge_avg_delta_mm, NumberRange::non_negative());
  YamlMap m_quantization = effect(y, "quantization", p.quantization);
  p.quantization_mm = m_quantization.number("step_mm", d.quantization_mm, NumberRange::positive());
  YamlMap m_depth_offset = effect(y, "depth_offset", p.depth_offset);
  p.depth_offset_mm = m_depth_offset.number("offset_mm", d.depth_offset_mm);
  y.finish();
  try {
    sensor::ToFSensor::check(p);
  } catch (const Error& e) {
    throw Error(y.file() + ": " + e.what());
  }
  return p;
}

}  // namespace

sensor::ToFParams load_sensor_profile(const std::filesystem::path& file) { return from_yaml(YamlMap::load_file(file)); }
sensor::ToFParams parse_sensor_profile(const std::string& text, const std::string& file) {
  return from_yaml(YamlMap::load_string(text, file));
}

std::string sensor_profile_to_json(const sensor::ToFParams& p) {
  nlohmann::ordered_json j;
  const auto& c = p.camera;
  j["camera"] = {{"width", c.width}, {"height", c.height}, {"fx", c.fx}, {"fy", c.fy}, {"cx", c.cx},
                 {"cy", c.cy}, {"k1", c.k1}, {"k2", c.k2}, {"k3", c.k3}, {"p1", c.p1}, {"p2", c.p2}};
  j["samples_per_pixel"] = p.samples_per_pixel;
  j["ir_at_1m"] = p.ir_at_1m;
  j["modulation_mhz"] = p.modulation_mhz;
  auto e = [](const sensor::Effect& x) { return nlohmann::ordered_json{{"enabled", x.enabled}, {"scale", x.scale}}; };
  j["ir_shot_noise"] = e(p.ir_shot_noise);
  j["ir_shot_noise"]["gain"] = p.ir_shot_gain;
  j["axial_noise"] = e(p.axial_noise);
  j["amplitude_noise"] = e(p.amplitude_noise);
  j["amplitude_noise"]["k_mm"] = p.amplitude_noise_k;
  j["amplitude_noise"]["floor_mm"] = p.amplitude_noise_floor_mm;
  j["lateral_noise"] = e(p.lateral_noise);
  j["lateral_noise"]["sigma_px"] = p.lateral_sigma_px;
  j["mixed_pixels"] = e(p.mixed_pixels);
  j["multipath"] = e(p.multipath);
  j["multipath"]["rays"] = p.multipath_rays;
  j["multipath"]["static"] = p.multipath_static;
  j["low_amplitude"] = e(p.low_amplitude);
  j["low_amplitude"]["ab_threshold"] = p.ab_threshold;
  j["range_limits"] = e(p.range_limits);
  j["range_limits"]["min_mm"] = p.min_range_mm;
  j["range_limits"]["max_mm"] = p.max_range_mm;
  j["bilateral_filter"] = e(p.bilateral_filter);
  j["bilateral_filter"]["exp"] = p.bilateral_exp;
  j["bilateral_filter"]["ab_threshold"] = p.bilateral_ab_threshold;
  j["bilateral_filter"]["max_edge"] = p.bilateral_max_edge;
  j["flying_pixel_filter"] = e(p.flying_pixel_filter);
  j["quantization"] = e(p.quantization);
  j["quantization"]["step_mm"] = p.quantization_mm;
  j["depth_offset"] = e(p.depth_offset);
  j["depth_offset"]["offset_mm"] = p.depth_offset_mm;
  return j.dump();
}

std::string sensor_profile_to_yaml(const sensor::ToFParams& p) {
  nlohmann::ordered_json j = nlohmann::ordered_json::parse(sensor_profile_to_json(p));
  auto& f = j["flying_pixel_filter"];  // the JSON leaves these out (its readers need only the switch)
  f["edge_ab_avg_min_value"] = p.edge_ab_avg_min_value;
  f["edge_ab_std_dev_threshold"] = p.edge_ab_std_dev_threshold;
  f["edge_close_delta_mm"] = p.edge_close_delta_mm;
  f["edge_far_delta_mm"] = p.edge_far_delta_mm;
  f["edge_max_delta_mm"] = p.edge_max_delta_mm;
  f["edge_avg_delta_mm"] = p.edge_avg_delta_mm;
  // Sections as block mappings; scalars and lists as JSON writes them (the
  // shortest text that reads back to the same double), which YAML reads.
  std::string y;
  for (const auto& [key, value] : j.items()) {
    if (!value.is_object()) {
      y += key + ": " + value.dump() + "\n";
      continue;
    }
    y += key + ":\n";
    for (const auto& [k, v] : value.items()) y += "  " + k + ": " + v.dump() + "\n";
  }
  return y;
}

}  // namespace binpick
