// Experiment configs: defaults, strictness, and messages that name the file,
// line and key path.
#include <gtest/gtest.h>

#include "bench/config/experiment.hpp"
#include "bench/experiments/run_job.hpp"
#include "pipeline/types/error.hpp"

using namespace binpick;

namespace {

std::string error_of(const std::string& yaml) {
  try {
    parse_experiment(yaml, "/cfg/exp.yaml");
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

const char* kMinimal = "objects:\n  - model: ../objects/hex_ring\n    count: 3\n";

}  // namespace

TEST(Experiment, MinimalConfigGetsDefaults) {
  const ExperimentSpec s = parse_experiment(kMinimal, "/cfg/exp.yaml");
  EXPECT_EQ(s.name, "exp");
  EXPECT_EQ(s.seed, 1u);
  EXPECT_DOUBLE_EQ(s.bin.inner_x_mm, physics::BinSpec{}.inner_x_mm);
  EXPECT_DOUBLE_EQ(s.physics.substep_hz, physics::PhysicsParams{}.substep_hz);
  ASSERT_EQ(s.objects.size(), 1u);
  EXPECT_EQ(s.objects[0].model_dir, std::filesystem::path("/objects/hex_ring"));  // relative to the config
  EXPECT_EQ(s.objects[0].count, 3);
}

TEST(Experiment, PaperConfigsLoad) {
  const auto hex = load_experiment(std::filesystem::path(BINPICK_SOURCE_DIR) / "assets/experiments/paper_hex.yaml");
  EXPECT_EQ(hex.objects.at(0).count, 30);
  const auto circ =
      load_experiment(std::filesystem::path(BINPICK_SOURCE_DIR) / "assets/experiments/paper_circular.yaml");
  EXPECT_EQ(circ.objects.at(0).count, 20);
  // The relook (VerifyParams::relook) gains on round rings and loses on hex ones.
  EXPECT_FALSE(hex.pipeline.relook);
  EXPECT_TRUE(circ.pipeline.relook);
}

TEST(Experiment, UnknownKeyNamesFileLineAndPath) {
  const std::string e = error_of(std::string(kMinimal) + "bin:\n  wal_height_mm: 80\n");
  EXPECT_NE(e.find("/cfg/exp.yaml:5:3: bin.wal_height_mm: unknown key"), std::string::npos) << e;
  EXPECT_NE(e.find("wall_height_mm"), std::string::npos) << e;  // lists the known keys
  const std::string top = error_of(std::string(kMinimal) + "sede: 3\n");
  EXPECT_NE(top.find("exp.yaml:4:1: sede: unknown key"), std::string::npos) << top;
  const std::string item = error_of("objects:\n  - model: x\n    count: 1\n    cout: 3\n");
  EXPECT_NE(item.find("objects[0].cout: unknown key"), std::string::npos) << item;
}

TEST(Experiment, WrongTypeAndRangeNameTheKey) {
  EXPECT_NE(error_of(std::string(kMinimal) + "bin:\n  wall_height_mm: tall\n")
                .find("exp.yaml:5:19: bin.wall_height_mm: expected a number, got 'tall'"),
            std::string::npos);
  EXPECT_NE(error_of(std::string(kMinimal) + "bin:\n  wall_height_mm: -5\n")
                .find("bin.wall_height_mm: must be > 0 and <= 10000, got -5"),
            std::string::npos);
  EXPECT_NE(error_of(std::string(kMinimal) + "physics:\n  substep_hz: 30\n").find("physics.substep_hz: must be >= 60"),
            std::string::npos);
  EXPECT_NE(error_of(std::string(kMinimal) + "bin:\n  inner_size_mm: [260]\n").find("bin.inner_size_mm: expected a list of 2"),
            std::string::npos);
  EXPECT_NE(error_of("objects:\n  - model: x\n    count: -1\n").find("objects[0].count: must be >= 0"),
            std::string::npos);
  EXPECT_NE(error_of("objects: 3\n").find("objects: expected a list"), std::string::npos);
  EXPECT_NE(error_of("bin: [1, 2\n").find("YAML syntax error"), std::string::npos);
  const std::string relook = error_of(std::string(kMinimal) + "pipeline:\n  relook: maybe\n");
  EXPECT_NE(relook.find("exp.yaml:5:11: pipeline.relook"), std::string::npos) << relook;
  EXPECT_NE(error_of(std::string(kMinimal) + "pipeline:\n  plane_delta_mm: 0\n").find("pipeline.plane_delta_mm: must be"),
            std::string::npos);
  EXPECT_NE(error_of(std::string(kMinimal) + "pipeline:\n  plane_delta_height_frac: 2\n")
                .find("pipeline.plane_delta_height_frac: must be"),
            std::string::npos);
  EXPECT_NE(error_of(std::string(kMinimal) + "pipeline:\n  pose_face_down: 2\n").find("exp.yaml:5:19: pipeline.pose_face_down"),
            std::string::npos);
  const std::string shift = error_of(std::string(kMinimal) + "pipeline:\n  coarse_shift_mm: -1\n");
  EXPECT_NE(shift.find("exp.yaml:5:20: pipeline.coarse_shift_mm: must be"), std::string::npos) << shift;
  EXPECT_EQ(parse_experiment(std::string(kMinimal) + "pipeline:\n  coarse_shift_mm: 0\n", "/cfg/exp.yaml").pipeline.coarse_shift_mm,
            0.0);
  const std::string yolo = error_of(std::string(kMinimal) + "bench:\n  detector: 'yolo:'\n");
  EXPECT_NE(yolo.find("exp.yaml:5:13: bench.detector: 'yolo:' names no model folder"), std::string::npos) << yolo;
  EXPECT_NE(error_of(std::string(kMinimal) + "bench:\n  detector: yolov8\n").find("unknown detector 'yolov8'"),
            std::string::npos);
}

// Sizes and simulated times far past any bin's are refused: a spawn gap of
// 1e300 mm aborted inside Embree, and a wave interval of 1e9 s simulated for
// ever.
TEST(Experiment, AbsurdSizesAndTimesAreRefused) {
  const std::pair<const char*, const char*> cases[] = {
      {"physics:\n  spawn_gap_mm: 1e300\n", "physics.spawn_gap_mm: must be >= 0 and <= 1000"},
      {"physics:\n  wave_interval_s: 1e9\n", "physics.wave_interval_s: must be > 0 and <= 60"},
      {"physics:\n  max_settle_s: 1e300\n", "physics.max_settle_s: must be > 0 and <= 3600"},
      {"physics:\n  rest_hold_s: 100\n", "physics.rest_hold_s: must be > 0 and <= 60"},
      {"bin:\n  floor_thickness_mm: 1e300\n", "bin.floor_thickness_mm: must be > 0 and <= 10000"},
      {"bin:\n  inner_size_mm: [1e9, 200]\n", "bin.inner_size_mm: value 1e+09 is out of range (must be > 0 and <= 10000)"},
  };
  for (const auto& [yaml, expected] : cases) {
    const std::string e = error_of(std::string(kMinimal) + yaml);
    EXPECT_NE(e.find(expected), std::string::npos) << e;
  }
}

// Eq. 5's delta from the config reaches the pipeline's plane stage (3 mm
// when the config is silent: what every committed result ran with).
TEST(Experiment, PlaneDeltaReachesThePipeline) {
  const ExperimentSpec silent = parse_experiment(kMinimal, "/cfg/exp.yaml");
  EXPECT_EQ(pipeline_params_for(silent, {}).plane.delta_mm, PlaneFitParams{}.delta_mm);
  EXPECT_EQ(pipeline_params_for(silent, {}).delta_height_frac, 0);
  const ExperimentSpec set = parse_experiment(
      std::string(kMinimal) + "pipeline:\n  plane_delta_mm: 1.5\n  plane_delta_height_frac: 0.3\n", "/cfg/exp.yaml");
  EXPECT_EQ(pipeline_params_for(set, {}).plane.delta_mm, 1.5);
  EXPECT_EQ(pipeline_params_for(set, {}).delta_height_frac, 0.3);
  const std::string j = experiment_to_json(set);
  EXPECT_NE(j.find("\"plane_delta_mm\":1.5"), std::string::npos) << j;
}

// YAML that yaml-cpp reads without a word, keeping one part of it: a key
// twice (the first won), a second document (dropped) and a merge key.
TEST(Experiment, DuplicateKeysSecondDocumentsAndMergeKeysAreRefused) {
  EXPECT_NE(error_of(std::string(kMinimal) + "seed: 5\nseed: 6\n")
                .find("exp.yaml:5:1: key 'seed' appears a second time in this map (first at line 4)"),
            std::string::npos);
  const std::string nested = error_of(std::string(kMinimal) + "bin:\n  wall_height_mm: 80\n  wall_height_mm: 90\n");
  EXPECT_NE(nested.find("exp.yaml:6:3: key 'wall_height_mm' appears a second time"), std::string::npos) << nested;
  const std::string item = error_of("objects:\n  - model: x\n    count: 1\n    count: 2\n");
  EXPECT_NE(item.find("exp.yaml:4:5: key 'count' appears a second time"), std::string::npos) << item;
  const std::string doc = error_of(std::string(kMinimal) + "---\nseed: 4\n");
  EXPECT_NE(doc.find("exp.yaml:5:1: a second YAML document"), std::string::npos) << doc;
  const std::string merge = error_of("base: &b\n  count: 3\nobjects:\n  - model: x\n    <<: *b\n");
  EXPECT_NE(merge.find("exp.yaml:5:5: YAML merge keys (<<) are not supported"), std::string::npos) << merge;
  // A document marker alone before or after the one document is fine.
  EXPECT_EQ(parse_experiment("---\n" + std::string(kMinimal) + "seed: 4\n...\n", "/cfg/exp.yaml").seed, 4u);
  EXPECT_EQ(parse_experiment(std::string(kMinimal) + "---\n", "/cfg/exp.yaml").seed, 1u);
}

// Whole numbers are decimal whatever their leading zeros: yaml-cpp alone
// read `seed: 010` as octal 8 and could not read `count: 08`.
TEST(Experiment, PaddedWholeNumbersAreDecimal) {
  const ExperimentSpec s =
      parse_experiment("seed: 010\nobjects:\n  - model: x\n    count: 08\n", "/cfg/exp.yaml");
  EXPECT_EQ(s.seed, 10u);
  EXPECT_EQ(s.objects.at(0).count, 8);
  EXPECT_EQ(parse_experiment(std::string(kMinimal) + "seed: 0x10\n", "/cfg/exp.yaml").seed, 16u);
  EXPECT_EQ(parse_experiment(std::string(kMinimal) + "seed: 00\n", "/cfg/exp.yaml").seed, 0u);
  EXPECT_NE(error_of(std::string(kMinimal) + "seed: 0a\n").find("seed: expected an integer, got '0a'"),
            std::string::npos);
  EXPECT_NE(error_of("objects:\n  - model: x\n    count: -05\n").find("objects[0].count: must be >= 0 and <= 10000, got -5"),
            std::string::npos);
}

TEST(Experiment, ZeroObjectsIsAnError) {
  EXPECT_NE(error_of("objects:\n  - model: x\n    count: 0\n").find("zero objects"), std::string::npos);
  EXPECT_NE(error_of("objects: []\n").find("zero objects"), std::string::npos);
  EXPECT_NE(error_of("seed: 3\n").find("objects: required list is missing"), std::string::npos);
}

TEST(Experiment, ResolvedConfigHasEveryDefault) {
  const std::string j = experiment_to_json(parse_experiment(kMinimal, "/cfg/exp.yaml"));
  for (const char* key : {"\"wall_height_mm\"", "\"substep_hz\"", "\"rest_hold_s\"", "\"count\":3", "\"relook\":false",
                          "\"pose_face_down\":true", "\"coarse_shift_mm\":4.0"})
    EXPECT_NE(j.find(key), std::string::npos) << key;
}
