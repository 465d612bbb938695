#include <algorithm>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <tuple>
#include <type_traits>

#include "bench/experiments/bench_run.hpp"
#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"

namespace binpick {
namespace fs = std::filesystem;
using json = nlohmann::ordered_json;

namespace {

constexpr int kShardFormat = 1;

// Doubles as JSON numbers, which print to the shortest text that reads back
// to the same double; NaN and infinities, which JSON lacks, as strings.
json number(double v) {
  if (std::isfinite(v)) return v;
  return std::isnan(v) ? "nan" : v > 0 ? "inf" : "-inf";
}
double number(const json& j) {
  if (j.is_string()) {
    const std::string s = j.get<std::string>();
    if (s == "nan") return std::numeric_limits<double>::quiet_NaN();
    if (s == "inf" || s == "-inf") return s == "inf" ? INFINITY : -INFINITY;
    throw std::invalid_argument("\"" + s + "\" is not a number");
  }
  return j.get<double>();
}

// Each field once, for writing and reading alike.
template <class P, class F>
void pick_fields(P& p, F&& f) {
  f("test", p.test), f("pick", p.pick), f("detections", p.detections), f("t_filter_mm", p.t_filter_mm);
  f("gt_id", p.gt_id), f("box_gt_id", p.box_gt_id), f("box_reason", p.box_reason), f("topmost", p.topmost);
  f("pose_ok", p.pose_ok), f("visib_fract", p.visib_fract), f("box_iou", p.box_iou), f("mask_iou", p.mask_iou);
  f("te_mm", p.te_mm), f("re_deg", p.re_deg), f("axis_deg", p.axis_deg), f("adds_mm", p.adds_mm);
  f("mssd_mm", p.mssd_mm), f("mspd_px", p.mspd_px), f("tp", p.tp), f("reason", p.reason), f("frame_ms", p.frame_ms);
  f("verified", p.verified), f("verify_reason", p.verify_reason), f("occluded_frac", p.occluded_frac);
  f("rim_occluded_frac", p.rim_occluded_frac), f("support_frac", p.support_frac);
  f("behind_patch_frac", p.behind_patch_frac), f("det_model_box_iou", p.det_model_box_iou);
  f("bounds_used", p.bounds_used), f("in_plane_spread_deg", p.in_plane_spread_deg);
  f("level_contact_px", p.level_contact_px);
}

template <class R, class F>
void run_fields(R& r, F&& f) {
  f("name", r.name), f("detector", r.detector), f("seed", r.seed), f("frames", r.frames);
  f("detector_runs", r.detector_runs), f("capture_frames", r.capture_frames), f("average_frames", r.average_frames);
  f("averaged_poses", r.averaged_poses);
  f("time_encode_ms", r.time_ms.encode), f("time_filter_detect_ms", r.time_ms.filter_detect);
  f("time_back_project_ms", r.time_ms.back_project), f("time_plane_ms", r.time_ms.plane);
  f("time_reg_ms", r.time_ms.reg), f("time_verify_ms", r.time_ms.verify), f("time_total_ms", r.time_ms.total);
  f("ar_targets", r.ar_counts.targets), f("ar_estimates", r.ar_counts.estimates);
  f("ar_vsd_matched", r.ar_counts.vsd_matched), f("ar_mssd_matched", r.ar_counts.mssd_matched);
  f("ar_mspd_matched", r.ar_counts.mspd_matched);
}

template <class T, class F>
void test_fields(T& t, F&& f) {
  f("test", t.test), f("pickable_frames", t.pickable_frames), f("left_in_bin", t.left_in_bin);
  f("objects", t.objects), f("stop", t.stop);
}

struct Writer {
  json& j;
  template <class V>
  void operator()(const char* key, const V& v) const {
    if constexpr (std::is_same_v<V, double>) j[key] = number(v);
    else j[key] = v;
  }
};

struct Reader {
  const json& j;
  template <class V>
  void operator()(const char* key, V& v) const {
    const json& x = j.at(key);
    if constexpr (std::is_same_v<V, double>) v = number(x);
    else v = x.get<V>();
  }
};

json to_json(const VariantRun& v) {
  json r = {{"variant", v.variant}, {"class_name", v.class_name}};
  run_fields(v.run, Writer{r});
  if (!v.run.randomized.empty()) r["randomized"] = v.run.randomized;  // absent in shards of unrandomized configs
  if (v.run.follows_floor) r["follows_floor"] = true;                  // likewise
  if (v.run.skips_failed_spots) r["skips_failed_spots"] = true;        // likewise
  r["tests"] = json::array();
  for (const TestResult& t : v.run.tests) {
    json tj;
    test_fields(t, Writer{tj});
    if (v.run.follows_floor) tj["floor_shift_mm"] = t.floor_shift_mm, tj["floor_unmeasured"] = t.floor_unmeasured;
    if (v.run.skips_failed_spots) tj["failed_spots"] = t.failed_spots, tj["skipped_estimates"] = t.skipped_estimates;
    tj["picks"] = json::array();
    for (const PickScore& p : t.picks) {
      json pj;
      pick_fields(p, Writer{pj});
      tj["picks"].push_back(pj);
    }
    r["tests"].push_back(tj);
  }
  r["overlays"] = json::array();
  for (const Overlay& o : v.run.overlays)
    r["overlays"].push_back({{"name", o.name}, {"test", o.test}, {"pick", o.pick}, {"tp", o.tp}});
  return r;
}

VariantRun from_json(const json& r, const fs::path& dir) {
  VariantRun v;
  v.variant = r.at("variant").get<std::string>();
  v.class_name = r.at("class_name").get<std::string>();
  run_fields(v.run, Reader{r});
  if (r.contains("randomized")) v.run.randomized = r.at("randomized").get<std::string>();
  v.run.follows_floor = r.value("follows_floor", false);
  v.run.skips_failed_spots = r.value("skips_failed_spots", false);
  for (const json& tj : r.at("tests")) {
    TestResult t;
    test_fields(t, Reader{tj});
    if (v.run.follows_floor) {
      t.floor_shift_mm = tj.at("floor_shift_mm").get<std::vector<double>>();
      t.floor_unmeasured = tj.at("floor_unmeasured").get<int>();
    }
    if (v.run.skips_failed_spots) {
      t.failed_spots = tj.at("failed_spots").get<int>();
      t.skipped_estimates = tj.at("skipped_estimates").get<int>();
    }
    for (const json& pj : tj.at("picks")) {
      PickScore p;
      pick_fields(p, Reader{pj});
      t.picks.push_back(p);
    }
    v.run.tests.push_back(std::move(t));
  }
  for (const json& oj : r.at("overlays")) {
    Overlay o;
    o.name = oj.at("name").get<std::string>(), o.test = oj.at("test").get<int>(), o.pick = oj.at("pick").get<int>();
    o.tp = oj.at("tp").get<bool>();
    if (o.name.rfind("overlays/", 0) != 0 || o.name.find("..") != std::string::npos)
      throw std::invalid_argument("overlay name " + o.name + " is not under overlays/");
    const fs::path png = dir / o.name;
    o.image = cv::imread(png.string(), cv::IMREAD_UNCHANGED);
    if (o.image.empty()) throw std::invalid_argument("cannot read the overlay " + png.string());
    v.run.overlays.push_back(std::move(o));
  }
  return v;
}

ShardHeader header_from_json(const json& j) {
  if (j.at("binpick_bench_shard").get<int>() != kShardFormat)
    throw std::invalid_argument("shard format " + j.at("binpick_bench_shard").dump() + ", this binpick reads " +
                                std::to_string(kShardFormat));
  ShardHeader h;
  h.index = j.at("shard").at(0).get<int>(), h.count = j.at("shard").at(1).get<int>();
  h.rerun_command = j.at("rerun_command").get<std::string>();
  h.sweep = j.at("sweep").get<std::string>();
  h.overlays = j.at("overlays").get<int>();
  return h;
}

std::string shard_name(const ShardHeader& h) {
  return "shard " + std::to_string(h.index) + "/" + std::to_string(h.count) + " of `" + h.rerun_command + "`";
}

}  // namespace

bool shard_already_done(const fs::path& out, const ShardHeader& want) {
  std::error_code ec;
  if (!fs::exists(out, ec)) return false;
  const fs::path file = out / "shard.json";
  if (fs::is_regular_file(file, ec)) {
    ShardHeader h;
    try {
      h = header_from_json(json::parse(read_file(file)));
    } catch (const std::exception& e) {
      throw make_error(file.string(), std::string("not a binpick bench shard file: ") + e.what(),
                       "Remove the folder to run the shard again, or choose another --out");
    }
    if (h.rerun_command == want.rerun_command && h.index == want.index && h.count == want.count &&
        h.sweep == want.sweep && h.overlays == want.overlays)
      return true;
    throw make_error(file.string(), "holds " + shard_name(h) + ", not " + shard_name(want),
                     "Choose another --out, or remove the folder to run this shard there");
  }
  // No shard.json: a write cut short leaves some of the overlay PNGs
  // (written before shard.json) and hidden temporary files. Anything else
  // is not this shard's, and the new-folder check refuses it untouched.
  std::vector<fs::path> partial;
  for (auto it = fs::recursive_directory_iterator(out, ec); it != fs::recursive_directory_iterator(); ++it) {
    if (it->is_directory(ec)) continue;
    const fs::path rel = it->path().lexically_relative(out);
    const bool temp = is_atomic_temp_name(rel.filename().string());
    const bool overlay = rel.parent_path() == "overlays" && rel.extension() == ".png";
    if (!temp && !overlay) return false;
    partial.push_back(it->path());
  }
  for (const fs::path& p : partial) fs::remove(p, ec);
  fs::remove(out / "overlays", ec);  // if empty now
  return false;
}

void write_shard(const fs::path& out, const ShardHeader& h, const std::vector<VariantRun>& runs) {
  json j = {{"binpick_bench_shard", kShardFormat},
            {"shard", {h.index, h.count}},
            {"rerun_command", h.rerun_command},
            {"sweep", h.sweep},
            {"overlays", h.overlays},
            {"runs", json::array()}};
  std::vector<std::pair<std::string, std::vector<unsigned char>>> files;
  for (const VariantRun& v : runs) {
    j["runs"].push_back(to_json(v));
    for (const Overlay& o : v.run.overlays) {
      std::vector<unsigned char> png;
      cv::imencode(".png", o.image, png);
      files.emplace_back(o.name, std::move(png));
    }
  }
  const std::string text = j.dump(1) + "\n";
  files.emplace_back("shard.json", std::vector<unsigned char>(text.begin(), text.end()));
  write_bench_files(out, files);
}

std::vector<VariantRun> merge_shards(const std::vector<fs::path>& dirs, ShardHeader& header) {
  if (dirs.empty()) throw make_error("--merge", "no shard folders", "Pass the --out folders of every shard");
  std::vector<std::vector<VariantRun>> shards;
  std::set<int> seen;
  for (size_t s = 0; s < dirs.size(); ++s) {
    const fs::path file = dirs[s] / "shard.json";
    if (!fs::is_regular_file(file))
      throw make_error(file.string(), "no shard file",
                       "Pass the --out folders of `binpick bench --shard i/N` runs that finished");
    ShardHeader h;
    std::vector<VariantRun> runs;
    try {
      const json j = json::parse(read_file(file));
      h = header_from_json(j);
      for (const json& r : j.at("runs")) runs.push_back(from_json(r, dirs[s]));
    } catch (const Error&) {
      throw;
    } catch (const std::exception& e) {
      throw make_error(file.string(), std::string("not a binpick bench shard file: ") + e.what(),
                       "Run the shard again with this binpick");
    }
    if (s == 0) {
      header = h;
    } else {
      std::string differs;
      if (h.rerun_command != header.rerun_command)
        differs = "of `" + h.rerun_command + "`, not of `" + header.rerun_command + "`";
      else if (h.count != header.count)
        differs = "one of " + std::to_string(h.count) + " shards, not of " + std::to_string(header.count);
      else if (h.sweep != header.sweep || h.overlays != header.overlays)
        differs = "with another sweep or overlay count";
      if (!differs.empty())
        throw make_error(file.string(), "a shard " + differs + " (" + dirs[0].string() + ")",
                         "Merge the shards of one command only");
    }
    const std::string which = "shard " + std::to_string(h.index) + "/" + std::to_string(h.count);
    if (h.count < 1 || h.index < 0 || h.index >= h.count)
      throw make_error(file.string(), which + " is no shard", "Run the shard again with this binpick");
    if (!seen.insert(h.index).second)
      throw make_error(file.string(), which + " is given twice", "Pass each shard's folder once");
    bool same = shards.empty() || runs.size() == shards.front().size();
    for (size_t r = 0; same && !shards.empty() && r < runs.size(); ++r)
      same = runs[r].variant == shards.front()[r].variant && runs[r].run.name == shards.front()[r].run.name &&
             runs[r].run.seed == shards.front()[r].run.seed && runs[r].run.detector == shards.front()[r].run.detector;
    if (!same)
      throw make_error(file.string(), which + " holds other configs or variants than " + dirs[0].string(),
                       "Run the shard again");
    shards.push_back(std::move(runs));
  }
  if (static_cast<int>(seen.size()) != header.count) {
    std::string missing;
    for (int i = 0; i < header.count; ++i)
      if (!seen.count(i)) missing += (missing.empty() ? "" : ", ") + std::to_string(i);
    throw make_error("--merge", "shards " + missing + " of " + std::to_string(header.count) + " are missing",
                     "Pass the --out folder of every shard of `" + header.rerun_command + "`");
  }
  std::vector<VariantRun> merged = shards.front();
  for (size_t r = 0; r < merged.size(); ++r) {
    ConfigRun& m = merged[r].run;
    for (size_t s = 1; s < shards.size(); ++s) {
      const ConfigRun& o = shards[s][r].run;
      m.tests.insert(m.tests.end(), o.tests.begin(), o.tests.end());
      m.overlays.insert(m.overlays.end(), o.overlays.begin(), o.overlays.end());
      m.frames += o.frames, m.detector_runs += o.detector_runs, m.averaged_poses += o.averaged_poses;
      for (double StageTimes::*t : {&StageTimes::encode, &StageTimes::filter_detect, &StageTimes::back_project,
                                    &StageTimes::plane, &StageTimes::reg, &StageTimes::verify, &StageTimes::total})
        m.time_ms.*t += o.time_ms.*t;
      m.ar_counts.targets += o.ar_counts.targets, m.ar_counts.estimates += o.ar_counts.estimates;
      m.ar_counts.vsd_matched += o.ar_counts.vsd_matched, m.ar_counts.mssd_matched += o.ar_counts.mssd_matched;
      m.ar_counts.mspd_matched += o.ar_counts.mspd_matched;
    }
    std::sort(m.tests.begin(), m.tests.end(), [](const TestResult& a, const TestResult& b) { return a.test < b.test; });
    // One run keeps the first `overlays` TP and FP picks in (test, pick)
    // order; each is among its own shard's first as many.
    std::sort(m.overlays.begin(), m.overlays.end(),
              [](const Overlay& a, const Overlay& b) { return std::tie(a.test, a.pick) < std::tie(b.test, b.pick); });
    std::vector<Overlay> kept;
    int tp = 0, fp = 0;
    for (Overlay& o : m.overlays)
      if ((o.tp ? tp : fp) < header.overlays) ++(o.tp ? tp : fp), kept.push_back(std::move(o));
    m.overlays = std::move(kept);
    m.ar = metrics::bop_ar_from_counts(m.ar_counts, metrics::BopThresholds::bop19(640));  // the counts of thresholds only
  }
  return merged;
}

}  // namespace binpick
