#pragma once
// Sensor profiles (assets/sensors/*.yaml) -> sensor::ToFParams. Strict like
// experiment configs: unknown keys are errors naming file, line and key path.
#include <filesystem>
#include <string>

#include "sim/sensor/tof_sensor.hpp"

namespace binpick {

sensor::ToFParams load_sensor_profile(const std::filesystem::path& file);
sensor::ToFParams parse_sensor_profile(const std::string& yaml_text, const std::string& file);
// The resolved profile as JSON text (scene/frame metadata).
std::string sensor_profile_to_json(const sensor::ToFParams& p);
// The profile as a sensor profile file that load_sensor_profile reads back
// to the same ToFParams: every key, in the shipped profiles' order.
std::string sensor_profile_to_yaml(const sensor::ToFParams& p);

}  // namespace binpick
