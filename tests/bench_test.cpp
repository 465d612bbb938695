// `binpick bench` (bench/experiments/bench_job): the paper's pick loop and
// its TP / FP scoring against known answers.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>
#include <tuple>

#include "bench/dataset/bop_reader.hpp"
#include "bench/dataset/dataset_job.hpp"
#include "bench/eval/eval_job.hpp"
#include "bench/experiments/bench_job.hpp"
#include "bench/experiments/render_job.hpp"
#include "bench/experiments/run_job.hpp"
#include "pipeline/sources/file_source.hpp"
#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"
#include "pipeline/types/rng.hpp"
#include "tests/scratch_dir.hpp"

using namespace binpick;
namespace fs = std::filesystem;

namespace {

// A scratch path, as it is now (what a run left there).
fs::path scratch(const std::string& name) { return binpick::test::scratch_root("bench_test") / name; }

// A scratch path, emptied first.
fs::path temp(const std::string& name) {
  const fs::path d = scratch(name);
  fs::remove_all(d);
  return d;
}

const fs::path kKinectV2 = fs::path(BINPICK_SOURCE_DIR) / "assets/sensors/kinect_v2.yaml";

// A small pile of `count` rings of `model` with the committed Kinect v2 profile
// (or `sensor`).
fs::path pile_config(const std::string& model, int count, int seed, const std::string& extra = "",
                     const fs::path& sensor = kKinectV2) {
  const fs::path cfg = temp("cfg_" + model + std::to_string(count) + "_" + std::to_string(seed)) / "pile.yaml";
  fs::create_directories(cfg.parent_path());
  std::ofstream(cfg) << "name: small_" << model << "\nseed: " << seed << "\nobjects:\n  - model: " << BINPICK_SOURCE_DIR
                     << "/assets/objects/" << model << "\n    count: " << count << "\nsensor: " << sensor.string()
                     << "\nencode:\n  ir_threshold: 14000\n" << extra;
  return cfg;
}

BenchOptions oracle_options(const fs::path& cfg, const fs::path& out) {
  BenchOptions o;
  o.configs = {cfg};
  o.out = out;
  o.detector = "oracle";
  o.tests = 1;
  o.progress = false;
  o.command = "bench_test";
  return o;
}

std::string error_of(const BenchOptions& o) {
  try {
    run_bench(o);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

struct Rendered {
  ExperimentSpec spec;
  ExperimentModels models;
  RenderResult r;
};

Rendered render_pile(const fs::path& cfg, uint64_t seed) {
  Rendered x{load_experiment(cfg), {}, {}};
  x.models = load_models(x.spec);
  x.r = run_render(x.spec, x.models, seed);
  return x;
}

// The Kinect v2 profile with static multipath, in a folder of its own:
// --noise-scale 0 leaves the multipath, which the default profile draws per
// frame; the static kind is the same in every frame.
fs::path static_multipath_profile(const std::string& folder) {
  std::string profile = read_file(kKinectV2);
  const size_t at = profile.find("static: false");
  if (at == std::string::npos) throw std::runtime_error("kinect_v2.yaml has no 'static: false'");
  profile.replace(at, 13, "static: true");
  const fs::path sensor = temp(folder) / "kinect_v2_static.yaml";
  fs::create_directories(sensor.parent_path());
  std::ofstream(sensor) << profile;
  return sensor;
}

ObjectEstimate true_pose_estimate(const scene::ObjectGroundTruth& g) {
  ObjectEstimate e;
  e.ok = true;
  e.detection = {g.bbox_visib, g.model_index, 1.0f};
  e.reg.T_cam_obj = g.T_cam_obj;
  return e;
}

// A BOP dataset for binpick eval: one pile of 6 hex rings, 2 frames.
fs::path eval_dataset(const std::string& name) {
  DatasetOptions d;
  d.config = pile_config("hex_ring", 6, 2);
  d.out = temp(name);
  d.scenes = 1;
  d.frames_per_scene = 2;
  d.coco = d.darknet = false;
  d.progress = false;
  run_dataset(d);
  return d.out;
}

EvalOptions eval_options(const fs::path& dataset, const fs::path& estimates, const fs::path& out) {
  EvalOptions o;
  o.dataset = dataset, o.estimates = estimates, o.out = out;
  return o;
}

// A BOP results CSV of the true poses of an eval_dataset's targets
// (visib_fract >= 0.1; of obj_id only_obj_id, or all), shifted by shift_mm
// along x, with time(im) as each row's time column ("" leaves it out).
std::string true_pose_rows(const fs::path& ds, double shift_mm,
                           const std::function<std::string(int)>& time = [](int) { return std::string("0.1"); },
                           int only_obj_id = 0) {
  std::string s = "scene_id,im_id,obj_id,score,R,t,time\n";
  for (int im = 0; im < 2; ++im)
    for (const auto& g : read_bop_frame(ds / "train_pbr/000000", im).objects) {
      if (g.visib_fract < 0.1 || (only_obj_id && g.obj_id != only_obj_id)) continue;
      std::ostringstream row;
      row.precision(12);  // the poses as exact as a double's text allows
      row << "0," << im << "," << g.obj_id << ",1.0,";
      for (int k = 0; k < 9; ++k) row << (k ? " " : "") << g.R_cam_obj(k / 3, k % 3);
      row << ",";
      for (int k = 0; k < 3; ++k) row << (k ? " " : "") << g.t_cam_obj_mm(k) + (k == 0 ? shift_mm : 0);
      const std::string t = time(im);
      s += row.str() + (t.empty() ? "" : "," + t) + "\n";
    }
  return s;
}

}  // namespace

// Seed 4: six rings lying in the bin. (Seed 3 leans one steeply against a
// wall, which the pipeline gets wrong even with oracle boxes: the report
// of the full benchmark counts such picks.)
// `binpick run` and `binpick bench` set the pipeline from the config in one
// place: its working area, the silhouette's jitter for its sensor, its
// `pipeline:` keys; everything else is the caller's.
TEST(PipelineParamsFor, FollowTheConfigAndKeepTheRest) {
  const std::filesystem::path dir = std::filesystem::path(BINPICK_SOURCE_DIR) / "assets/experiments";
  ExperimentSpec circ = load_experiment(dir / "paper_circular.yaml");
  PipelineParams base;
  base.verify.max_in_plane_spread_deg = 7;
  base.encode.depth_min_mm = 1;
  const PipelineParams pc = pipeline_params_for(circ, base);
  EXPECT_TRUE(pc.verify.relook);
  EXPECT_EQ(pc.encode.depth_min_mm, encode_params_for(circ).depth_min_mm);
  EXPECT_EQ(pc.encode.depth_max_mm, encode_params_for(circ).depth_max_mm);
  EXPECT_NE(pc.encode.depth_min_mm, 1.0);
  EXPECT_EQ(pc.reg.silhouette_sigma_mm, RegisterParams{}.silhouette_sigma_mm);  // the Kinect v2 profile's lateral noise
  EXPECT_EQ(pc.verify.max_in_plane_spread_deg, 7.0);
  EXPECT_FALSE(pipeline_params_for(load_experiment(dir / "paper_hex.yaml"), base).verify.relook);
  EXPECT_TRUE(pc.pose_face_down);
  circ.pipeline.pose_face_down = false;  // pipeline: pose_face_down: false
  EXPECT_FALSE(pipeline_params_for(circ, base).pose_face_down);
  EXPECT_EQ(pc.reg.coarse_shift_mm, RegisterParams{}.coarse_shift_mm);
  circ.pipeline.coarse_shift_mm = 0;  // pipeline: coarse_shift_mm: 0
  EXPECT_EQ(pipeline_params_for(circ, base).reg.coarse_shift_mm, 0.0);
  // A sensor without lateral noise: sharp edges, sigma 0.
  circ.sensor.lateral_noise.enabled = false;
  EXPECT_EQ(pipeline_params_for(circ, base).reg.silhouette_sigma_mm, 0.0);
}

// The shipped detectors look where their configs' bins lie; with a larger
// bin the camera stands higher and the hex model sees 45 % of it (a bench
// of one such pile left 5 of 30 rings in the bin, no error).
TEST(DetectorArea, TheShippedDetectorsFitTheirConfigsAndAnotherBinIsSaid) {
  const fs::path root = fs::path(BINPICK_SOURCE_DIR) / "assets";
  for (const char* ring : {"hex_ring", "circular_ring"}) {
    const ExperimentSpec spec =
        load_experiment(root / "experiments" / (std::string("paper_") + (ring[0] == 'h' ? "hex" : "circular") + ".yaml"));
    const auto det = make_detector(spec.bench.detector, load_models(spec), encode_params_for(spec), true, nullptr);
    EXPECT_EQ(detector_area_mismatch(*det, spec.bench.detector, spec), "") << ring;
  }
  ExperimentSpec big = load_experiment(root / "experiments/paper_hex.yaml");
  big.bin.inner_x_mm = 400;
  big.bin.inner_y_mm = 300;
  const auto det = make_detector(big.bench.detector, load_models(big), encode_params_for(big), true, nullptr);
  const std::string w = detector_area_mismatch(*det, "yolo:hex", big);
  EXPECT_NE(w.find("yolo:hex was trained on frames whose bin lies at 171 140 169 x 132 px (its roi.txt); "
                   "paper_hex's bin lies at 128 109 255 x 194 px, 45 % of it inside that area"),
            std::string::npos) << w;
  // Other detectors look at the whole frame.
  const auto geo = make_detector("geometric", load_models(big), encode_params_for(big), true, nullptr);
  EXPECT_EQ(detector_area_mismatch(*geo, "geometric", big), "");
}

// A part smaller in the image than the pipeline was measured to pose, or
// thinner than Eq. 5's delta allows, is said before the run: the paper's rings are not (27 and 37 px across at
// the floor); hex rings of 30 mm across flats (18 px) and round rings of 20
// mm (11 px) are, round rings of 30 mm (16 px) not.
TEST(PartSize, APartTooSmallInTheImageIsSaid) {
  const fs::path root = fs::path(BINPICK_SOURCE_DIR) / "assets";
  const ExperimentSpec hex = load_experiment(root / "experiments/paper_hex.yaml");
  const ExperimentSpec circular = load_experiment(root / "experiments/paper_circular.yaml");
  EXPECT_EQ(part_too_small(load_object_model(root / "objects/hex_ring"), hex), "");
  EXPECT_EQ(part_too_small(load_object_model(root / "objects/circular_ring"), circular), "");
  const auto ring = [](double outer, int sides) {
    RingParams p;
    p.outer_mm = outer, p.inner_mm = outer * 2 / 3, p.height_mm = 5, p.sides = sides;
    char name[32];
    std::snprintf(name, sizeof name, "r%d_%d", int(outer), sides);
    return make_ring_model(name, p);
  };
  const std::string small_hex = part_too_small(ring(30, 6), hex);
  EXPECT_NE(small_hex.find("r30_6 is 18 px across at the bin floor (diameter 35.0 mm, 700 mm from the camera). Below "
                           "24 px a part with an angle about its axis to find"),
            std::string::npos)
      << small_hex;
  EXPECT_NE(small_hex.find("MSSD bound, 0.1 x the diameter, is 3.5 mm, and the sensor's edge jitter there 3.1 mm"),
            std::string::npos)
      << small_hex;
  EXPECT_EQ(part_too_small(ring(30, 0), circular), "");
  EXPECT_NE(part_too_small(ring(20, 0), circular).find("r20_0 is 11 px across"), std::string::npos);
  EXPECT_NE(part_too_small(ring(20, 0), circular).find("Below 15 px a part round about its axis"), std::string::npos);
  // Eq. 5's delta within 1.5 mm of the part's height: the floor through
  // its hole may count as its top face.
  const PipelineParams pp = pipeline_params_for(hex, PipelineParams{});
  EXPECT_EQ(plane_delta_near_height(load_object_model(root / "objects/hex_ring"), pp), "");  // 5 mm, delta 3
  RingParams thin;
  thin.outer_mm = 36, thin.inner_mm = 24, thin.height_mm = 4;
  const ObjectModel thin_ring = make_ring_model("thin", thin);
  EXPECT_NE(plane_delta_near_height(thin_ring, pp).find("thin is 4.0 mm high and Eq. 5's delta is 3.0 mm"),
            std::string::npos);
  PipelineParams by_height = pp;
  by_height.delta_height_frac = 0.5;  // 2 mm for it
  EXPECT_EQ(plane_delta_near_height(thin_ring, by_height), "");
}

// A part that rests on a side is one the pipeline poses late or wrong (it
// fits the model's z face, up or down): bench says so. A tube 60 mm long and
// 16 mm across (its axis z) always falls on its side. The rings lie flat:
// one of this 6-ring pile leans on a wall past 60 deg, which is no sign.
TEST(PickLoop, WarnsOfPartsThatRestOnASide) {
  const fs::path dir = temp("tube_model");
  fs::create_directories(dir);
  RingParams tube;
  tube.outer_mm = 16, tube.inner_mm = 6, tube.height_mm = 60, tube.sides = 6;
  const ObjectModel m = make_ring_model("tube", tube);
  std::ofstream(dir / "tube.ply") << mesh_to_ply(m.mesh, "bench_test tube");
  std::ofstream(dir / "object.yaml") << object_yaml(m, "tube.ply", "bench_test");
  const fs::path cfg = temp("tube_cfg") / "pile.yaml";
  fs::create_directories(cfg.parent_path());
  std::ofstream(cfg) << "name: tubes\nseed: 2\nobjects:\n  - model: " << dir.string() << "\n    count: 4\nsensor: "
                     << kKinectV2.string() << "\nbench:\n  max_picks: 1\n";
  // binpick run on simulated piles counts them the same way (two piles
  // here, so that its text is not bench's: a warning is said once per
  // process).
  RunOptions r;
  r.source = "sim:" + cfg.string();
  r.detector = "oracle";
  r.scenes = 2;
  r.frames_per_scene = 1;
  r.out = temp("tube_run");
  testing::internal::CaptureStderr();
  run_pipeline_job(r);
  const std::string ran = testing::internal::GetCapturedStderr();
  EXPECT_NE(ran.find("tube: 8 of its 8 parts in the piles rest on a side"), std::string::npos) << ran;
  testing::internal::CaptureStderr();
  run_bench(oracle_options(cfg, temp("tube_bench")));
  const std::string said = testing::internal::GetCapturedStderr();
  EXPECT_NE(said.find("tube: 4 of its 4 parts in the piles rest on a side (z axis more than 60 deg from the "
                      "camera's)"),
            std::string::npos)
      << said;
  testing::internal::CaptureStderr();
  run_bench(oracle_options(pile_config("hex_ring", 6, 4, "bench:\n  max_picks: 1\n"), temp("flat_bench")));
  const std::string flat = testing::internal::GetCapturedStderr();
  EXPECT_EQ(flat.find("rest on a side"), std::string::npos) << flat;
}

TEST(PickLoop, OracleOnASeededPileIsAllTruePositives) {
  const fs::path out = temp("oracle");
  const auto totals = run_bench(oracle_options(pile_config("circular_ring", 6, 4), out));
  ASSERT_EQ(totals.size(), 1u);
  EXPECT_EQ(totals[0].picks, 6);  // every ring picked once
  EXPECT_EQ(totals[0].tp, 6);
  EXPECT_EQ(totals[0].fp, 0);
  EXPECT_DOUBLE_EQ(totals[0].precision, 100.0);
  EXPECT_EQ(totals[0].left_in_bin, 0);
  if (totals[0].fp) ADD_FAILURE() << read_file(out / "per_pick.csv");
  for (const char* f : {"report.md", "per_pick.csv", "summary.json", "small_circular_ring_precision.png",
                        "small_circular_ring_errors.png"})
    EXPECT_TRUE(fs::is_regular_file(out / f)) << f;
  const std::string report = read_file(out / "report.md");
  EXPECT_NE(report.find("bench_test"), std::string::npos);  // the command on top
  EXPECT_NE(report.find("| TEST 1 | 6 | 6 | 0 | 100.0 |"), std::string::npos) << report;
  fs::remove_all(out);
}

// randomize: each pile is seen from its own moved camera, with its own
// albedos and noise. The oracle's picks stay all TP: the truth they are
// scored against is the moved camera's, and the pipeline needs no camera
// pose. The piles are the config's own, so the same rings are picked.
TEST(PickLoop, ARandomizedCellKeepsTheOraclePileAllTrue) {
  const fs::path plain_cfg = pile_config("circular_ring", 6, 4);
  const fs::path cfg = temp("cfg_randomized") / "pile.yaml";
  fs::create_directories(cfg.parent_path());
  std::ofstream(cfg) << read_file(plain_cfg)
                     << "randomize:\n  camera_offset_mm: [20, 20, 30]\n  camera_tilt_deg: 3\n  camera_roll_deg: 5\n"
                        "  object_albedo_frac: 0.2\n  bin_albedo_frac: 0.2\n  noise_scale: [0.8, 1.2]\n";
  BenchOptions o = oracle_options(cfg, temp("randomized_bench"));
  o.tests = 2;
  const auto totals = run_bench(o);
  ASSERT_EQ(totals.size(), 1u);
  EXPECT_EQ(totals[0].picks, 12);
  EXPECT_EQ(totals[0].tp, 12) << read_file(o.out / "per_pick.csv");
  const auto summary = nlohmann::json::parse(read_file(o.out / "summary.json"));
  EXPECT_NE(summary.dump().find("turned by up to 3 deg (tilt) and 5 deg (roll)"), std::string::npos) << summary.dump();
  EXPECT_NE(read_file(o.out / "report.md").find("cell randomized per pile"), std::string::npos);
}

// encode: follow_floor in a cell whose camera height is off: the oracle's
// picks stay all TP, the report and summary give each frame's shift (the
// camera's height change, to a mm or two), and shards carry them to the merge.
TEST(PickLoop, FollowingTheFloorReportsEachFramesShiftAndShardsMergeThem) {
  const fs::path cfg =
      pile_config("circular_ring", 6, 4, "  follow_floor: true\nrandomize:\n  camera_offset_mm: [0, 0, 30]\n");
  BenchOptions o = oracle_options(cfg, temp("floor_bench"));
  o.tests = 2;
  o.command = "bench_test";
  const auto totals = run_bench(o);
  ASSERT_EQ(totals.size(), 1u);
  EXPECT_EQ(totals[0].tp, totals[0].picks) << read_file(o.out / "per_pick.csv");
  const auto summary = nlohmann::json::parse(read_file(o.out / "summary.json")).at(0);
  ASSERT_TRUE(summary.contains("floor_shift_mm")) << summary.dump();
  const auto& f = summary["floor_shift_mm"];
  EXPECT_EQ(f["frames"].get<int>() + f["unmeasured_frames"].get<int>(), totals[0].picks);  // a frame per pick
  const ExperimentSpec spec = load_experiment(cfg);
  std::vector<double> heights;
  for (int t = 0; t < 2; ++t) heights.push_back(scene_look(spec, 1, mix_seed(spec.seed, t)).camera_offset_mm.z());
  for (const char* k : {"min", "max"}) {
    const double v = f[k].get<double>();
    EXPECT_TRUE(std::abs(v - heights[0]) <= 2 || std::abs(v - heights[1]) <= 2) << k << " " << v;
  }
  EXPECT_NE(read_file(o.out / "report.md").find("bin floor it shows (encode: follow_floor)"), std::string::npos);
  BenchOptions shard = o;
  shard.shard = true, shard.shard_count = 2, shard.rerun_command = "bench_test";
  for (int i = 0; i < 2; ++i) {
    shard.out = temp("floor_shard_" + std::to_string(i)), shard.shard_index = i;
    run_bench(shard);
  }
  BenchOptions m;
  m.out = temp("floor_merged");
  m.merge = {scratch("floor_shard_0"), scratch("floor_shard_1")};
  run_bench(m);
  EXPECT_EQ(read_file(m.out / "summary.json"), read_file(o.out / "summary.json"));
  // --sweep follow_floor,fixed_area: on and off over the config's key (by name only, not in `all`).
  BenchOptions sweep = o;
  sweep.tests = 1, sweep.sweep = "follow_floor,fixed_area", sweep.out = temp("floor_sweep");
  run_bench(sweep);
  const auto swept = nlohmann::json::parse(read_file(sweep.out / "summary.json"));
  ASSERT_EQ(swept.size(), 2u);
  EXPECT_TRUE(swept[0].contains("floor_shift_mm"));
  EXPECT_FALSE(swept[1].contains("floor_shift_mm"));
  for (const BenchVariant& v : bench_variants())
    EXPECT_EQ(v.in_all, !v.follow_floor.has_value()) << v.name;
  // Without the key: no shifts, no row.
  BenchOptions plain = oracle_options(pile_config("circular_ring", 6, 4), temp("floor_off"));
  plain.tests = 1;
  run_bench(plain);
  EXPECT_FALSE(nlohmann::json::parse(read_file(plain.out / "summary.json")).at(0).contains("floor_shift_mm"));
  EXPECT_EQ(read_file(plain.out / "report.md").find("follow_floor"), std::string::npos);
}

TEST(PickLoop, IdenticalSeedsGiveIdenticalOutput) {
  const fs::path cfg = pile_config("hex_ring", 5, 8), a = temp("same_a"), b = temp("same_b");
  run_bench(oracle_options(cfg, a));
  run_bench(oracle_options(cfg, b));
  EXPECT_EQ(read_file(a / "per_pick.csv"), read_file(b / "per_pick.csv"));
  EXPECT_EQ(read_file(a / "summary.json"), read_file(b / "summary.json"));
  fs::remove_all(a);
  fs::remove_all(b);
}

// --seed: the config's own seed gives its piles byte for byte, another
// seed other piles (held-out ones), named in the report.
TEST(PickLoop, SeedOptionGivesHeldOutPiles) {
  const fs::path cfg = pile_config("hex_ring", 5, 8), a = temp("seed_a"), b = temp("seed_b"), c = temp("seed_c");
  run_bench(oracle_options(cfg, a));
  BenchOptions o = oracle_options(cfg, b);
  o.seed = 8;
  run_bench(o);
  EXPECT_EQ(read_file(a / "per_pick.csv"), read_file(b / "per_pick.csv"));
  o = oracle_options(cfg, c);
  o.seed = 9;
  run_bench(o);
  EXPECT_NE(read_file(a / "per_pick.csv"), read_file(c / "per_pick.csv"));
  EXPECT_NE(read_file(c / "report.md").find("seed 9"), std::string::npos);
  o = oracle_options(cfg, temp("seed_bad"));
  o.seed = -5;
  EXPECT_NE(error_of(o).find("--seed -5"), std::string::npos);
  EXPECT_FALSE(fs::exists(scratch("seed_bad")));
  for (const auto& d : {a, b, c}) fs::remove_all(d);
}

using binpick::test::files_under;

// report.md less its wall-clock line (times differ from run to run).
std::string without_times(const std::string& report) {
  std::istringstream in(report);
  std::string out;
  for (std::string line; std::getline(in, line);)
    if (line.find("| time per frame, ms") == std::string::npos) out += line + "\n";
  return out;
}

// Piles side by side (--jobs) write what one at a time writes: every file
// byte for byte but report.md's times. Each pile has a pipeline of its own:
// the shipped YOLO model's network and the oracle both hold one frame's
// state. One TP and one FP overlay: the first piles' must win over the
// ones a faster pile found first.
TEST(PickLoop, PilesSideBySideWriteWhatOneAtATimeWrites) {
  for (const std::string& detector :
       {std::string("oracle"), "yolo:" + std::string(BINPICK_SOURCE_DIR) + "/assets/detectors/hex_ring"}) {
    const fs::path cfg = pile_config("hex_ring", 6, 4);
    const fs::path one = temp("jobs_one"), three = temp("jobs_three");
    BenchOptions o = oracle_options(cfg, one);
    o.detector = detector;
    o.tests = 4;
    o.overlays = 1;
    o.jobs = 1;
    const auto totals = run_bench(o);
    o.out = three, o.jobs = 3;
    const auto totals3 = run_bench(o);
    EXPECT_EQ(totals3[0].tp, totals[0].tp) << detector;
    EXPECT_EQ(totals3[0].ar, totals[0].ar) << detector;
    auto a = files_under(one), b = files_under(three);
    ASSERT_EQ(a.size(), b.size()) << detector;
    for (auto& [name, bytes] : a) {
      ASSERT_TRUE(b.count(name)) << name;
      if (name == "report.md") EXPECT_EQ(without_times(bytes), without_times(b[name])) << detector;
      else EXPECT_EQ(bytes, b[name]) << name << " " << detector;
    }
    EXPECT_NE(b["report.md"].find("3 piles side by side"), std::string::npos) << detector;
  }
  BenchOptions bad = oracle_options(pile_config("hex_ring", 6, 4), temp("jobs_bad"));
  bad.jobs = -2;
  EXPECT_NE(error_of(bad).find("--jobs -2: must be >= 0"), std::string::npos) << error_of(bad);
  EXPECT_FALSE(fs::exists(bad.out));
}

// Shards of a run (--shard i/N), merged (--merge), write what the run writes:
// every file byte for byte but report.md's times. Pile 2 of 3 is shard 1's,
// so its overlay must give way to pile 1's when one TP overlay is kept. A
// missing, repeated or foreign shard is an error, and nothing is written.
TEST(PickLoop, ShardsMergeToWhatOneRunWrites) {
  const fs::path cfg = pile_config("hex_ring", 5, 4), one = temp("shard_one"), merged = temp("shard_merged");
  const fs::path s0 = temp("shard_0"), s1 = temp("shard_1");
  BenchOptions o = oracle_options(cfg, one);
  o.tests = 3;
  o.overlays = 1;
  o.command = "bench_test --out " + merged.string();  // what the merge writes at the top
  const auto totals = run_bench(o);
  BenchOptions shard = o;
  shard.shard = true, shard.shard_count = 2, shard.rerun_command = "bench_test";
  shard.out = s0, shard.shard_index = 0;
  const auto totals0 = run_bench(shard);
  shard.out = s1, shard.shard_index = 1;
  const auto totals1 = run_bench(shard);
  ASSERT_EQ(totals.size(), 1u);
  EXPECT_EQ(totals0[0].picks + totals1[0].picks, totals[0].picks);
  EXPECT_TRUE(fs::exists(s0 / "shard.json"));
  EXPECT_FALSE(fs::exists(s0 / "report.md"));
  BenchOptions m;
  m.out = merged;
  m.merge = {s1, s0};  // in any order
  const auto merged_totals = run_bench(m);
  EXPECT_EQ(merged_totals[0].tp, totals[0].tp);
  EXPECT_EQ(merged_totals[0].ar, totals[0].ar);
  auto a = files_under(one), b = files_under(merged);
  ASSERT_EQ(a.size(), b.size());
  for (auto& [name, bytes] : a) {
    ASSERT_TRUE(b.count(name)) << name;
    if (name == "report.md") EXPECT_EQ(without_times(bytes), without_times(b[name]));
    else EXPECT_EQ(bytes, b[name]) << name;
  }
  EXPECT_TRUE(a.count("overlays/small_hex_ring_test1_pick01_TP.png"));
  EXPECT_EQ(a.size(), 6u);  // report, per_pick, summary, 2 plots, 1 overlay
  // A sweep's shards merge to its sweep.md as well.
  o.sweep = "oracle", o.out = temp("shard_sweep_one"), o.command = "bench_test --out " + scratch("shard_sweep").string();
  run_bench(o);
  shard.sweep = "oracle", shard.out = temp("shard_sweep_0"), shard.shard_index = 0;
  run_bench(shard);
  shard.out = temp("shard_sweep_1"), shard.shard_index = 1;
  run_bench(shard);
  m.merge = {scratch("shard_sweep_0"), scratch("shard_sweep_1")}, m.out = temp("shard_sweep");
  run_bench(m);
  EXPECT_EQ(read_file(scratch("shard_sweep_one") / "sweep.md"), read_file(scratch("shard_sweep") / "sweep.md"));
  EXPECT_EQ(read_file(scratch("shard_sweep_one") / "per_pick.csv"), read_file(scratch("shard_sweep") / "per_pick.csv"));
  // Bad merges.
  for (const auto& [dirs, says] : std::vector<std::pair<std::vector<fs::path>, std::string>>{
           {{s0}, "shards 1 of 2 are missing"},
           {{s0, s0}, "shard 0/2 is given twice"},
           {{s0, scratch("shard_sweep_1")}, "a shard with another sweep"},
           {{s0, one}, "shard.json: no shard file"}}) {
    m.merge = dirs, m.out = temp("shard_bad");
    EXPECT_NE(error_of(m).find(says), std::string::npos) << error_of(m);
    EXPECT_FALSE(fs::exists(scratch("shard_bad")));
  }
  // The same command on another config (the file changed between shards).
  shard.sweep = "", shard.configs = {pile_config("circular_ring", 3, 4)}, shard.out = temp("shard_other");
  shard.shard_index = 1;
  run_bench(shard);
  m.merge = {s0, scratch("shard_other")}, m.out = temp("shard_bad");
  EXPECT_NE(error_of(m).find("holds other configs or variants"), std::string::npos) << error_of(m);
  EXPECT_FALSE(fs::exists(scratch("shard_bad")));
}

// Three sensor frames per pick, fused (bench.capture_frames / --capture-frames):
// the oracle pile stays all TP, the report says how many frames, and the
// output is still the same for the same seed.
TEST(PickLoop, FusedCapturesKeepTheOraclePileAllTrueAndDeterministic) {
  const fs::path cfg = pile_config("circular_ring", 6, 4), a = temp("fused_a"), b = temp("fused_b");
  BenchOptions o = oracle_options(cfg, a);
  o.capture_frames = 3;
  const auto totals = run_bench(o);
  ASSERT_EQ(totals.size(), 1u);
  EXPECT_EQ(totals[0].tp, 6);
  EXPECT_EQ(totals[0].fp, 0);
  EXPECT_NE(read_file(a / "report.md").find("| sensor frames per pick (fused per pixel: the median of the surface most frames see; the paper: 1) | 3 |"),
            std::string::npos);
  o.out = b;
  run_bench(o);
  EXPECT_EQ(read_file(a / "per_pick.csv"), read_file(b / "per_pick.csv"));
  fs::remove_all(a);
  fs::remove_all(b);
}

// Known answer: without sensor noise every fused frame is the same frame, and
// their median is that frame, so the pipeline must see exactly what one frame
// gives it. Fails if fused captures change a pipeline parameter (they set the
// hex ring's Eq. 5 delta to 1.5 mm until 2026-12-19).
TEST(PickLoop, FusedNoiseFreeFramesPickExactlyAsOneFrame) {
  const fs::path sensor = static_multipath_profile("fused_sensor");
  const fs::path cfg = pile_config("hex_ring", 6, 5, "", sensor), a = temp("fused_one"), b = temp("fused_three");
  BenchOptions o = oracle_options(cfg, a);
  o.noise_scale = 0;
  o.capture_frames = 1;
  run_bench(o);
  o.out = b;
  o.capture_frames = 3;
  run_bench(o);
  const std::string one = read_file(a / "per_pick.csv");
  EXPECT_GT(std::count(one.begin(), one.end(), '\n'), 3);
  EXPECT_EQ(one, read_file(b / "per_pick.csv"));
  for (const auto& d : {a, b, sensor.parent_path()}) fs::remove_all(d);
}

TEST(PickLoop, AveragedNoiseFreeFramesPickExactlyAsOneFrame) {
  // Without sensor noise (and with static multipath) every frame finds the
  // same poses, and their average is the pose itself, bit for bit.
  const fs::path sensor = static_multipath_profile("avg_sensor");
  const fs::path cfg = pile_config("hex_ring", 6, 5, "", sensor), a = temp("avg_one"), b = temp("avg_three");
  BenchOptions o = oracle_options(cfg, a);
  o.noise_scale = 0;
  run_bench(o);
  o.out = b;
  o.average_frames = 3;
  run_bench(o);
  const std::string one = read_file(a / "per_pick.csv");
  EXPECT_GT(std::count(one.begin(), one.end(), '\n'), 3);
  EXPECT_EQ(one, read_file(b / "per_pick.csv"));
  const auto summary = nlohmann::json::parse(read_file(b / "summary.json"));
  EXPECT_EQ(summary[0]["average_frames"], 3);
  EXPECT_FALSE(nlohmann::json::parse(read_file(a / "summary.json"))[0].contains("average_frames"));
  for (const auto& d : {a, b, sensor.parent_path()}) fs::remove_all(d);
}

// binpick run --average K on a recording of a still bin: here three frames
// of one simulated pile, each with its own sensor noise (binpick dataset
// --still), read as binpick capture's recordings are.
TEST(Run, AveragesPosesOverARecordedStillBin) {
  const fs::path cfg = pile_config("hex_ring", 4, 3), rec = temp("avg_rec"), copies = temp("avg_copies");
  DatasetOptions d;
  d.config = cfg;
  d.out = rec;
  d.frames_per_scene = 3;
  d.still = true;
  d.coco = d.darknet = false;
  d.progress = false;
  run_dataset(d);
  const Frame f0 = FileSource(rec / "train_pbr/000000").read(0);
  for (const auto& [name, bytes] : bop_scene_files({f0, f0, f0})) {
    fs::create_directories((copies / name).parent_path());
    write_file_atomic(copies / name, bytes);
  }
  const auto run = [&](const fs::path& scene, int average, const std::string& out, int fuse = 1) {
    RunOptions o;
    o.source = "file:" + scene.string();
    o.config = cfg;
    o.detector = "geometric";
    o.overlays = 0;
    o.average = average;
    o.fuse = fuse;
    o.out = temp(out);
    run_pipeline_job(o);
    return o.out;
  };
  struct Row {
    int im_id, obj_id;
    Eigen::Vector3d t;
    std::string pose;  // obj_id, R and t as written
  };
  const auto rows = [](const fs::path& out) {
    std::istringstream in(read_file(out / "estimates.csv"));
    std::string line;
    std::getline(in, line);  // header
    std::vector<Row> r;
    while (std::getline(in, line)) {
      std::vector<std::string> c;
      std::stringstream cells(line);
      for (std::string x; std::getline(cells, x, ',');) c.push_back(x);
      Row row{std::stoi(c[1]), std::stoi(c[2]), {}, c[2] + "," + c[4] + "," + c[5]};
      std::istringstream t(c[5]);
      t >> row.t.x() >> row.t.y() >> row.t.z();
      r.push_back(row);
    }
    return r;
  };
  const fs::path one_out = run(rec, 1, "avg_run1");
  const std::vector<Row> one = rows(one_out);
  const fs::path three_out = run(rec, 3, "avg_run3");
  const std::vector<Row> three = rows(three_out);
  // Three frames of the same poses: the first frame's poses, unchanged.
  std::string first, copied;
  for (const Row& r : one) first += r.im_id == 0 ? r.pose + "\n" : "";
  for (const Row& r : rows(run(copies, 3, "avg_copies3"))) copied += r.pose + "\n";
  ASSERT_FALSE(first.empty());
  EXPECT_EQ(copied, first);
  // One run of three frames, on image 0: the first frame's estimates, in
  // its order, each shift the mean of the same ring's origins found in each
  // frame alone (within 4 mm, the same class; the hex ring's symmetries
  // move no origin).
  std::vector<int> averaged;
  std::istringstream dets(read_file(three_out / "detections.jsonl"));
  for (std::string line; std::getline(dets, line);) {
    const auto j = nlohmann::json::parse(line);
    if (j["ok"]) averaged.push_back(j["averaged_poses"]);
    EXPECT_EQ(j["register"]["face_down"], false);  // the ring's flip is a symmetry: never posed face down
  }
  std::vector<Row> own;
  for (const Row& r : one)
    if (r.im_id == 0) own.push_back(r);
  ASSERT_EQ(three.size(), own.size());
  ASSERT_EQ(averaged.size(), own.size());
  int thrice = 0;
  for (size_t i = 0; i < own.size(); ++i) {
    EXPECT_EQ(three[i].im_id, 0);
    EXPECT_EQ(three[i].obj_id, own[i].obj_id);
    Eigen::Vector3d sum = own[i].t;
    int n = 1;
    for (const Row& r : one)
      if (r.im_id != 0 && r.obj_id == own[i].obj_id && (r.t - own[i].t).norm() <= 4) sum += r.t, ++n;
    EXPECT_EQ(averaged[i], n) << "estimate " << i;
    EXPECT_LT((sum / n - three[i].t).norm(), 1e-5) << "estimate " << i;
    thrice += n == 3;
  }
  EXPECT_GE(thrice, 1);
  // The frames.jsonl line says how many frames each run averaged; one frame writes no such key.
  EXPECT_NE(read_file(three_out / "frames.jsonl").find("\"average\":3"), std::string::npos);
  EXPECT_EQ(read_file(one_out / "frames.jsonl").find("\"average\""), std::string::npos);
  // More than the recording holds, 0, or a simulated source: a clear error, nothing written.
  for (const auto& [fuse, average, message] : {std::tuple{2, 2, "3 frames, fewer than --fuse 2 x --average 2"},
                                               std::tuple{1, 0, "--average 0: must be 1-100"}}) {
    try {
      run(rec, average, "avg_bad", fuse);
      ADD_FAILURE() << "no error";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(message), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(scratch("avg_bad")));
  }
  // A frame of another camera (another size) among the averaged ones: an
  // error naming it. Before, its poses were averaged in as if it were the first's.
  const fs::path mixed = temp("avg_mixed");
  Frame f_small = f0;
  f_small.depth_mm = f0.depth_mm(cv::Rect(0, 0, 256, 212)).clone();
  f_small.ir = f0.ir(cv::Rect(0, 0, 256, 212)).clone();
  for (const auto& [name, bytes] : bop_scene_files({f0, f_small})) {
    fs::create_directories((mixed / name).parent_path());
    write_file_atomic(mixed / name, bytes);
  }
  try {
    run(mixed, 2, "avg_bad");
    ADD_FAILURE() << "no error for frames of two sizes";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("image 0, frame 1 of its run: is 256 x 212, not the first frame's 512 x 424"),
              std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(fs::exists(scratch("avg_bad")));
  RunOptions sim;
  sim.source = "sim:" + cfg.string();
  sim.average = 2;
  sim.out = temp("avg_bad");
  EXPECT_THROW(run_pipeline_job(sim), Error);
  EXPECT_FALSE(fs::exists(scratch("avg_bad")));
  // A scene's id is its folder's number: 000007 is scene 7. A number past
  // int is an error naming the folder (it was an internal error, "stoi").
  const fs::path named = temp("avg_named");
  fs::create_directories(named);
  for (const char* n : {"000007", "99999999999"}) fs::copy(copies, named / n, fs::copy_options::recursive);
  const std::string csv = read_file(run(named / "000007", 1, "avg_seven") / "estimates.csv");
  EXPECT_EQ(csv.substr(csv.find('\n') + 1, 2), "7,") << csv;
  const std::string m = binpick::test::error_of([&] { run(named / "99999999999", 1, "avg_bad"); });
  EXPECT_NE(m.find("99999999999: the scene folder's number is past the largest scene id"), std::string::npos) << m;
  EXPECT_FALSE(fs::exists(scratch("avg_bad")));
  for (const char* d : {"avg_rec", "avg_copies", "avg_run1", "avg_run3", "avg_copies3", "avg_mixed", "avg_named", "avg_seven"})
    temp(d);  // removes it
}

TEST(PickLoop, AveragePoseKnownAnswers) {
  const ObjectModel hex = load_object_model(fs::path(BINPICK_SOURCE_DIR) / "assets/objects/hex_ring");
  const auto syms = metrics::symmetry_transforms(hex.symmetries);
  const auto estimate = [](double turn_deg, const Eigen::Vector3d& t, int class_id = 0) {
    ObjectEstimate e;
    e.ok = true;
    e.detection.class_id = class_id;
    e.reg.T_cam_obj = Isometry3::Identity();
    e.reg.T_cam_obj.linear() = (Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()) *
                                Eigen::AngleAxisd(turn_deg * M_PI / 180, Eigen::Vector3d::UnitZ()))
                                   .toRotationMatrix();
    e.reg.T_cam_obj.translation() = t;
    return e;
  };
  const Eigen::Vector3d t0(10, -20, 700);
  const auto frame = [](std::vector<ObjectEstimate> objects) {
    PipelineResult r;
    r.objects = std::move(objects);
    return r;
  };
  const ObjectEstimate a = estimate(6, t0);
  int used = 0;
  // +6 and -6 deg about the axis average to 0; the second frame's pose is
  // found 60 deg on (the hex ring's symmetry), 2 mm away.
  ObjectEstimate m = average_pose(a, {frame({estimate(54, t0 + Eigen::Vector3d(2, 0, 0))})}, syms, 4, &used);
  EXPECT_EQ(used, 2);
  EXPECT_NEAR(metrics::re(m.reg.T_cam_obj.linear(), estimate(0, t0).reg.T_cam_obj.linear()) * 180 / M_PI, 0, 1e-9);
  EXPECT_NEAR((m.reg.T_cam_obj.translation() - (t0 + Eigen::Vector3d(1, 0, 0))).norm(), 0, 1e-9);
  // Of one frame's estimates, the one of the same class near a's origin; the
  // others (10 mm away, another class, no pose) leave a's pose as it was.
  ObjectEstimate none = estimate(-6, t0);
  none.ok = false;
  m = average_pose(a, {frame({estimate(-6, t0 + Eigen::Vector3d(10, 0, 0)), estimate(-6, t0, 1), none})}, syms, 4,
                   &used);
  EXPECT_EQ(used, 1);
  EXPECT_TRUE(m.reg.T_cam_obj.isApprox(a.reg.T_cam_obj, 0));
  // Three frames: +6, 0, 0 and -3 -> +0.75 deg.
  m = average_pose(a, {frame({estimate(0, t0)}), frame({estimate(0, t0)}), frame({estimate(-3, t0)})}, syms, 4, &used);
  EXPECT_EQ(used, 4);
  EXPECT_NEAR(metrics::re(m.reg.T_cam_obj.linear(), estimate(0.75, t0).reg.T_cam_obj.linear()) * 180 / M_PI, 0, 1e-6);
  // The same pose found again leaves it exactly as it was.
  m = average_pose(a, {frame({a})}, syms, 4, &used);
  EXPECT_EQ(used, 2);
  EXPECT_TRUE(m.reg.T_cam_obj.isApprox(a.reg.T_cam_obj, 0));
  // A part with no symmetry: the pose half a turn about x (face down, where
  // a is face up) is another answer, left out; one 40 deg on about the axis
  // is within the 45 deg bound and averaged in. The hex ring's flip makes
  // the face-down pose the same one.
  const auto no_syms = metrics::symmetry_transforms(Symmetries{});
  ASSERT_EQ(no_syms.size(), 1u);
  ObjectEstimate down = a;
  down.reg.T_cam_obj.linear() = a.reg.T_cam_obj.linear() * Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  m = average_pose(a, {frame({down})}, no_syms, 4, &used);
  EXPECT_EQ(used, 1);
  EXPECT_TRUE(m.reg.T_cam_obj.isApprox(a.reg.T_cam_obj, 0));
  m = average_pose(a, {frame({down}), frame({estimate(46, t0)})}, no_syms, 4, &used);
  EXPECT_EQ(used, 2);
  EXPECT_NEAR(metrics::re(m.reg.T_cam_obj.linear(), estimate(26, t0).reg.T_cam_obj.linear()) * 180 / M_PI, 0, 1e-6);
  m = average_pose(a, {frame({down})}, syms, 4, &used);
  EXPECT_EQ(used, 2);
  EXPECT_TRUE(m.reg.T_cam_obj.isApprox(a.reg.T_cam_obj, 1e-12));
}

TEST(PickScore, WrongPoseIsFalsePositiveButASymmetricTurnIsNot) {
  const Rendered x = render_pile(pile_config("hex_ring", 6, 5), 5);
  const auto& gt = x.r.frame.gt;
  const Frame& f = x.r.frame.sensor.frame;
  int checked = 0;
  for (const auto& g : gt.objects) {
    if (!g.topmost || g.visib_fract < 0.9) continue;
    ObjectEstimate e = true_pose_estimate(g);
    PickScore s = score_pick(e, gt, f, x.models.models, x.spec.bench);
    EXPECT_TRUE(s.tp) << "object " << g.id << ": " << s.reason;
    EXPECT_EQ(s.gt_id, g.id);
    EXPECT_NEAR(s.mssd_mm, 0, 1e-6);
    EXPECT_GT(s.mask_iou, 0.8);
    // 20 degrees about the ring's axis: MSSD 2 r sin(10 deg) = 9 mm > 0.1 d = 5.2 mm.
    const Isometry3 T_true = e.reg.T_cam_obj;
    Isometry3 turn = Isometry3::Identity();
    turn.linear() = Eigen::AngleAxisd(20 * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    e.reg.T_cam_obj = T_true * turn;
    s = score_pick(e, gt, f, x.models.models, x.spec.bench);
    EXPECT_FALSE(s.tp);
    EXPECT_EQ(s.reason, "wrong_pose");
    // 60 degrees: the hex ring's symmetry, the same pose.
    turn.linear() = Eigen::AngleAxisd(60 * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    e.reg.T_cam_obj = T_true * turn;
    s = score_pick(e, gt, f, x.models.models, x.spec.bench);
    EXPECT_TRUE(s.tp) << s.reason;
    // No pose at all.
    e.ok = false;
    EXPECT_EQ(score_pick(e, gt, f, x.models.models, x.spec.bench).reason, "no_pose");
    ++checked;
  }
  EXPECT_GT(checked, 0);
  // A box on the bare floor, far from every ring: no object.
  ObjectEstimate floor;
  floor.ok = true;
  floor.detection = {cv::Rect(0, 0, 12, 12), 0, 1.0f};
  EXPECT_EQ(score_pick(floor, gt, f, x.models.models, x.spec.bench).reason, "no_object");
}

TEST(PickScore, APickThatIsNotTopmostIsFalsePositive) {
  int covered = 0, not_topmost = 0;
  for (uint64_t seed : {1u, 2u, 3u}) {
    const Rendered x = render_pile(pile_config("hex_ring", 14, int(seed)), seed);
    for (const auto& g : x.r.frame.gt.objects) {
      if (g.topmost || g.visib_fract < 0.3) continue;
      // Its true pose, yet it is covered: never TP.
      const PickScore s = score_pick(true_pose_estimate(g), x.r.frame.gt, x.r.frame.sensor.frame, x.models.models,
                                     x.spec.bench);
      EXPECT_FALSE(s.tp);
      EXPECT_TRUE(s.reason == "not_topmost" || s.reason == "two_objects") << s.reason << " object " << g.id;
      ++covered;
      not_topmost += s.reason == "not_topmost";
    }
  }
  EXPECT_GT(covered, 0);
  EXPECT_GT(not_topmost, 0);
}

// The pose rule (bench_job.hpp): a box on a covered ring whose pose is that
// of a topmost ring showing in the box is a pick of that ring, and TP; the
// box rule alone says not_topmost. A pose of a ring outside the box does
// not move the pick.
TEST(PickScore, APoseOnATopmostRingInTheBoxIsThatRingsPick) {
  int moved = 0, outside = 0;
  for (uint64_t seed : {1u, 2u, 3u}) {
    const Rendered x = render_pile(pile_config("hex_ring", 14, int(seed)), seed);
    const auto& objs = x.r.frame.gt.objects;
    const Frame& f = x.r.frame.sensor.frame;
    for (const auto& b : objs) {
      if (b.topmost || b.visib_fract < 0.3) continue;
      for (const auto& a : objs) {
        if (!a.topmost || a.visib_fract < 0.9) continue;
        ObjectEstimate e = true_pose_estimate(a);
        e.detection.box = b.bbox_visib;  // the box is the covered ring's
        const PickScore s = score_pick(e, x.r.frame.gt, f, x.models.models, x.spec.bench);
        const bool shows = cv::countNonZero(a.mask_visib(b.bbox_visib)) > 0;
        if (shows) {
          EXPECT_TRUE(s.tp) << s.reason << " pose of " << a.id << " in the box of " << b.id;
          EXPECT_EQ(s.gt_id, a.id);
          EXPECT_EQ(s.box_gt_id, b.id);
          EXPECT_TRUE(s.box_reason == "not_topmost" || s.box_reason == "two_objects") << s.box_reason;
          ++moved;
        } else {
          EXPECT_FALSE(s.tp);
          EXPECT_EQ(s.gt_id, b.id);
          EXPECT_EQ(s.reason, "not_topmost");
          EXPECT_EQ(s.box_reason, s.reason);
          ++outside;
        }
      }
    }
  }
  EXPECT_GT(moved, 0);
  EXPECT_GT(outside, 0);
}

// A ring's level neighbour, from the noise-free ids and depth: the pixels of
// another object within 2 px of the ring's visible mask and 3 mm of its depth.
TEST(PickScore, LevelContactCountsNeighboursAtTheRingsHeightOnly) {
  scene::FrameGroundTruth gt;
  gt.instance_ids = cv::Mat(20, 20, CV_32S, cv::Scalar(render::kStaticHit));
  cv::Mat z(20, 20, CV_32F, cv::Scalar(720));  // the bin floor
  const auto put = [&](int id, const cv::Rect& r, float depth) {
    gt.instance_ids(r).setTo(id);
    z(r).setTo(depth);
    scene::ObjectGroundTruth o;
    o.id = id;
    o.px_count_visib = r.area();
    o.bbox_visib = r;
    gt.objects.push_back(o);
  };
  put(0, cv::Rect(5, 5, 5, 5), 700);     // the ring: columns 5-9, rows 5-9
  put(1, cv::Rect(10, 5, 4, 5), 701.5);  // touching its right side, level: 2 columns x 5 rows within 2 px
  put(2, cv::Rect(5, 10, 5, 3), 710);    // touching its bottom, 10 mm deeper: not level
  EXPECT_EQ(level_contact_px(gt, z, 0), 10);
  EXPECT_EQ(level_contact_px(gt, z, 0, 1), 5);       // 1 px: one column
  EXPECT_EQ(level_contact_px(gt, z, 0, 2, 1.0), 0);  // 1.5 mm apart is not within 1 mm
  // Ring 2 within 12 mm: ring 0's rows 8-9 (10 px) and ring 1's corner (rows 8-9, columns 10-11).
  EXPECT_EQ(level_contact_px(gt, z, 2, 2, 12.0), 14);
  EXPECT_EQ(level_contact_px(gt, z, 7), 0);  // no such object
  EXPECT_THROW(level_contact_px(gt, cv::Mat(), 0), Error);
}

// The pick's pool: verified poses first, then poses that failed only a soft
// check (rim, support, behind, angle, bounds), then all.
TEST(PickLoop, PoolPrefersVerifiedThenSoftFailures) {
  const auto est = [](bool checked, const std::string& reason) {
    ObjectEstimate e;
    e.verify.checked = checked;
    e.verify.pass = checked && reason.empty();
    e.verify.reason = reason;
    return e;
  };
  EXPECT_EQ(pick_pool({est(true, "box"), est(true, ""), est(true, "support"), est(true, "")}),
            (std::vector<size_t>{1, 3}));
  EXPECT_EQ(pick_pool({est(true, "box"), est(true, "rim"), est(true, "occluded"), est(true, "angle"), est(true, "support"),
                       est(true, "behind"), est(true, "bounds")}),
            (std::vector<size_t>{1, 3, 4, 5, 6}));
  EXPECT_EQ(pick_pool({est(true, "box"), est(true, "occluded"), est(false, "")}), (std::vector<size_t>{0, 1, 2}));
  EXPECT_TRUE(pick_pool({}).empty());
  // Skipped estimates are in no tier; the tiers fall through as without them.
  EXPECT_EQ(pick_pool({est(true, ""), est(true, "support"), est(true, "")}, {true, false, true}),
            (std::vector<size_t>{1}));
  EXPECT_EQ(pick_pool({est(true, "box"), est(true, "")}, {false, true}), (std::vector<size_t>{0}));
  EXPECT_TRUE(pick_pool({est(true, "")}, {true}).empty());
}

// BenchSpec::skip_failed_spots: an estimate within a failed spot's radius
// (inclusive) of it is skipped; a spot marks every estimate near it.
TEST(PickLoop, FailedSpotsMarkTheEstimatesWithinTheirRadius) {
  const auto at = [](double x, double y, double z) {
    ObjectEstimate e;
    e.reg.T_cam_obj.translation() = Eigen::Vector3d(x, y, z);
    return e;
  };
  const std::vector<ObjectEstimate> objects = {at(0, 0, 700), at(26, 0, 700), at(26.01, 0, 700), at(100, 50, 690)};
  EXPECT_EQ(at_failed_spots(objects, {}), (std::vector<bool>{false, false, false, false}));
  EXPECT_EQ(at_failed_spots(objects, {{Eigen::Vector3d(0, 0, 700), 26}}), (std::vector<bool>{true, true, false, false}));
  EXPECT_EQ(at_failed_spots(objects, {{Eigen::Vector3d(0, 0, 700), 26}, {Eigen::Vector3d(100, 50, 700), 10}}),
            (std::vector<bool>{true, true, false, true}));
}

// A bin brighter than Eq. 2's threshold (ir_albedo 0.5): the shipped round
// model boxes the floor, a pick there takes nothing out, and the next frame
// shows the same box. The paper's loop picks it again and again up to
// max_picks; with skip_failed_spots each such spot is picked once.
TEST(PickLoop, APickThatTakesNothingOutIsNotMadeAtItsSpotAgain) {
  const std::string bright = "bin:\n  ir_albedo: 0.5\nbench:\n  detector: yolo:" + std::string(BINPICK_SOURCE_DIR) +
                             "/assets/detectors/circular_ring\n";
  const auto run = [&](const std::string& extra, const std::string& name) {
    BenchOptions o = oracle_options(pile_config("circular_ring", 6, 4, bright + extra), temp(name));
    o.detector.clear();  // the config's: YOLO
    o.tests = 2;
    run_bench(o);
    return std::make_pair(read_file(o.out / "per_pick.csv"), read_file(o.out / "report.md"));
  };
  const auto [paper, paper_md] = run("", "failed_spots_off");
  const auto [skip, skip_md] = run("  skip_failed_spots: true\n", "failed_spots_on");
  // Test 2's picks: result and reason (columns 17 and 18), no_object ones counted.
  const auto test2 = [](const std::string& csv, int* no_object) {
    std::istringstream in(csv);
    std::string line, out;
    *no_object = 0;
    std::getline(in, line);
    while (std::getline(in, line)) {
      std::vector<std::string> c;
      std::stringstream ls(line);
      for (std::string f; std::getline(ls, f, ',');) c.push_back(f);
      if (c.size() < 18 || c[1] != "2") continue;
      out += c[16] + " " + c[17] + ";";
      *no_object += c[17] == "no_object";
    }
    return out;
  };
  int off_n = 0, on_n = 0;
  const std::string off = test2(paper, &off_n), on = test2(skip, &on_n);
  EXPECT_GE(off_n, 5) << off;  // picks on the floor, to max_picks (12)
  EXPECT_LT(on_n, off_n) << on;
  // The same picks up to and including the first that took nothing.
  const size_t first = off.find("no_object;");
  ASSERT_NE(first, std::string::npos);
  EXPECT_EQ(on.substr(0, first + 10), off.substr(0, first + 10));
  EXPECT_NE(paper_md.find("| why each test ended | bin empty, max_picks |"), std::string::npos);
  EXPECT_EQ(skip_md.find("max_picks |"), std::string::npos);
  // The report counts the spots (one per pick that took nothing out: gt_id
  // -1, column 6, in every test) and the estimates skipped there.
  int spots = 0;
  {
    std::istringstream in(skip);
    std::string line;
    std::getline(in, line);
    while (std::getline(in, line)) {
      std::vector<std::string> c;
      std::stringstream ls(line);
      for (std::string f; std::getline(ls, f, ',');) c.push_back(f);
      spots += c.size() >= 18 && c[5] == "-1" && c[17] == "no_object";
    }
  }
  EXPECT_GE(spots, on_n);
  EXPECT_EQ(paper_md.find("skip_failed_spots"), std::string::npos);
  EXPECT_NE(skip_md.find("| spots where a pick took nothing out, not picked again (bench: skip_failed_spots) | " +
                         std::to_string(spots) + "; estimates skipped there in later frames: "),
            std::string::npos)
      << skip_md;
}

// Known answers for the regression gates (bench --min-precision,
// --min-recall): a config under a gate is named with its numbers, one at it
// passes, and no gate passes everything.
TEST(PickLoop, RegressionGatesNameEachConfigUnderThem) {
  BenchTotals hex, circ, empty;
  hex.config = "paper_hex", hex.picks = 2983, hex.tp = 2770, hex.precision = 100.0 * 2770 / 2983,
  hex.recall_topmost = 92.4, hex.ar = 0.178;
  circ.config = "paper_circular", circ.picks = 1986, circ.tp = 1915, circ.precision = 95.0, circ.recall_topmost = 96.4;
  circ.ar = 0.25;
  empty.config = "nothing";  // no pick: precision 0
  BenchOptions o;
  EXPECT_TRUE(bench_gate_failures({hex, circ, empty}, o).empty());
  o.min_precision = 95;
  std::vector<std::string> f = bench_gate_failures({hex, circ}, o);
  ASSERT_EQ(f.size(), 1u);  // 95.0 is at the gate, and passes
  EXPECT_EQ(f[0], "paper_hex: precision 92.86 % (TP 2770 of 2983 picks) is under --min-precision 95");
  o.min_precision = 92.9;  // 92.86 prints as 92.9 in the report, and fails
  EXPECT_EQ(bench_gate_failures({hex}, o).size(), 1u);
  o.min_precision = 0;
  EXPECT_TRUE(bench_gate_failures({hex, circ, empty}, o).empty());
  o.min_precision = 1;
  f = bench_gate_failures({empty}, o);
  ASSERT_EQ(f.size(), 1u);
  EXPECT_EQ(f[0], "nothing: no pick at all (nothing was detected), under --min-precision 1");
  o.min_precision.reset();
  o.min_recall = 93;
  f = bench_gate_failures({hex, circ}, o);
  ASSERT_EQ(f.size(), 1u);
  EXPECT_EQ(f[0], "paper_hex: recall of topmost objects 92.40 % is under --min-recall 93");
  o.min_precision = 95;
  EXPECT_EQ(bench_gate_failures({hex, circ}, o).size(), 2u);
  o = BenchOptions{};
  o.min_ar = 0.25;  // at the gate passes
  f = bench_gate_failures({hex, circ, empty}, o);
  ASSERT_EQ(f.size(), 2u);
  EXPECT_EQ(f[0], "paper_hex: BOP AR 0.1780 is under --min-ar 0.25");
  EXPECT_EQ(f[1], "nothing: BOP AR 0.0000 is under --min-ar 0.25");
  o.min_ar = 0;
  EXPECT_TRUE(bench_gate_failures({hex, circ, empty}, o).empty());
}

// A sweep's variants each change one setting of the command's own: its
// --detector, pipeline switches, noise scale and --capture-frames. Before,
// a sweep dropped them without a word (`--sweep all --no-plane` ran with the
// plane stage, and with each config's detector).
TEST(PickLoop, ASweepChangesOneSettingOfTheCommandsOwn) {
  const fs::path cfg = pile_config("hex_ring", 6, 4);
  BenchOptions plain = oracle_options(cfg, temp("sweep_plain"));
  plain.pipeline.plane.enabled = false;
  run_bench(plain);
  BenchOptions swept = plain;
  swept.out = temp("sweep_default"), swept.sweep = "default";
  run_bench(swept);
  const std::string picks = read_file(scratch("sweep_plain") / "per_pick.csv");
  EXPECT_EQ(picks, read_file(scratch("sweep_default") / "per_pick.csv"));
  const std::string table = read_file(scratch("sweep_default") / "sweep.md");
  EXPECT_NE(table.find("| default | small_hex_ring | oracle |"), std::string::npos) << table;
  // The plane stage was off in both: with it the poses differ.
  run_bench(oracle_options(cfg, temp("sweep_with_plane")));
  EXPECT_NE(picks, read_file(scratch("sweep_with_plane") / "per_pick.csv"));
}

// --sensor runs the same piles under another sensor profile: the config's
// own profile given again changes no byte, another one changes the frames.
TEST(PickLoop, ASensorProfileReplacesEachConfigs) {
  const fs::path cfg = pile_config("hex_ring", 6, 4);
  run_bench(oracle_options(cfg, temp("sensor_own")));
  BenchOptions same = oracle_options(cfg, temp("sensor_again"));
  same.sensor = kKinectV2;
  run_bench(same);
  const std::string picks = read_file(scratch("sensor_own") / "per_pick.csv");
  EXPECT_EQ(picks, read_file(scratch("sensor_again") / "per_pick.csv"));
  BenchOptions other = oracle_options(cfg, temp("sensor_bilateral"));
  other.sensor = fs::path(BINPICK_SOURCE_DIR) / "assets/sensors/kinect_v2_bilateral.yaml";
  run_bench(other);
  EXPECT_NE(picks, read_file(scratch("sensor_bilateral") / "per_pick.csv"));
  BenchOptions missing = oracle_options(cfg, temp("sensor_missing"));
  missing.sensor = temp("none") / "nope.yaml";
  EXPECT_NE(error_of(missing).find("nope.yaml"), std::string::npos) << error_of(missing);
  EXPECT_FALSE(fs::exists(scratch("sensor_missing")));
}

TEST(PickLoop, BadInputIsAClearErrorAndWritesNothing) {
  const fs::path cfg = pile_config("hex_ring", 3, 1), out = temp("bad");
  BenchOptions o = oracle_options(cfg, out);
  o.configs = {temp("none") / "missing.yaml"};
  EXPECT_NE(error_of(o).find("missing.yaml"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
  o = oracle_options(cfg, out);
  o.sweep = "no_such_variant";
  EXPECT_NE(error_of(o).find("no_such_variant"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
  o = oracle_options(cfg, out);
  o.capture_frames = -2;
  EXPECT_NE(error_of(o).find("--capture-frames -2"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
  o = oracle_options(cfg, out);
  o.min_precision = 100.5;
  EXPECT_NE(error_of(o).find("--min-precision 100.5: must be a percentage from 0 to 100"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
  o = oracle_options(cfg, out);
  o.min_ar = 1.5;
  EXPECT_NE(error_of(o).find("--min-ar 1.5: must be from 0 to 1"), std::string::npos) << error_of(o);
  EXPECT_FALSE(fs::exists(out));
  o = oracle_options(cfg, out);
  o.min_ar = 0.1;
  o.sweep = "default";
  EXPECT_NE(error_of(o).find("--min-ar: gates a plain run, not a sweep"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
  o = oracle_options(cfg, out);
  o.min_recall = 90;
  o.sweep = "default";
  EXPECT_NE(error_of(o).find("--min-recall: gates a plain run, not a sweep"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
  o = oracle_options(cfg, out);
  o.min_precision = 90;
  o.shard = true, o.shard_count = 2;
  EXPECT_NE(error_of(o).find("a shard holds part of its piles"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
  o = oracle_options(cfg, out);
  o.average_frames = 0;
  EXPECT_NE(error_of(o).find("--average-frames 0: must be 1-100"), std::string::npos) << error_of(o);
  EXPECT_FALSE(fs::exists(out));
  o = oracle_options(cfg, out);
  o.tests = -1;
  EXPECT_NE(error_of(o).find("--tests -1: must be >= 1"), std::string::npos) << error_of(o);
  EXPECT_FALSE(fs::exists(out));
  o = oracle_options(cfg, out);
  o.overlays = -3;
  EXPECT_NE(error_of(o).find("--overlays -3: must be >= 0"), std::string::npos) << error_of(o);
  EXPECT_FALSE(fs::exists(out));
  o = oracle_options(cfg, out);
  o.detector = "yolo:" + temp("no_model").string();
  EXPECT_NE(error_of(o).find("detector folder not found"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
  // An --out that cannot be made (under a file) fails before the configs
  // are even read, not after the run; nothing is left behind.
  const fs::path file = temp("a_file");
  std::ofstream(file) << "x";
  o = oracle_options(cfg, file / "sub" / "out");
  o.configs = {temp("none") / "missing.yaml"};
  std::string m = error_of(o);
  EXPECT_NE(m.find((file / "sub").string() + ": cannot create folder"), std::string::npos) << m;
  EXPECT_EQ(read_file(file), "x");
  EXPECT_NE(error_of(oracle_options(cfg, file)).find("exists and is not a folder"), std::string::npos);
  EXPECT_EQ(read_file(file), "x");
  // A check that passes leaves nothing either: the run still writes nothing
  // on a later error.
  o = oracle_options(cfg, out / "deeper");
  o.noise_scale = -1;
  EXPECT_NE(error_of(o).find("--noise-scale"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
  // binpick run and binpick eval check their --out the same way, first.
  RunOptions r;
  r.source = "sim:" + cfg.string();
  r.out = file / "run";
  try {
    run_pipeline_job(r);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("cannot create folder"), std::string::npos) << e.what();
  }
  try {
    run_eval(eval_options(temp("no_dataset"), temp("no.csv"), file / "eval"));
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("cannot create folder"), std::string::npos) << e.what();
  }
  fs::remove(file);
  fs::create_directories(out);
  std::ofstream(out / "keep.txt") << "x";
  EXPECT_NE(error_of(oracle_options(cfg, out)).find("not empty"), std::string::npos);
  EXPECT_EQ(read_file(out / "keep.txt"), "x");
  // A typo in the bench section names the file and the key.
  const fs::path typo = pile_config("hex_ring", 3, 2, "bench:\n  testz: 3\n");
  m = error_of(oracle_options(typo, temp("typo")));
  EXPECT_NE(m.find("pile.yaml"), std::string::npos) << m;
  EXPECT_NE(m.find("bench.testz"), std::string::npos) << m;
  fs::remove_all(out);
}

// binpick eval on a BOP dataset: the true poses of every target score AR 1,
// the same poses 8 mm off score less, a bad row is named by file:line.
TEST(Eval, TruePosesScoreOneAndShiftedPosesLess) {
  const fs::path ds = eval_dataset("eval_ds");
  const auto csv = [&](double shift_mm) { return true_pose_rows(ds, shift_mm); };
  const fs::path est = temp("eval_est.csv");
  std::ofstream(est) << csv(0);
  const EvalResult exact = run_eval(eval_options(ds, est, temp("eval_out")));
  EXPECT_GT(exact.ar.targets, 0);
  EXPECT_NEAR(exact.ar.ar, 1.0, 1e-9);
  EXPECT_EQ(exact.errors.matched, exact.ar.estimates);
  EXPECT_EQ(exact.errors.within_tenth_diameter, exact.errors.matched);
  EXPECT_NEAR(exact.errors.te_p90_mm, 0, 1e-6);
  EXPECT_NEAR(exact.errors.mssd_p90_mm, 0, 1e-6);

  std::ofstream(est) << csv(8);
  const EvalResult off = run_eval(eval_options(ds, est, temp("eval_out2")));
  // VSD's renders at bop_toolkit's pixel centres (x + 0.5 of K, the
  // default) or at K's integer ones: only AR_VSD may move, and scores.json
  // says which.
  const fs::path out_half = temp("eval_out2h"), out_int = temp("eval_out2i");
  EvalOptions integer_pixels = eval_options(ds, est, out_int);
  integer_pixels.vsd_integer_pixel_centres = true;
  const EvalResult off_i = run_eval(integer_pixels);
  const EvalResult off_h = run_eval(eval_options(ds, est, out_half));
  EXPECT_EQ(off_i.ar.ar_mssd, off_h.ar.ar_mssd);
  EXPECT_EQ(off_i.ar.ar_mspd, off_h.ar.ar_mspd);
  // 2 mm off, the renders' half pixel shows: this dataset's depth was ray
  // cast through K's integer pixel centres, so those renders line up with
  // it and score more of the estimates right (when written: AR_VSD 0.557
  // against 0.523).
  std::ofstream(est) << csv(2);
  EvalOptions near_i = eval_options(ds, est, temp("eval_out2ni"));
  near_i.vsd_integer_pixel_centres = true;
  const double near_int = run_eval(near_i).ar.ar_vsd,
               near_half = run_eval(eval_options(ds, est, temp("eval_out2nh"))).ar.ar_vsd;
  EXPECT_GT(near_int, near_half + 0.01);
  // VSD's delta: 15 mm, or 5 mm where the results file's BOP name says
  // ITODD, as bop_toolkit picks it; --vsd-delta sets it. Only AR_VSD moves.
  EXPECT_EQ(bop_toolkit_vsd_delta_mm("res/mymethod_itodd-test.csv"), 5);
  EXPECT_EQ(bop_toolkit_vsd_delta_mm("mymethod_itodd-test_1.csv"), 5);
  EXPECT_EQ(bop_toolkit_vsd_delta_mm("mymethod_ycbv-test.csv"), 15);
  EXPECT_EQ(bop_toolkit_vsd_delta_mm("itodd_ycbv-test.csv"), 15);
  EXPECT_EQ(bop_toolkit_vsd_delta_mm("estimates.csv"), 15);
  const fs::path itodd_named = temp("m_itodd-test.csv");
  fs::copy_file(est, itodd_named);
  EvalOptions delta5 = eval_options(ds, est, temp("eval_out2d5"));
  delta5.vsd_delta_mm = 5;
  const EvalResult near_5 = run_eval(delta5), near_named = run_eval(eval_options(ds, itodd_named, temp("eval_out2dn")));
  const EvalResult near_15 = run_eval(eval_options(ds, est, temp("eval_out2d15")));
  EXPECT_EQ(near_5.vsd_delta_mm, 5);
  EXPECT_EQ(near_named.vsd_delta_mm, 5);
  EXPECT_EQ(near_15.vsd_delta_mm, 15);
  EXPECT_EQ(near_named.ar.ar_vsd, near_5.ar.ar_vsd);
  EXPECT_NE(near_5.ar.ar_vsd, near_15.ar.ar_vsd);
  EXPECT_EQ(near_5.ar.ar_mssd, near_15.ar.ar_mssd);
  EXPECT_EQ(nlohmann::json::parse(read_file(scratch("eval_out2d5") / "scores.json"))["vsd_delta_mm"], 5);
  const auto centres = [](const fs::path& out) {
    return nlohmann::json::parse(read_file(out / "scores.json"))["vsd_pixel_centres"].get<std::string>();
  };
  EXPECT_EQ(centres(out_int).rfind("integer", 0), 0u);
  EXPECT_EQ(centres(out_half).rfind("bop_toolkit", 0), 0u);
  EXPECT_LT(off.ar.ar, 0.8);
  EXPECT_GT(off.ar.ar, 0.0);
  // Every estimate 8 mm off, turned by none: te and MSSD 8 mm, re 0, none
  // within 0.1 x the 52 mm diameter.
  EXPECT_EQ(off.errors.matched, off.ar.estimates);
  EXPECT_EQ(off.errors.within_tenth_diameter, 0);
  for (double v : {off.errors.te_median_mm, off.errors.te_p90_mm, off.errors.mssd_median_mm, off.errors.mssd_p90_mm})
    EXPECT_NEAR(v, 8.0, 1e-4);
  // re is acos((trace(R_est^T R_gt) - 1) / 2), as bop_toolkit computes it:
  // scene_gt.json's rotations are Bullet's floats, up to 7e-7 off
  // orthonormal in trace(R^T R), and read up to 0.05 deg against themselves.
  EXPECT_NEAR(off.errors.re_p90_deg, 0, 0.1);
  // No estimates (an estimator that found nothing): AR 0 and no error
  // statistics, null in scores.json rather than a made-up 0.
  std::ofstream(est) << "scene_id,im_id,obj_id,score,R,t,time\n";
  const fs::path none_out = temp("eval_none");
  const EvalResult none = run_eval(eval_options(ds, est, none_out));
  EXPECT_EQ(none.ar.estimates, 0);
  EXPECT_EQ(none.errors.matched, 0);
  EXPECT_TRUE(std::isnan(none.errors.mssd_median_mm));
  EXPECT_TRUE(nlohmann::json::parse(read_file(none_out / "scores.json"))["estimate_errors"]["te_mm"]["median"]
                  .is_null());
  // Bad rows name file:line, and nothing is written: R short of 9 values or
  // with a 10th, an id that is not a whole number, a NaN, a reflection, a
  // garbled rotation.
  for (const std::string bad : {"0,0,1,1.0,1 0 0,0 0 600,0.1", "0,0,1,1.0,1 0 0 0 1 0 0 0 1 0,0 0 600,0.1",
                                "0.5,0,1,1.0,1 0 0 0 1 0 0 0 1,0 0 600,0.1", "0,0,1,1.0,1 0 0 0 1 0 0 0 1,nan 0 600,0.1",
                                "0,0,1,1.0,1 0 0 0 1 0 0 0 -1,0 0 600,0.1", "0,0,1,1.0,1 0 0 0 1 0 0 0.5 1,0 0 600,0.1"}) {
    std::ofstream(est) << "scene_id,im_id,obj_id,score,R,t,time\n" << bad << "\n";
    try {
      run_eval(eval_options(ds, est, temp("eval_out3")));
      ADD_FAILURE() << "no error for " << bad;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("eval_est.csv:2"), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(scratch("eval_out3")));
  }
  // A file with CRLF line ends reads as with LF.
  {
    std::string crlf;
    for (char c : csv(0)) crlf += c == '\n' ? std::string("\r\n") : std::string(1, c);
    std::ofstream(est) << crlf;
    EXPECT_NEAR(run_eval(eval_options(ds, est, temp("eval_crlf"))).ar.ar, 1.0, 1e-9);
  }
  // So does one a spreadsheet saved with a UTF-8 byte order mark (bop_toolkit skips its header line).
  {
    std::ofstream(est) << "\xEF\xBB\xBF" << csv(0);
    EXPECT_NEAR(run_eval(eval_options(ds, est, temp("eval_bom"))).ar.ar, 1.0, 1e-9);
  }
  fs::remove_all(ds);
}

// The time column, as bop_toolkit's eval_bop19_pose reads it: the mean over
// the file's images of each image's time (bop19_average_time_per_image), -1
// when a row has none or -1 (BOP's "not measured"), and an error when one
// image's rows disagree by more than 1 ms. The scores do not depend on it.
TEST(Eval, TimeColumnIsBopToolkitsAverageTimePerImage) {
  const fs::path ds = eval_dataset("eval_time_ds");
  const fs::path est = temp("eval_time.csv");
  const auto eval_with = [&](const std::function<std::string(int)>& time, const std::string& out) {
    std::ofstream(est) << true_pose_rows(ds, 0, time);
    return run_eval(eval_options(ds, est, temp(out)));
  };
  const EvalResult timed = eval_with([](int im) { return im == 0 ? "0.25" : "0.35"; }, "eval_time_out");
  EXPECT_NEAR(timed.ar.ar, 1.0, 1e-9);
  EXPECT_DOUBLE_EQ(timed.average_time_per_image_s, 0.3);
  EXPECT_DOUBLE_EQ(nlohmann::json::parse(read_file(scratch("eval_time_out") / "scores.json"))["average_time_per_image_s"]
                       .get<double>(),
                   0.3);
  EXPECT_EQ(eval_with([](int im) { return im == 0 ? "0.25" : "-1"; }, "eval_time_out2").average_time_per_image_s, -1);
  const EvalResult untimed = eval_with([](int) { return ""; }, "eval_time_out3");
  EXPECT_EQ(untimed.average_time_per_image_s, -1);
  EXPECT_EQ(untimed.ar.ar, timed.ar.ar);
  // Within 1 ms the rows of an image agree (0.2504 and 0.25 are one time).
  int row = 0;
  EXPECT_NEAR(eval_with([&](int) { return ++row == 2 ? "0.2504" : "0.25"; }, "eval_time_out4").average_time_per_image_s,
              0.25, 1e-3);
  // Rows 2 and 3 are image 0's first two estimates: 0.25 s and 0.26 s for
  // one image is an error naming the second row, as is a time that is no
  // number, and a row with an 8th field; nothing is written.
  const std::string header = "scene_id,im_id,obj_id,score,R,t,time\n";
  const std::string rows = true_pose_rows(ds, 0, [](int) { return "0.25"; });
  const std::string first = rows.substr(header.size(), rows.find('\n', header.size()) + 1 - header.size());
  const std::string pose = first.substr(0, first.rfind(','));
  for (const auto& [bad, says] : std::vector<std::pair<std::string, std::string>>{
           {first + pose + ",0.26\n", "eval_time.csv:3: image 0 of scene 0 has time 0.26 s here and 0.25 s on line 2"},
           {pose + ",fast\n", "eval_time.csv:2: not a BOP results row"},
           {pose + ",0.25,x\n", "eval_time.csv:2: not a BOP results row"}}) {
    std::ofstream(est) << header << bad;
    try {
      run_eval(eval_options(ds, est, temp("eval_time_bad")));
      ADD_FAILURE() << "no error for " << bad;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(scratch("eval_time_bad")));
  }
  // A folder for the estimates: it opens and reads as empty, which scored 0.
  const std::string m = binpick::test::error_of([&] { run_eval(eval_options(ds, ds, temp("eval_time_bad"))); });
  EXPECT_NE(m.find(ds.string() + ": cannot read the estimates"), std::string::npos) << m;
  EXPECT_FALSE(fs::exists(scratch("eval_time_bad")));
  fs::remove_all(ds);
}

// Per object, as bop_toolkit's obj_recalls: on a pile of both rings with
// the true poses of the hex rings only, the hex ring scores 1 and the
// circular ring 0, their targets add up to all, and the AR over all is the
// hex ring's share of the targets.
TEST(Eval, PerObjectScoresAreEachObjectsOwn) {
  const fs::path cfg = temp("eval_two_cfg") / "two.yaml";
  fs::create_directories(cfg.parent_path());
  std::ofstream(cfg) << "name: two_rings\nseed: 3\nobjects:\n  - model: " << BINPICK_SOURCE_DIR
                     << "/assets/objects/hex_ring\n    count: 4\n  - model: " << BINPICK_SOURCE_DIR
                     << "/assets/objects/circular_ring\n    count: 3\nsensor: " << kKinectV2.string()
                     << "\nencode:\n  ir_threshold: 14000\n";
  DatasetOptions d;
  d.config = cfg, d.out = temp("eval_two_ds"), d.scenes = 1, d.frames_per_scene = 2;
  d.coco = d.darknet = false, d.progress = false;
  run_dataset(d);
  const fs::path est = temp("eval_two.csv");
  std::ofstream(est) << true_pose_rows(d.out, 0, [](int) { return "0.1"; }, 1);
  const EvalResult r = run_eval(eval_options(d.out, est, temp("eval_two_out")));
  ASSERT_EQ(r.per_object.size(), 2u);
  const metrics::ArScores &hex = r.per_object.at(1), &circular = r.per_object.at(2);
  EXPECT_GT(hex.targets, 0);
  EXPECT_GT(circular.targets, 0);
  EXPECT_EQ(hex.targets + circular.targets, r.ar.targets);
  EXPECT_EQ(hex.estimates, r.ar.estimates);
  EXPECT_EQ(circular.estimates, 0);
  EXPECT_NEAR(hex.ar, 1.0, 1e-9);
  EXPECT_EQ(circular.ar, 0);
  EXPECT_NEAR(r.ar.ar, double(hex.targets) / r.ar.targets, 1e-9);
  const auto j = nlohmann::json::parse(read_file(scratch("eval_two_out") / "scores.json"));
  EXPECT_EQ(j["per_object"]["2"]["targets"], circular.targets);
  EXPECT_EQ(j["per_object"]["2"]["ar"], 0.0);
  fs::remove_all(d.out);
}

// With a BOP targets file, binpick eval scores the images it lists, as
// bop_toolkit does: an image without estimates counts its targets as missed,
// an image it does not list is not scored, and inst_count = k makes the k
// most visible instances the targets. Scenes are found in their split.
TEST(Eval, TargetsFileScoresItsImagesAsBopToolkit) {
  const fs::path ds = eval_dataset("eval_targets_ds");
  // Image 0's true poses, the most visible ring's with the highest score.
  const auto gts = read_bop_frame(ds / "train_pbr/000000", 0).objects;
  size_t most = 0;
  int targets0 = 0, targets1 = 0;
  for (size_t g = 0; g < gts.size(); ++g) {
    targets0 += gts[g].visib_fract >= 0.1;
    if (gts[g].visib_fract > gts[most].visib_fract) most = g;
  }
  for (const auto& g : read_bop_frame(ds / "train_pbr/000000", 1).objects) targets1 += g.visib_fract >= 0.1;
  ASSERT_GT(targets0, 1);
  ASSERT_GT(targets1, 0);
  std::string csv = "scene_id,im_id,obj_id,score,R,t,time\n";
  for (size_t g = 0; g < gts.size(); ++g) {
    std::ostringstream row;
    row.precision(12);
    row << "0,0,1," << (g == most ? "0.9" : "0.5") << ",";
    for (int k = 0; k < 9; ++k) row << (k ? " " : "") << gts[g].R_cam_obj(k / 3, k % 3);
    row << ",";
    for (int k = 0; k < 3; ++k) row << (k ? " " : "") << gts[g].t_cam_obj_mm(k);
    csv += row.str() + ",0.1\n";
  }
  const fs::path est = temp("eval_targets_est.csv"), tg = temp("eval_targets.json");
  std::ofstream(est) << csv;
  const auto run = [&](const std::string& targets_json, const std::string& split, const std::string& out) {
    EvalOptions o = eval_options(ds, est, temp(out));
    o.split = split;
    if (!targets_json.empty()) {
      std::ofstream(tg) << targets_json;
      o.targets = tg;
    }
    return run_eval(o);
  };
  // No targets file: image 0 alone is scored, and every target is found.
  EXPECT_NEAR(run("", "", "eval_t0").ar.ar, 1.0, 1e-9);
  // Both images listed: image 1's targets are all missed.
  const std::string both = "[{\"scene_id\": 0, \"im_id\": 0, \"obj_id\": 1, \"inst_count\": " +
                           std::to_string(targets0) + "}, {\"scene_id\": 0, \"im_id\": 1, \"obj_id\": 1, " +
                           "\"inst_count\": " + std::to_string(targets1) + "}]";
  const EvalResult r = run(both, "train_pbr", "eval_t1");
  EXPECT_EQ(r.ar.targets, targets0 + targets1);
  EXPECT_NEAR(r.ar.ar, double(targets0) / (targets0 + targets1), 1e-9);
  // The dataset's own targets file (bop_toolkit's enumerate_test_targets.py:
  // each image's instances >= 10 % visible) is that list, and scores the same.
  const fs::path own = ds / "test_targets_bop19.json";
  EXPECT_EQ(nlohmann::json::parse(read_file(own)), nlohmann::json::parse(both));
  EvalOptions own_options = eval_options(ds, est, temp("eval_t1own"));
  own_options.targets = own;
  EXPECT_NEAR(run_eval(own_options).ar.ar, r.ar.ar, 1e-12);
  // inst_count 1: the most visible ring is the one target, and the best-scored
  // estimate (the only one counted) is its pose.
  const EvalResult one = run("[{\"scene_id\": 0, \"im_id\": 0, \"obj_id\": 1, \"inst_count\": 1}]", "", "eval_t2");
  EXPECT_EQ(one.ar.targets, 1);
  EXPECT_NEAR(one.ar.ar, 1.0, 1e-9);
  // Image 1 alone: image 0's estimates are not scored.
  const fs::path out3 = temp("eval_t3");
  const EvalResult only1 = run("[{\"scene_id\": 0, \"im_id\": 1, \"obj_id\": 1, \"inst_count\": 1}]", "", "eval_t3");
  EXPECT_EQ(only1.ar.ar, 0);
  EXPECT_EQ(nlohmann::json::parse(read_file(out3 / "scores.json"))["estimates_not_scored"], int(gts.size()));
  // Bad targets name the file; nothing is written.
  for (const std::string bad : {"{\"scene_id\": 0}", "[{\"scene_id\": 0, \"im_id\": 0}]", "not json",
                                "[{\"scene_id\": 0, \"im_id\": 0, \"obj_id\": 1, \"inst_count\": 2.5}]",
                                "[{\"scene_id\": 0, \"im_id\": 0, \"obj_id\": 1, \"inst_count\": 0}]",
                                "[{\"scene_id\": 0, \"im_id\": 0, \"obj_id\": 7, \"inst_count\": 1}]"}) {
    try {
      run(bad, "", "eval_t4");
      ADD_FAILURE() << "no error for " << bad;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("eval_targets.json"), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(scratch("eval_t4")));
  }
  // The same scene in a second split: the split must be named.
  fs::copy(ds / "train_pbr", ds / "test", fs::copy_options::recursive);
  try {
    run("", "", "eval_t5");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--split"), std::string::npos) << e.what();
  }
  EXPECT_NEAR(run("", "test", "eval_t6").ar.ar, 1.0, 1e-9);
  try {
    run("", "val", "eval_t7");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("split val"), std::string::npos) << e.what();
  }
  fs::remove_all(ds);
}

// A declared symmetry that does not map the mesh onto itself is scored as
// declared, as bop_toolkit does (BOP calls objects symmetric up to small
// features), with a warning naming the entry and how far it moves the mesh:
// a hex ring turned a quarter turn is 22.5 / cos 30 - 22.5 = 3.48 mm off at
// the corners, 6.7 % of its 52.2 mm diameter.
TEST(Eval, ASymmetryTheMeshLacksIsScoredAsDeclaredWithAWarning) {
  const fs::path ds = eval_dataset("eval_sym_ds");
  const fs::path info = ds / "models/models_info.json";
  // Every target's true pose turned a quarter turn about the ring's axis.
  std::string turned = "scene_id,im_id,obj_id,score,R,t,time\n";
  const Eigen::Matrix3d quarter = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  for (int im = 0; im < 2; ++im)
    for (const auto& g : read_bop_frame(ds / "train_pbr/000000", im).objects) {
      if (g.visib_fract < 0.1) continue;
      std::ostringstream row;
      row.precision(12);
      row << "0," << im << ",1,1.0,";
      const Eigen::Matrix3d R = g.R_cam_obj * quarter;
      for (int k = 0; k < 9; ++k) row << (k ? " " : "") << R(k / 3, k % 3);
      row << ",";
      for (int k = 0; k < 3; ++k) row << (k ? " " : "") << g.t_cam_obj_mm(k);
      turned += row.str() + ",0.1\n";
    }
  const fs::path est = temp("eval_sym_est.csv");
  std::ofstream(est) << turned;
  const fs::path out_true = temp("eval_sym_true");
  const EvalResult declared = run_eval(eval_options(ds, est, out_true));
  EXPECT_TRUE(declared.warnings.empty());  // the hex ring's own twelve
  EXPECT_FALSE(nlohmann::json::parse(read_file(out_true / "scores.json")).contains("warnings"));
  // A quarter turn is no symmetry of it: the nearest of its own turns is 30
  // deg away, which moves its corners 2 x 26.0 x sin 15 = 13.4 mm, 0.26 of
  // the diameter, so 5 of MSSD's 10 thresholds (0.05-0.5) pass.
  EXPECT_NEAR(declared.ar.ar_mssd, 0.5, 1e-9);

  nlohmann::json j = nlohmann::json::parse(read_file(info));
  j["1"]["symmetries_discrete"][0] = {0, -1, 0, 0, 1, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};  // a quarter turn about z
  std::ofstream(info) << j.dump();
  const fs::path out_wrong = temp("eval_sym_wrong");
  const EvalResult wrong = run_eval(eval_options(ds, est, out_wrong));
  ASSERT_EQ(wrong.warnings.size(), 1u);
  EXPECT_NE(wrong.warnings[0].find("models_info.json: symmetries_discrete entry 0 moves obj 1's mesh off itself by up "
                                   "to 3.48 mm (6.7 % of its diameter): scored as declared"),
            std::string::npos)
      << wrong.warnings[0];
  EXPECT_NEAR(wrong.ar.ar_mssd, 1.0, 1e-9);  // as declared: the turned poses are right
  const nlohmann::json scores = nlohmann::json::parse(read_file(out_wrong / "scores.json"));
  ASSERT_EQ(scores["warnings"].size(), 1u);
  EXPECT_EQ(scores["warnings"][0], wrong.warnings[0]);

  // A continuous symmetry about the axis: the hex ring has only six turns.
  j["1"]["symmetries_discrete"] = nlohmann::json::array();
  j["1"]["symmetries_continuous"] = {{{"axis", {0, 0, 1}}, {"offset", {0, 0, 0}}}};
  std::ofstream(info) << j.dump();
  const EvalResult round = run_eval(eval_options(ds, est, temp("eval_sym_round")));
  ASSERT_EQ(round.warnings.size(), 1u);
  EXPECT_NE(round.warnings[0].find("symmetries_continuous entry 0 moves obj 1's mesh off itself"), std::string::npos)
      << round.warnings[0];
  fs::remove_all(ds);
}

// A broken dataset file is a clear error naming the file and the entry, and
// eval writes nothing: an instance without its pose, an image whose
// instances are not a list, a scene_gt_info.json
// that lists fewer instances than scene_gt.json, and models_info.json
// without a diameter, with a key that is no obj_id, or with a symmetry that
// is not a 4x4 matrix.
TEST(Eval, BrokenDatasetFilesAreClearErrors) {
  const fs::path ds = eval_dataset("eval_broken_ds");
  const fs::path est = temp("eval_broken_est.csv");
  std::ofstream(est) << "scene_id,im_id,obj_id,score,R,t,time\n0,0,1,1.0,1 0 0 0 1 0 0 0 1,0 0 600,0.1\n";
  const fs::path sd = ds / "train_pbr/000000";
  const auto edit = [](const fs::path& file, const std::function<void(nlohmann::json&)>& change) {
    nlohmann::json j = nlohmann::json::parse(read_file(file));
    change(j);
    std::ofstream(file) << j.dump();
  };
  struct Case {
    fs::path file;
    std::function<void(nlohmann::json&)> change;
    std::string says;
  };
  const std::vector<Case> cases = {
      {sd / "scene_gt.json", [](nlohmann::json& j) { j["0"][1].erase("cam_t_m2c"); }, "image 0, instance 1"},
      {sd / "scene_gt.json", [](nlohmann::json& j) { j["0"] = {{"obj_id", 1}}; }, "not a list of instances"},
      // Scored as given until 2026-12-24, as a garbled estimate's was not.
      {sd / "scene_gt.json", [](nlohmann::json& j) { j["0"][1]["cam_R_m2c"] = {1, 1, 1, 1, 1, 1, 1, 1, 1}; },
       "image 0, instance 1: cam_R_m2c is not a rotation"},
      {sd / "scene_gt_info.json", [](nlohmann::json& j) { j["0"].erase(0); }, "entries for the"},
      {sd / "scene_gt_info.json", [](nlohmann::json& j) { j["0"][2].erase("visib_fract"); }, "image 0, instance 2"},
      {ds / "models/models_info.json", [](nlohmann::json& j) { j["1"].erase("diameter"); }, "object \"1\""},
      {ds / "models/models_info.json", [](nlohmann::json& j) { j["one"] = j["1"]; }, "object \"one\""},
      {ds / "models/models_info.json", [](nlohmann::json& j) { j["1"]["symmetries_discrete"][0].erase(15); },
       "16 numbers"},
      {ds / "models/models_info.json", [](nlohmann::json& j) { j["1"]["symmetries_discrete"][0][0] = 1.5; },
       "not a rotation"},
      {ds / "models/models_info.json",
       [](nlohmann::json& j) { j["1"]["symmetries_discrete"][0] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1}; },
       "not a rotation"},
      {ds / "models/models_info.json",
       [](nlohmann::json& j) {
         j["1"]["symmetries_continuous"] = {{{"axis", {0, 0, 0}}, {"offset", {0, 0, 0}}}};
       },
       "axis is zero"}};
  for (const Case& c : cases) {
    const std::string kept = read_file(c.file);
    edit(c.file, c.change);
    try {
      run_eval(eval_options(ds, est, temp("eval_broken_out")));
      ADD_FAILURE() << "no error for " << c.file << " (" << c.says << ")";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(c.file.filename().string()), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(c.says), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(scratch("eval_broken_out")));
    std::ofstream(c.file) << kept;
  }
  // The files put back, the same estimate scores again.
  EXPECT_NO_THROW(run_eval(eval_options(ds, est, temp("eval_broken_out"))));
  fs::remove_all(ds);
}
