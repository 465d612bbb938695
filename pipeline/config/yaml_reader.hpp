#pragma once
// Strict YAML reading for configs (experiment files, object.yaml). A typo is
// fatal: unknown keys, wrong types and out-of-range values throw binpick::Error
// naming the file, the line and the key path, e.g.
//   assets/experiments/x.yaml:7:3: bin.wall_height_mm: must be > 0, got -5. Fix ...
// Only config loaders use this class; algorithms take plain params structs.
#include <cstdint>
#include <filesystem>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace binpick {

struct NumberRange {
  double min = -std::numeric_limits<double>::infinity();
  double max = std::numeric_limits<double>::infinity();
  bool min_exclusive = false;
  static NumberRange positive() { return {0.0, std::numeric_limits<double>::infinity(), true}; }
  static NumberRange non_negative() { return {0.0}; }
  static NumberRange closed(double lo, double hi) { return {lo, hi, false}; }
  // NaN and the infinities are never inside.
  bool contains(double v) const;
  // "> 0", ">= 0 and <= 1": what a message says a value must be.
  std::string text() const;
};

class YamlMap {
 public:
  // Parses a file whose top level must be a map.
  static YamlMap load_file(const std::filesystem::path& file);
  // Parses text (tests); `file` is only used in messages.
  static YamlMap load_string(const std::string& text, const std::string& file);

  bool has(const std::string& key) const;
  const std::string& file() const;
  std::string key_path(const std::string& key) const;

  double number(const std::string& key, std::optional<double> def, NumberRange range = {});
  int64_t integer(const std::string& key, std::optional<int64_t> def,
                  int64_t min = std::numeric_limits<int64_t>::min(),
                  int64_t max = std::numeric_limits<int64_t>::max());
  bool boolean(const std::string& key, std::optional<bool> def);
  std::string string(const std::string& key, std::optional<std::string> def);
  std::vector<double> numbers(const std::string& key, std::optional<std::vector<double>> def,
                              size_t expected_size, NumberRange range = {});
  // A list of equally long number lists, e.g. BOP's symmetries_discrete; absent = empty.
  std::vector<std::vector<double>> list_of_number_lists(const std::string& key, size_t inner_size);
  // A nested map; if absent and optional, an empty map (all defaults apply).
  YamlMap map(const std::string& key, bool required = false);
  std::vector<YamlMap> list_of_maps(const std::string& key, bool required);

  // Throws for every key of this map (and of maps read through it) that no
  // getter asked for: that is a typo or an unsupported option.
  void finish() const;

  // "file:line:col: key.path" for messages about a key's value.
  std::string where(const std::string& key) const;

  struct Impl;

 private:
  explicit YamlMap(std::shared_ptr<Impl> impl) : impl_(std::move(impl)) {}
  std::shared_ptr<Impl> impl_;
};

}  // namespace binpick
