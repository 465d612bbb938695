#include "pipeline/config/yaml_reader.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "pipeline/types/error.hpp"
#include "pipeline/types/parse_id.hpp"

namespace binpick {

struct YamlMap::Impl {
  YAML::Node node;  // a map (or null for an absent optional map)
  std::string file;
  std::string path;  // key path of this map, "" at top level
  YAML::Mark mark;
  std::set<std::string> used;
  std::vector<std::shared_ptr<Impl>> children;
};

namespace {

std::string mark_str(const std::string& file, const YAML::Mark& m) {
  if (m.is_null()) return file;
  return file + ":" + std::to_string(m.line + 1) + ":" + std::to_string(m.column + 1);
}

std::string scalar_text(const YAML::Node& n) {
  if (n.IsScalar()) return "'" + n.Scalar() + "'";
  if (n.IsSequence()) return "a list";
  if (n.IsMap()) return "a map";
  return "nothing";
}

std::string fmt(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// What yaml-cpp reads without a word but a config cannot mean: a key twice
// in one map (yaml-cpp keeps the first, so an appended `seed: 6` under
// `seed: 5` did nothing) and a merge key, which it takes for a key named
// "<<".
void refuse_duplicate_and_merge_keys(const YAML::Node& n, const std::string& file) {
  if (n.IsSequence())
    for (const YAML::Node& e : n) refuse_duplicate_and_merge_keys(e, file);
  if (!n.IsMap()) return;
  std::map<std::string, YAML::Mark> seen;
  for (const auto& kv : n) {
    const std::string key = kv.first.IsScalar() ? kv.first.Scalar() : "";
    if (key == "<<")
      throw make_error(mark_str(file, kv.first.Mark()), "YAML merge keys (<<) are not supported",
                       "Write the keys out in this map");
    if (!key.empty() && !seen.emplace(key, kv.first.Mark()).second)
      throw make_error(mark_str(file, kv.first.Mark()),
                       "key '" + key + "' appears a second time in this map (first at line " +
                           std::to_string(seen.at(key).line + 1) + ")",
                       "Keep one of them");
    refuse_duplicate_and_merge_keys(kv.second, file);
  }
}

}  // namespace

bool NumberRange::contains(double v) const {
  return std::isfinite(v) && (min_exclusive ? v > min : v >= min) && v <= max;
}

std::string NumberRange::text() const {
  std::string t = std::string(min_exclusive ? "> " : ">= ") + fmt(min);
  if (std::isfinite(max)) t += " and <= " + fmt(max);
  return t;
}

YamlMap YamlMap::load_string(const std::string& text, const std::string& file) {
  YAML::Node root;
  try {
    // Every document, since YAML::Load reads the first alone and a `---`
    // line dropped what followed it without a word.
    const std::vector<YAML::Node> docs = YAML::LoadAll(text);
    if (!docs.empty()) root = docs.front();
    for (size_t i = 1; i < docs.size(); ++i)
      if (!docs[i].IsNull())
        throw make_error(mark_str(file, docs[i].Mark()), "a second YAML document (after a '---' line)",
                         "A config is one document: merge the two or remove the '---'");
  } catch (const YAML::Exception& e) {
    throw make_error(mark_str(file, e.mark), "YAML syntax error: " + e.msg, "Fix the file's syntax");
  }
  refuse_duplicate_and_merge_keys(root, file);
  if (!root.IsMap())
    throw make_error(file, "the top level must be a map of keys, got " + scalar_text(root),
                     "See assets/experiments/ for examples");
  auto impl = std::make_shared<Impl>();
  impl->node = root;
  impl->file = file;
  impl->mark = root.Mark();
  return YamlMap(impl);
}

YamlMap YamlMap::load_file(const std::filesystem::path& file) {
  std::error_code ec;
  const auto status = std::filesystem::status(file, ec);
  if (std::filesystem::is_directory(status))
    throw make_error(file.string(), "is a folder, not a config file", "Pass the YAML file itself");
  if (ec && ec != std::errc::no_such_file_or_directory)  // a link loop, a folder this user may not read
    throw make_error(file.string(), "cannot read config file: " + ec.message(), "Check the path and its permissions");
  if (!std::filesystem::is_regular_file(status))
    throw make_error(file.string(), "config file not found", "Check the path");
  std::string text;
  {
    std::ifstream in(file);
    if (!in) throw make_error(file.string(), "cannot read config file", "Check its permissions");
    std::stringstream ss;
    ss << in.rdbuf();
    text = ss.str();
  }
  return load_string(text, file.string());
}

bool YamlMap::has(const std::string& key) const {
  return impl_->node.IsMap() && impl_->node[key].IsDefined() && !impl_->node[key].IsNull();
}

const std::string& YamlMap::file() const { return impl_->file; }

std::string YamlMap::key_path(const std::string& key) const {
  return impl_->path.empty() ? key : impl_->path + "." + key;
}

std::string YamlMap::where(const std::string& key) const {
  YAML::Mark m = impl_->mark;
  if (has(key)) m = impl_->node[key].Mark();
  return mark_str(impl_->file, m) + ": " + key_path(key);
}

double YamlMap::number(const std::string& key, std::optional<double> def, NumberRange r) {
  impl_->used.insert(key);
  double v = 0;
  if (!has(key)) {
    if (!def) throw make_error(where(key), "required number is missing", "Add the key");
    v = *def;
  } else {
    const YAML::Node n = impl_->node[key];
    if (!n.IsScalar())
      throw make_error(where(key), "expected a number, got " + scalar_text(n), "Write a number");
    try {
      v = n.as<double>();
    } catch (const YAML::Exception&) {
      throw make_error(where(key), "expected a number, got " + scalar_text(n), "Write a number");
    }
    if (!std::isfinite(v))
      throw make_error(where(key), "must be finite, got " + scalar_text(n), "Write a finite number");
  }
  if (!r.contains(v)) throw make_error(where(key), "must be " + r.text() + ", got " + fmt(v), "Fix the value");
  return v;
}

int64_t YamlMap::integer(const std::string& key, std::optional<int64_t> def, int64_t min, int64_t max) {
  impl_->used.insert(key);
  int64_t v = 0;
  if (!has(key)) {
    if (!def) throw make_error(where(key), "required integer is missing", "Add the key");
    v = *def;
  } else {
    const YAML::Node n = impl_->node[key];
    try {
      if (!n.IsScalar()) throw YAML::Exception(YAML::Mark(), "");
      // Read in decimal: yaml-cpp takes `seed: 010` for octal 8.
      v = YAML::Node(without_leading_zeros(n.Scalar())).as<int64_t>();
    } catch (const YAML::Exception&) {
      throw make_error(where(key), "expected an integer, got " + scalar_text(n), "Write a whole number");
    }
  }
  if (v < min || v > max) {
    std::string range = ">= " + std::to_string(min);
    if (max != std::numeric_limits<int64_t>::max()) range += " and <= " + std::to_string(max);
    throw make_error(where(key), "must be " + range + ", got " + std::to_string(v), "Fix the value");
  }
  return v;
}

bool YamlMap::boolean(const std::string& key, std::optional<bool> def) {
  impl_->used.insert(key);
  if (!has(key)) {
    if (!def) throw make_error(where(key), "required true/false is missing", "Add the key");
    return *def;
  }
  const YAML::Node n = impl_->node[key];
  try {
    if (!n.IsScalar()) throw YAML::Exception(YAML::Mark(), "");
    return n.as<bool>();
  } catch (const YAML::Exception&) {
    throw make_error(where(key), "expected true or false, got " + scalar_text(n), "Write true or false");
  }
}

std::string YamlMap::string(const std::string& key, std::optional<std::string> def) {
  impl_->used.insert(key);
  if (!has(key)) {
    if (!def) throw make_error(where(key), "required text is missing", "Add the key");
    return *def;
  }
  const YAML::Node n = impl_->node[key];
  if (!n.IsScalar()) throw make_error(where(key), "expected text, got " + scalar_text(n), "Write a string");
  return n.Scalar();
}

std::vector<double> YamlMap::numbers(const std::string& key, std::optional<std::vector<double>> def,
                                     size_t expected_size, NumberRange r) {
  impl_->used.insert(key);
  if (!has(key)) {
    if (!def) throw make_error(where(key), "required list of numbers is missing", "Add the key");
    return *def;
  }
  const YAML::Node n = impl_->node[key];
  if (!n.IsSequence() || n.size() != expected_size)
    throw make_error(where(key), "expected a list of " + std::to_string(expected_size) + " numbers",
                     "Write e.g. [1, 2" + std::string(expected_size > 2 ? ", ..." : "") + "]");
  std::vector<double> out;
  for (const auto& e : n) {
    double v = 0;
    try {
      v = e.as<double>();
    } catch (const YAML::Exception&) {
      throw make_error(where(key), "expected numbers, got " + scalar_text(e), "Write numbers");
    }
    if (!r.contains(v))
      throw make_error(where(key), "value " + fmt(v) + " is out of range (must be " + r.text() + ")",
                       "Fix the value");
    out.push_back(v);
  }
  return out;
}

std::vector<std::vector<double>> YamlMap::list_of_number_lists(const std::string& key, size_t inner_size) {
  impl_->used.insert(key);
  std::vector<std::vector<double>> out;
  if (!has(key)) return out;
  const YAML::Node n = impl_->node[key];
  if (!n.IsSequence()) throw make_error(where(key), "expected a list, got " + scalar_text(n), "");
  for (size_t i = 0; i < n.size(); ++i) {
    const YAML::Node e = n[i];
    const std::string at = mark_str(impl_->file, e.Mark()) + ": " + key_path(key) + "[" + std::to_string(i) + "]";
    if (!e.IsSequence() || e.size() != inner_size)
      throw make_error(at, "expected a list of " + std::to_string(inner_size) + " numbers", "");
    std::vector<double> row;
    for (const auto& x : e) {
      try {
        row.push_back(x.as<double>());
      } catch (const YAML::Exception&) {
        throw make_error(at, "expected numbers, got " + scalar_text(x), "");
      }
      if (!std::isfinite(row.back())) throw make_error(at, "values must be finite", "");
    }
    out.push_back(row);
  }
  return out;
}

YamlMap YamlMap::map(const std::string& key, bool required) {
  impl_->used.insert(key);
  auto child = std::make_shared<Impl>();
  child->file = impl_->file;
  child->path = key_path(key);
  child->mark = impl_->mark;
  if (has(key)) {
    const YAML::Node n = impl_->node[key];
    if (!n.IsMap()) throw make_error(where(key), "expected a map of keys, got " + scalar_text(n), "");
    child->node = n;
    child->mark = n.Mark();
  } else if (required) {
    throw make_error(where(key), "required section is missing", "Add it");
  }
  impl_->children.push_back(child);
  return YamlMap(child);
}

std::vector<YamlMap> YamlMap::list_of_maps(const std::string& key, bool required) {
  impl_->used.insert(key);
  std::vector<YamlMap> out;
  if (!has(key)) {
    if (required) throw make_error(where(key), "required list is missing", "Add it");
    return out;
  }
  const YAML::Node n = impl_->node[key];
  if (!n.IsSequence()) throw make_error(where(key), "expected a list, got " + scalar_text(n), "");
  for (size_t i = 0; i < n.size(); ++i) {
    const YAML::Node e = n[i];
    const std::string path = key_path(key) + "[" + std::to_string(i) + "]";
    if (!e.IsMap())
      throw make_error(mark_str(impl_->file, e.Mark()) + ": " + path,
                       "expected a map of keys, got " + scalar_text(e), "");
    auto child = std::make_shared<Impl>();
    child->node = e;
    child->file = impl_->file;
    child->path = path;
    child->mark = e.Mark();
    impl_->children.push_back(child);
    out.push_back(YamlMap(child));
  }
  return out;
}

void YamlMap::finish() const {
  if (impl_->node.IsMap()) {
    for (const auto& kv : impl_->node) {
      const std::string k = kv.first.Scalar();
      if (impl_->used.count(k)) continue;
      std::string known;
      for (const auto& u : impl_->used) known += (known.empty() ? "" : ", ") + u;
      throw make_error(mark_str(impl_->file, kv.first.Mark()) + ": " + key_path(k),
                       "unknown key", "Known keys here: " + (known.empty() ? "(none)" : known));
    }
  }
  for (const auto& c : impl_->children) YamlMap(c).finish();
}

}  // namespace binpick
