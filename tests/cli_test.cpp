// The `binpick` command end to end: byte-identical output for one seed, and
// bad input gives a clear error, a non-zero exit and no output files.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <algorithm>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "bench/train/darknet_cfg.hpp"
#include "pipeline/types/atomic_file.hpp"
#include "tests/scratch_dir.hpp"

namespace fs = std::filesystem;

namespace {

struct CmdResult {
  int exit_code;
  std::string output;  // stdout + stderr
};

// A shell command line, run in the source folder; scripts find this build's
// binary through BINPICK.
CmdResult run_shell(const std::string& line) {
  // One log per call and process: ctest runs tests in parallel.
  static int calls = 0;
  const fs::path log = fs::temp_directory_path() /
                       ("binpick_cli_test_" + std::to_string(::getpid()) + "_" + std::to_string(calls++) + ".log");
  const std::string cmd = std::string("cd ") + BINPICK_SOURCE_DIR + " && BINPICK=" + BINPICK_EXE + " " + line +
                          " > " + log.string() + " 2>&1";
  const int status = std::system(cmd.c_str());
  CmdResult r{WIFEXITED(status) ? WEXITSTATUS(status) : -1, binpick::read_file(log)};
  fs::remove(log);
  return r;
}

CmdResult run(const std::string& args) { return run_shell(std::string(BINPICK_EXE) + " " + args); }

fs::path fresh(const std::string& name) {
  const fs::path d = binpick::test::scratch_root("cli_test") / name;
  fs::remove_all(d);
  return d;
}

void write(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p) << text;
}

// The folder does not exist, or exists and is empty.
bool nothing_written(const fs::path& d) { return !fs::exists(d) || fs::is_empty(d); }

const std::string kSmallHex =
    std::string("objects:\n  - model: ") + BINPICK_SOURCE_DIR + "/assets/objects/hex_ring\n    count: 8\n";

}  // namespace

TEST(Cli, SceneIsByteIdenticalForOneSeedAndDiffersForAnother) {
  const fs::path cfg = fresh("det") / "small.yaml";
  write(cfg, kSmallHex);
  const fs::path a = fresh("det_a"), b = fresh("det_b"), c = fresh("det_c");
  ASSERT_EQ(run("scene --config " + cfg.string() + " --seed 11 --out " + a.string()).exit_code, 0);
  ASSERT_EQ(run("scene --config " + cfg.string() + " --seed 11 --out " + b.string()).exit_code, 0);
  ASSERT_EQ(run("scene --config " + cfg.string() + " --seed 12 --out " + c.string()).exit_code, 0);
  const std::string ja = binpick::read_file(a / "scene.json");
  EXPECT_EQ(ja, binpick::read_file(b / "scene.json"));
  EXPECT_EQ(binpick::read_file(a / "topview.png"), binpick::read_file(b / "topview.png"));
  EXPECT_NE(ja, binpick::read_file(c / "scene.json"));
  EXPECT_NE(ja.find("\"seed\": 11"), std::string::npos);
  // A padded seed is read in decimal (CLI11 alone took 011 for octal 9).
  const fs::path padded = fresh("det_padded");
  ASSERT_EQ(run("scene --config " + cfg.string() + " --seed 011 --out " + padded.string()).exit_code, 0);
  EXPECT_EQ(ja, binpick::read_file(padded / "scene.json"));
  EXPECT_NE(ja.find("\"T_world_obj\""), std::string::npos);
  EXPECT_NE(ja.find("\"config\""), std::string::npos);
  // No temporary files are left behind.
  for (const auto& e : fs::directory_iterator(a)) EXPECT_EQ(e.path().extension() != ".tmp", true) << e.path();
}

// --sensor renders the same pile under another sensor profile: the
// default profile's file changes no byte, the filtered one the depth.
TEST(Cli, RenderUnderAnotherSensorProfile) {
  const fs::path cfg = fresh("sensor") / "small.yaml";
  write(cfg, kSmallHex);
  const fs::path own = fresh("sensor_own"), again = fresh("sensor_again"), other = fresh("sensor_other");
  const std::string profiles = std::string(BINPICK_SOURCE_DIR) + "/assets/sensors/";
  ASSERT_EQ(run("render --config " + cfg.string() + " --out " + own.string()).exit_code, 0);
  ASSERT_EQ(run("render --config " + cfg.string() + " --sensor " + profiles + "kinect_v2.yaml --out " + again.string()).exit_code, 0);
  ASSERT_EQ(run("render --config " + cfg.string() + " --sensor " + profiles + "kinect_v2_bilateral.yaml --out " +
                other.string()).exit_code, 0);
  EXPECT_EQ(binpick::read_file(own / "depth.png"), binpick::read_file(again / "depth.png"));
  EXPECT_NE(binpick::read_file(own / "depth.png"), binpick::read_file(other / "depth.png"));
  EXPECT_EQ(binpick::read_file(own / "gt.json"), binpick::read_file(other / "gt.json"));  // the same pile
}

TEST(Cli, ModelRingWritesMeshAndYaml) {
  const fs::path d = fresh("ring") / "my_ring";
  const CmdResult r = run("model ring --outer-mm 40 --inner-mm 20 --height-mm 4 --sides 8 --out " + d.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(fs::exists(d / "my_ring.ply"));
  const std::string y = binpick::read_file(d / "object.yaml");
  EXPECT_NE(y.find("class_name: my_ring"), std::string::npos);
  EXPECT_NE(y.find("binpick model ring --outer-mm 40"), std::string::npos);  // the command, beside the model
}

struct BadCase {
  const char* name;
  std::string args;          // {OUT} is replaced by the output folder
  std::string config;        // written to {CFG} when not empty
  std::string expected;      // part of the error message
};
void PrintTo(const BadCase& c, std::ostream* os) { *os << c.name; }
class CliBadInput : public ::testing::TestWithParam<BadCase> {};

// An experiment config with two of the shipped hex rings and nothing else.
std::string two_hex_rings() {
  return "objects:\n  - model: " + std::string(BINPICK_SOURCE_DIR) + "/assets/objects/hex_ring\n    count: 2\n";
}

TEST_P(CliBadInput, ClearErrorNonZeroExitNoOutput) {
  BadCase c = GetParam();
  const fs::path base = fresh(std::string("bad_") + c.name);
  const fs::path out = base / "out" / "deeper";
  const fs::path cfg = base / "cfg" / "exp.yaml";
  if (!c.config.empty()) write(cfg, c.config);
  auto replace = [](std::string& s, const std::string& k, const std::string& v) {
    for (size_t p; (p = s.find(k)) != std::string::npos;) s.replace(p, k.size(), v);
  };
  replace(c.args, "{OUT}", out.string());
  replace(c.args, "{CFG}", cfg.string());
  replace(c.args, "{BASE}", base.string());
  const CmdResult r = run(c.args);
  EXPECT_NE(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find(c.expected), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("internal error"), std::string::npos) << r.output;
  EXPECT_TRUE(nothing_written(base / "out")) << "output left behind for " << c.name;
}

INSTANTIATE_TEST_SUITE_P(
    Cases, CliBadInput,
    ::testing::Values(
        BadCase{"NegativeSize", "model ring --outer-mm -45 --inner-mm 30 --height-mm 5 --out {OUT}", "",
                "--outer-mm must be a positive size"},
        BadCase{"AlbedoOutOfRange",
                "model ring --outer-mm 45 --inner-mm 30 --height-mm 5 --ir-albedo 1.5 --out {OUT}", "",
                "--ir-albedo must be >= 0 and <= 1"},
        BadCase{"InnerNotSmaller", "model ring --outer-mm 30 --inner-mm 30 --height-mm 5 --out {OUT}", "",
                "must be smaller than --outer-mm"},
        BadCase{"UnknownYamlKey", "scene --config {CFG} --out {OUT}",
                "objects:\n  - model: " + std::string(BINPICK_SOURCE_DIR) + "/assets/objects/hex_ring\n    count: 2\nbin:\n  colour: red\n",
                "exp.yaml:5:3: bin.colour: unknown key"},
        BadCase{"ZeroObjects", "scene --config {CFG} --out {OUT}",
                "objects:\n  - model: " + std::string(BINPICK_SOURCE_DIR) + "/assets/objects/hex_ring\n    count: 0\n",
                "zero objects"},
        BadCase{"MissingMesh", "scene --config {CFG} --out {OUT}",
                "objects:\n  - model: ../obj\n    count: 2\n", "object model not found"},
        BadCase{"MissingConfig", "scene --config {BASE}/nope.yaml --out {OUT}", "", "config file not found"},
        BadCase{"ConfigIsAFolder", "scene --config {BASE}/cfg --out {OUT}", two_hex_rings(),
                "is a folder, not a config file"},
        BadCase{"RenderCameraAway", "render --config {CFG} --out {OUT}",
                "objects:\n  - model: " + std::string(BINPICK_SOURCE_DIR) +
                    "/assets/objects/hex_ring\n    count: 2\ncamera:\n  position_mm: [0, 0, 800]\n  look_at_mm: [0, 0, 2000]\n",
                "the camera looks away from the bin"},
        BadCase{"DatasetCameraAway", "dataset --config {CFG} --scenes 1 --out {OUT}",
                "objects:\n  - model: " + std::string(BINPICK_SOURCE_DIR) +
                    "/assets/objects/hex_ring\n    count: 2\ncamera:\n  position_mm: [900, 0, 300]\n  look_at_mm: [2000, 0, 300]\n",
                "the camera looks away from the bin"},
        BadCase{"RunUnknownSource", "run --source camera:0 --out {OUT}", "", "unknown source"},
        BadCase{"RunFileNeedsConfig", "run --source file:{BASE} --out {OUT}", "", "needs the experiment config"},
        BadCase{"RunKinectNeedsConfig", "run --source kinect --out {OUT}", "", "needs the experiment config"},
        // No Kinect v2 here: built without libfreenect2, or with it and no device.
        BadCase{"RunKinectWithoutDevice", "run --source kinect --config {CFG} --out {OUT}", two_hex_rings(),
                "Kinect v2: "},
        BadCase{"CaptureWithoutDevice", "capture --frames 3 --out {OUT}", "", "Kinect v2: "},
        BadCase{"RunFuseOnSim", "run --source sim:{CFG} --fuse 3 --out {OUT}", two_hex_rings(),
                "is for recorded and live frames"},
        BadCase{"RunFuseZero", "run --source kinect --config {CFG} --fuse 0 --out {OUT}", two_hex_rings(),
                "--fuse 0: must be >= 1"},
        BadCase{"RunAverageOnSim", "run --source sim:{CFG} --average 3 --out {OUT}", two_hex_rings(),
                "--average: is for recorded and live frames"},
        BadCase{"RunAverageTooMany", "run --source kinect --config {CFG} --average 101 --out {OUT}", two_hex_rings(),
                "--average 101: must be 1-100"},
        BadCase{"CaptureZeroFrames", "capture --frames 0 --out {OUT}", "", "--frames 0: must be >= 1"},
        BadCase{"RenderSensorMissing", "render --config {CFG} --sensor {BASE}/nope.yaml --out {OUT}", two_hex_rings(),
                "--sensor: sensor profile "},  // and "nope.yaml not found", with the profiles to pass
        BadCase{"ConfigSensorMissing", "render --config {CFG} --out {OUT}", two_hex_rings() + "sensor: nope.yaml\n",
                "exp.yaml:4:9: sensor: sensor profile "},
        BadCase{"NoiseSensorOnARecording", "noise --source file:{BASE} --sensor {BASE}/nope.yaml --out {OUT}", "",
                "--sensor: is for --source sim:CFG"},
        BadCase{"RunOracleNeedsGroundTruth", "run --source file:{BASE} --config {CFG} --detector oracle --out {OUT}",
                two_hex_rings(),
                "needs ground truth"},
        BadCase{"RunMissingDetector", "run --source sim:{CFG} --detector yolo:{BASE}/nodet --out {OUT}",
                two_hex_rings(),
                "detector folder not found"},
        BadCase{"RunNegativeOverlays", "run --source sim:{CFG} --detector oracle --overlays -1 --out {OUT}",
                two_hex_rings(),
                "--overlays -1: must be >= 0"},
        BadCase{"BenchNegativeTests", "bench --config {CFG} --tests -2 --out {OUT}",
                two_hex_rings(),
                "--tests -2: must be >= 1"},
        BadCase{"BenchNoConfig", "bench --out {OUT}", "", "--config: missing"},
        BadCase{"BenchGateNotAPercentage", "bench --config {CFG} --min-recall 150 --out {OUT}", two_hex_rings(),
                "--min-recall 150: must be a percentage from 0 to 100"},
        BadCase{"BenchGateOnASweep", "bench --config {CFG} --sweep all --min-precision 95 --out {OUT}", two_hex_rings(),
                "--min-precision: gates a plain run, not a sweep"},
        BadCase{"BenchGateNotAnAr", "bench --config {CFG} --min-ar 2 --out {OUT}", two_hex_rings(),
                "--min-ar 2: must be from 0 to 1 (BOP's AR)"},
        BadCase{"EvalGateNotAnAr", "eval --dataset {BASE} --estimates {CFG} --min-ar 2 --out {OUT}", two_hex_rings(),
                "--min-ar 2: must be from 0 to 1"},
        // An empty value (an unset shell variable) was an internal error in
        // dataset, render and train.
        BadCase{"DatasetEmptyOut", "dataset --config {CFG} --scenes 1 --out ''", two_hex_rings(), "--out: is empty"},
        BadCase{"RenderEmptyOut", "render --config {CFG} --out \"\"", two_hex_rings(), "--out: is empty"},
        // CLI::Range lets nan through: eval-detector printed "AP@nan".
        BadCase{"DetectorIouNan", "eval-detector --model {BASE}/m --dataset {BASE}/d --iou nan", "",
                "--iou nan: is not a finite number"},
        // 0x0 was read as auto, 192x160abc as 192x160.
        BadCase{"TrainInputZero", "train --dataset {BASE}/d --out {OUT} --input 0x0", "",
                "--input 0x0: not WxH with W and H from 32 to 4096"},
        BadCase{"BenchNoiseScaleInfinite", "bench --config {CFG} --noise-scale inf --out {OUT}", two_hex_rings(),
                "--noise-scale inf: is not a finite number"},
        BadCase{"BenchNoiseScaleHuge", "bench --config {CFG} --noise-scale 1e6 --out {OUT}", two_hex_rings(),
                "--noise-scale: must be >= 0 and <= 20, got 1e+06"},
        BadCase{"BenchShardOutOfRange", "bench --config {CFG} --shard 2/2 --out {OUT}", two_hex_rings(),
                "--shard 2/2: expected i/N"},
        BadCase{"BenchMergeTakesOnlyOut", "bench --merge {BASE}/cfg --config {CFG} --out {OUT}", two_hex_rings(),
                "--config: is taken from the shards"},
        BadCase{"BenchMergeNeedsShards", "bench --merge {BASE}/cfg --out {OUT}", two_hex_rings(),
                "shard.json: no shard file"},
        BadCase{"RunNoRecordedScene", "run --source file:{BASE}/cfg --config {CFG} --out {OUT}",
                two_hex_rings(),
                "no BOP scene here"},
        BadCase{"RunScenesOfALiveSource", "run --source kinect --config {CFG} --scenes 2 --out {OUT}", two_hex_rings(),
                "--scenes 2: a live source is one scene"},
        BadCase{"RunKinectPipelineOnSim", "run --source sim:{CFG} --kinect-pipeline cpu --out {OUT}", two_hex_rings(),
                "--kinect-pipeline: is for --source kinect"},
        BadCase{"SceneSeedNegative", "scene --config {CFG} --seed -1 --out {OUT}", two_hex_rings(),
                "--seed -1: is not a whole number from 0 to 18446744073709551615"},
        BadCase{"BenchSeedPastInt64", "bench --config {CFG} --seed 99999999999999999999 --out {OUT}", two_hex_rings(),
                "--seed 99999999999999999999: is not a whole number from -9223372036854775808"},
        BadCase{"RunSourceNamesNoFolder", "run --source file: --config {CFG} --out {OUT}", two_hex_rings(),
                "--source file:: names no folder"},
        BadCase{"BenchJobsNegative", "bench --config {CFG} --detector oracle --jobs -1 --out {OUT}", two_hex_rings(),
                "--jobs -1: must be >= 0. Use 0 for one per core"},
        BadCase{"DatasetJobsNegative", "dataset --config {CFG} --scenes 1 --jobs -1 --out {OUT}", two_hex_rings(),
                "--jobs -1: must be >= 0. Use 0 for one per core"},
        BadCase{"BenchRandomizedCameraLosesTheBin", "bench --config {CFG} --detector oracle --tests 3 --out {OUT}",
                two_hex_rings() + "randomize:\n  camera_offset_mm: [600, 600, 0]\n",
                "no longer sees the bin"},
        BadCase{"NoiseFitRandomizedConfig", "noise --source sim:{CFG} --frames 2 --edge-roi 1,1,9,9 --fit {CFG} --out {OUT}",
                two_hex_rings() + "randomize:\n  noise_scale: [1, 2]\n", "has a randomize: section"},
        BadCase{"NoiseFitWithoutAnEdge", "noise --source sim:{CFG} --frames 2 --fit {CFG} --out {OUT}", two_hex_rings(),
                "fits the edge jitter to a straight edge's spread. Give --edge-roi"},
        BadCase{"NoiseSourceNamesNoConfig", "noise --source sim: --out {OUT}", "", "--source sim:: names no config"},
        BadCase{"RunYoloNamesNoModel", "run --source sim:{CFG} --detector yolo: --out {OUT}", two_hex_rings(),
                "--detector yolo:: names no model folder"},
        BadCase{"TrainMissingDataset", "train --dataset {BASE}/nope --out {OUT}", "", "dataset folder not found"},
        BadCase{"TrainBadInput", "train --dataset {BASE} --out {OUT} --input 224", "", "not WxH"},
        BadCase{"EvalDetectorChoosesNmsByAp50Only",
                "eval-detector --model {BASE}/model --dataset {BASE}/ds --choose-nms --iou 0.75", "",
                "chooses by AP@0.5"},
        BadCase{"EvalDetectorNmsOrChooseNms",
                "eval-detector --model {BASE}/model --dataset {BASE}/ds --choose-nms --nms 0.5", "", "excludes"},
        BadCase{"EvalDetectorThresholdIsAScore",
                "eval-detector --model {BASE}/model --dataset {BASE}/ds --threshold 1.5", "", "--threshold"},
        BadCase{"DatasetBadFormat", "dataset --config {CFG} --scenes 1 --format bop,jpeg --out {OUT}",
                two_hex_rings(),
                "unknown format 'jpeg'"}),
    [](const auto& info) { return std::string(info.param.name); });

TEST(Cli, GarbageMeshNamesTheMesh) {
  const fs::path base = fresh("garbage");
  write(base / "obj/object.yaml", "class_name: junk\nmesh: junk.stl\n");
  write(base / "obj/junk.stl", "solid junk\n this is not an stl file\n");
  write(base / "exp.yaml", "objects:\n  - model: obj\n    count: 2\n");
  const CmdResult r = run("scene --config " + (base / "exp.yaml").string() + " --out " + (base / "out").string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("junk.stl"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(base / "out"));
}

TEST(Cli, UsageErrorsAreNonZero) {
  EXPECT_NE(run("scene --out /tmp/x").exit_code, 0);  // --config missing
  EXPECT_NE(run("frobnicate").exit_code, 0);
}

TEST(Cli, VersionNeedsNoSubcommand) {
  const CmdResult r = run("--version");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output, std::string("binpick ") + BINPICK_VERSION + "\n");  // CMakeLists.txt project(VERSION)
}

TEST(Cli, UnknownSensorKeyNamesTheSensorFile) {
  const fs::path base = fresh("sensor_key");
  write(base / "sensor.yaml", "axial_noise:\n  enabled: true\n  sigma: 3\n");
  write(base / "exp.yaml", std::string("objects:\n  - model: ") + BINPICK_SOURCE_DIR +
                               "/assets/objects/hex_ring\n    count: 2\nsensor: sensor.yaml\n");
  const CmdResult r = run("render --config " + (base / "exp.yaml").string() + " --out " + (base / "out").string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("sensor.yaml:3:3: axial_noise.sigma: unknown key"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(base / "out"));
}

// A path that cannot be read (no permission, a link loop: the one a test
// run as root can make) is the user's to fix: a clear error naming it,
// never an "internal error".
TEST(Cli, APathThatCannotBeReadIsAClearError) {
  const fs::path base = fresh("unreadable");
  write(base / "exp.yaml", std::string("objects:\n  - model: ") + BINPICK_SOURCE_DIR +
                               "/assets/objects/hex_ring\n    count: 2\n");
  ASSERT_EQ(run("dataset --no-progress --config " + (base / "exp.yaml").string() +
                " --scenes 1 --frames-per-scene 1 --format bop --out " + (base / "ds").string())
                .exit_code,
            0);
  write(base / "est.csv", "scene_id,im_id,obj_id,score,R,t,time\n0,0,1,1,1 0 0 0 1 0 0 0 1,0 0 600,0.1\n");
  const fs::path gt = base / "ds/train_pbr/000000/scene_gt.json";
  fs::remove(gt);
  fs::create_symlink(base / "loop", base / "loop");
  fs::create_symlink(base / "loop", gt);
  const CmdResult r = run("eval --dataset " + (base / "ds").string() + " --estimates " + (base / "est.csv").string() +
                          " --out " + (base / "ev").string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("binpick: error: " + gt.string() + ": Too many levels of symbolic links"), std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(base / "ev"));
  // An object model behind a loop says so, rather than "not found".
  fs::create_directories(base / "obj");
  fs::create_symlink(base / "loop", base / "obj/object.yaml");
  write(base / "exp2.yaml", "objects:\n  - model: obj\n    count: 2\n");
  const CmdResult m = run("scene --config " + (base / "exp2.yaml").string() + " --out " + (base / "s").string());
  EXPECT_EQ(m.exit_code, 1) << m.output;
  EXPECT_NE(m.output.find("cannot read the object model: Too many levels of symbolic links"), std::string::npos)
      << m.output;
}

TEST(Cli, UnwritableOutputFolderIsAClearError) {
  const fs::path base = fresh("unwritable");
  write(base / "exp.yaml", std::string("objects:\n  - model: ") + BINPICK_SOURCE_DIR +
                               "/assets/objects/hex_ring\n    count: 2\n");
  write(base / "a_file", "x");  // a folder cannot be made inside a file, even as root
  for (const std::string cmd : {"render", "dataset --scenes 1", "scene"}) {
    const CmdResult r = run(cmd + " --config " + (base / "exp.yaml").string() + " --out " + (base / "a_file/out").string());
    EXPECT_NE(r.exit_code, 0) << cmd;
    EXPECT_NE(r.output.find("a_file"), std::string::npos) << r.output;
    EXPECT_EQ(r.output.find("internal error"), std::string::npos) << r.output;
  }
}

// scene, render and model ring write a few fixed files and may write again
// into a folder they wrote; a folder with anything else in it (a mistyped
// --out: a home folder, "/") is refused, and nothing is written into it.
TEST(Cli, FixedFileCommandsWriteOnlyIntoTheirOwnFolders) {
  const fs::path base = fresh("own_folders");
  write(base / "exp.yaml", std::string("objects:\n  - model: ") + BINPICK_SOURCE_DIR +
                               "/assets/objects/hex_ring\n    count: 2\n");
  const std::string cfg = " --config " + (base / "exp.yaml").string();
  const std::string ring = "model ring --outer-mm 45 --inner-mm 30 --height-mm 5 --sides 6 --name r";
  for (const std::string& cmd : {"scene" + cfg, "render" + cfg, ring}) {
    const fs::path own = base / "own", other = base / "other";
    fs::remove_all(own);
    ASSERT_EQ(run(cmd + " --out " + own.string()).exit_code, 0) << cmd;
    const auto first = binpick::test::files_under(own);
    ASSERT_EQ(run(cmd + " --out " + own.string()).exit_code, 0) << cmd;  // again, into its own folder
    EXPECT_TRUE(binpick::test::files_under(own) == first) << cmd;
    write(other / "notes.txt", "mine\n");
    const CmdResult r = run(cmd + " --out " + other.string());
    EXPECT_EQ(r.exit_code, 1) << cmd;
    EXPECT_NE(r.output.find("output folder holds other files than this command's own"), std::string::npos) << r.output;
    EXPECT_TRUE(binpick::test::files_under(other) == (std::map<std::string, std::string>{{"notes.txt", "mine\n"}})) << cmd;
  }
}

TEST(Cli, DatasetKilledMidRunResumesByteIdentical) {
  const fs::path base = fresh("kill");
  write(base / "exp.yaml", std::string("objects:\n  - model: ") + BINPICK_SOURCE_DIR +
                               "/assets/objects/hex_ring\n    count: 6\n");
  const std::string args = "dataset --no-progress --config " + (base / "exp.yaml").string() + " --scenes 3 --frames-per-scene 2";
  ASSERT_EQ(run(args + " --out " + (base / "clean").string()).exit_code, 0);
  // SIGKILL part-way through (where exactly does not matter), then resume.
  std::system((std::string("cd ") + BINPICK_SOURCE_DIR + " && timeout -s KILL 2 " + BINPICK_EXE + " " + args +
               " --out " + (base / "killed").string() + " > /dev/null 2>&1").c_str());
  const CmdResult r = run(args + " --resume --out " + (base / "killed").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto a = binpick::test::files_under(base / "clean"), b = binpick::test::files_under(base / "killed");
  EXPECT_EQ(a.size(), b.size());
  EXPECT_TRUE(a == b);
  // Killed while writing the manifest (the first file): only its hidden
  // temporary file is there, and the run starts afresh.
  const fs::path early = base / "early";
  write(early / ".binpick" / ".dataset.json.12345.tmp", "{\"format\": \"binp");
  const CmdResult e = run(args + " --resume --out " + early.string());
  ASSERT_EQ(e.exit_code, 0) << e.output;
  EXPECT_FALSE(fs::exists(early / ".binpick" / ".dataset.json.12345.tmp"));
  EXPECT_TRUE(fs::exists(early / ".binpick" / "dataset.json"));
}

namespace {

// estimates.csv without its time column (the only field that is not a
// function of the seed).
std::string without_time(const std::string& csv) {
  std::string out, line;
  std::istringstream in(csv);
  while (std::getline(in, line)) out += line.substr(0, line.rfind(',')) + "\n";
  return out;
}

int lines(const std::string& s) { return static_cast<int>(std::count(s.begin(), s.end(), '\n')); }

}  // namespace

TEST(Cli, RunOnSimulatedFramesWritesBopCsvJsonlAndOverlays) {
  const fs::path cfg = fresh("run_sim") / "small.yaml";
  write(cfg, kSmallHex);
  const fs::path a = fresh("run_a"), b = fresh("run_b");
  for (const fs::path& out : {a, b}) {
    const CmdResult r = run("run --source sim:" + cfg.string() + " --detector oracle --frames 2 --overlays 1 --out " +
                            out.string());
    ASSERT_EQ(r.exit_code, 0) << r.output;
  }
  const std::string csv = binpick::read_file(a / "estimates.csv");
  EXPECT_EQ(csv.substr(0, csv.find('\n')), "scene_id,im_id,obj_id,score,R,t,time");
  EXPECT_GE(lines(csv), 3);  // header + at least one pose per frame
  EXPECT_EQ(lines(binpick::read_file(a / "frames.jsonl")), 2);
  EXPECT_GE(lines(binpick::read_file(a / "detections.jsonl")), lines(csv) - 1);
  EXPECT_TRUE(fs::exists(a / "overlays/000000_000000.png"));
  EXPECT_FALSE(fs::exists(a / "overlays/000000_000001.png"));
  EXPECT_EQ(without_time(csv), without_time(binpick::read_file(b / "estimates.csv")));
  // estimates_verified.csv: the rows of estimates.csv whose pose passed
  // verification, in their order.
  std::string verified;
  {
    std::istringstream est(csv), dets(binpick::read_file(a / "detections.jsonl"));
    std::string row, det;
    std::getline(est, row);
    verified = row + "\n";
    while (std::getline(dets, det)) {
      const auto j = nlohmann::json::parse(det);
      if (j["ok"] && std::getline(est, row) && j["verify"]["checked"] && j["verify"]["pass"]) verified += row + "\n";
    }
  }
  EXPECT_GE(lines(verified), 2);
  EXPECT_EQ(binpick::read_file(a / "estimates_verified.csv"), verified);
  // A second run into the same folder is refused, and changes nothing.
  const CmdResult again = run("run --source sim:" + cfg.string() + " --detector oracle --out " + a.string());
  EXPECT_NE(again.exit_code, 0);
  EXPECT_NE(again.output.find("not empty"), std::string::npos) << again.output;
  EXPECT_EQ(binpick::read_file(a / "estimates.csv"), csv);
  // With verification off no pose passed it: estimates_verified.csv is not
  // written (an empty one would read as every pose failing).
  const fs::path c = fresh("run_c");
  const CmdResult nv = run("run --source sim:" + cfg.string() + " --detector oracle --frames 2 --overlays 0 --no-verify --out " +
                           c.string());
  ASSERT_EQ(nv.exit_code, 0) << nv.output;
  EXPECT_FALSE(fs::exists(c / "estimates_verified.csv"));
  EXPECT_NE(nv.output.find("no estimates_verified.csv"), std::string::npos) << nv.output;
  EXPECT_GE(lines(binpick::read_file(c / "estimates.csv")), 3);
}

// encode: follow_floor: each frame's line in frames.jsonl gives the shift
// it read (the simulated camera is the config's: 0); without the key, no field.
TEST(Cli, RunGivesEachFramesFloorShiftWhenTheConfigFollowsTheFloor) {
  const fs::path cfg = fresh("run_floor") / "small.yaml";
  write(cfg, kSmallHex + "encode:\n  follow_floor: true\n");
  const fs::path out = fresh("run_floor_out");
  CmdResult r = run("run --source sim:" + cfg.string() + " --detector oracle --frames 2 --overlays 0 --out " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::istringstream frames(binpick::read_file(out / "frames.jsonl"));
  int n = 0;
  for (std::string line; std::getline(frames, line); ++n) {
    const auto j = nlohmann::json::parse(line);
    ASSERT_TRUE(j.contains("floor")) << line;
    EXPECT_TRUE(j["floor"]["measured"].get<bool>()) << line;
    EXPECT_EQ(j["floor"]["shift_mm"].get<double>(), 0) << line;
  }
  EXPECT_EQ(n, 2);
  const fs::path plain_cfg = fresh("run_floor_plain") / "small.yaml", plain = fresh("run_floor_plain_out");
  write(plain_cfg, kSmallHex);
  r = run("run --source sim:" + plain_cfg.string() + " --detector oracle --frames 1 --overlays 0 --out " + plain.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(binpick::read_file(plain / "frames.jsonl").find("\"floor\""), std::string::npos);
}

TEST(Cli, RunReplaysARecordedBopScene) {
  const fs::path base = fresh("run_file");
  const fs::path cfg = base / "small.yaml", ds = base / "ds", out = base / "out";
  write(cfg, kSmallHex);
  ASSERT_EQ(run("dataset --config " + cfg.string() + " --scenes 2 --frames-per-scene 2 --format bop --no-progress --out " +
                ds.string()).exit_code, 0);
  const CmdResult r = run("run --source file:" + ds.string() + " --config " + cfg.string() +
                          " --detector geometric --overlays 0 --out " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string frames = binpick::read_file(out / "frames.jsonl");
  EXPECT_EQ(lines(frames), 4);
  EXPECT_NE(frames.find("\"scene_id\":1,\"im_id\":1"), std::string::npos) << frames;
  // --scenes and --frames take the first ones of a recording (they were
  // dropped without a word: every frame ran).
  const fs::path first = base / "first";
  const CmdResult f = run("run --source file:" + ds.string() + " --config " + cfg.string() +
                          " --scenes 1 --frames 1 --detector geometric --overlays 0 --out " + first.string());
  ASSERT_EQ(f.exit_code, 0) << f.output;
  const std::string one = binpick::read_file(first / "frames.jsonl");
  EXPECT_EQ(lines(one), 1);
  EXPECT_EQ(one.rfind("{\"scene_id\":0,\"im_id\":0,", 0), 0u) << one;
}

// A still bin recorded for several frames is replayed --fuse frames per
// pipeline run. Here a simulated pick sequence stands in for the
// recording: what is tested is the grouping, not the fusion (tested in
// sensor_test.cpp).
TEST(Cli, RunFusesRecordedFramesOfAStillBin) {
  const fs::path base = fresh("run_fuse");
  const fs::path cfg = fs::path(BINPICK_SOURCE_DIR) / "assets/experiments/paper_hex.yaml", ds = base / "ds";
  ASSERT_EQ(run("dataset --config " + cfg.string() + " --scenes 1 --frames-per-scene 4 --format bop --no-progress --out " +
                ds.string()).exit_code, 0);
  const std::string src = " --source file:" + ds.string() + " --config " + cfg.string() + " --detector geometric --overlays 0";
  const CmdResult r = run("run" + src + " --fuse 2 --out " + (base / "out").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string frames = binpick::read_file(base / "out" / "frames.jsonl");
  EXPECT_EQ(lines(frames), 2);  // images 0-1 and 2-3
  EXPECT_NE(frames.find("\"scene_id\":0,\"im_id\":2"), std::string::npos) << frames;
  // One fused frame per run is the frame itself: --fuse 1 gives the default's poses.
  ASSERT_EQ(run("run" + src + " --out " + (base / "one").string()).exit_code, 0);
  ASSERT_EQ(run("run" + src + " --fuse 1 --out " + (base / "one_again").string()).exit_code, 0);
  EXPECT_EQ(lines(binpick::read_file(base / "one" / "frames.jsonl")), 4);
  const auto poses = [](const fs::path& csv) {  // estimates.csv without its time column
    std::istringstream in(binpick::read_file(csv));
    std::string out, line;
    while (std::getline(in, line)) out += line.substr(0, line.rfind(',')) + "\n";
    return out;
  };
  EXPECT_GT(lines(binpick::read_file(base / "one" / "estimates.csv")), 1);
  EXPECT_EQ(poses(base / "one" / "estimates.csv"), poses(base / "one_again" / "estimates.csv"));
  // More than the recording holds: a clear error, nothing written.
  const CmdResult big = run("run" + src + " --fuse 5 --out " + (base / "big").string());
  EXPECT_NE(big.exit_code, 0);
  EXPECT_NE(big.output.find("fewer than --fuse 5"), std::string::npos) << big.output;
  EXPECT_FALSE(fs::exists(base / "big"));
}

TEST(Cli, RunAblationsAndTheYoloPathComplete) {
  const fs::path base = fresh("run_ablate");
  const fs::path cfg = base / "small.yaml";
  write(cfg, kSmallHex);
  for (const std::string flags : {"--search naive", "--no-filter", "--no-plane", "--register pcl", "--channels depth"}) {
    const fs::path out = base / ("out" + std::to_string(std::hash<std::string>{}(flags) % 100000));
    const CmdResult r = run("run --source sim:" + cfg.string() + " --detector oracle --frames 1 --overlays 0 " + flags +
                            " --out " + out.string());
    EXPECT_EQ(r.exit_code, 0) << flags << ": " << r.output;
    EXPECT_EQ(lines(binpick::read_file(out / "frames.jsonl")), 1) << flags;
  }
  // binpick's YOLO network (random weights: this checks the path, not accuracy).
  const fs::path det = base / "det";
  fs::create_directories(det);
  binpick::YoloNetSpec spec;
  std::ofstream(det / "net.cfg") << binpick::yolo_cfg(spec);
  binpick::write_random_yolo_weights(spec, det / "net.weights", 1);
  std::ofstream(det / "net.names") << "hex_ring\n";
  const CmdResult y = run("run --source sim:" + cfg.string() + " --detector yolo:" + det.string() +
                          " --frames 1 --overlays 0 --out " + (base / "yolo").string());
  EXPECT_EQ(y.exit_code, 0) << y.output;
  // A detector for two classes on a one-object experiment is refused.
  std::ofstream(det / "net.names") << "hex_ring\ncircular_ring\n";
  const CmdResult two = run("run --source sim:" + cfg.string() + " --detector yolo:" + det.string() + " --out " +
                            (base / "yolo2").string());
  EXPECT_NE(two.exit_code, 0);
  EXPECT_NE(two.output.find("classes"), std::string::npos) << two.output;
  EXPECT_TRUE(nothing_written(base / "yolo2"));
}

// `bench --shard i/N` then `bench --merge`: the merged report names the
// command one run would be, without --shard, the shards' --out or
// --no-progress, with the merge's --out (either option form).
TEST(Cli, BenchShardsMergeUnderTheUnshardedCommand) {
  const fs::path base = fresh("bench_shards");
  const fs::path cfg = base / "two.yaml";
  write(cfg, two_hex_rings());
  const std::string common = "bench --config " + cfg.string() + " --detector oracle --tests 2 --overlays 0";
  // --jobs changes no output, so shards run with other --jobs merge too.
  const CmdResult s0 = run(common + " --shard 0/2 --jobs 2 --no-progress --out " + (base / "s0").string());
  const CmdResult s1 = run(common + " --shard=1/2 --out=" + (base / "s1").string());
  ASSERT_EQ(s0.exit_code, 0) << s0.output;
  ASSERT_EQ(s1.exit_code, 0) << s1.output;
  EXPECT_NE(s0.output.find("shard 0/2's piles"), std::string::npos) << s0.output;
  const fs::path merged = base / "merged";
  const CmdResult m = run("bench --merge " + (base / "s1").string() + " " + (base / "s0").string() + " --out " +
                          merged.string());
  ASSERT_EQ(m.exit_code, 0) << m.output;
  EXPECT_NE(m.output.find("wrote " + (merged / "report.md").string()), std::string::npos) << m.output;
  const std::string report = binpick::read_file(merged / "report.md");
  EXPECT_NE(report.find("```\nbinpick " + common + " --out " + merged.string() + "\n```"), std::string::npos) << report;
  EXPECT_NE(report.find("| TEST 2 |"), std::string::npos);
}

// The regression gates: a finished run under one exits 4 with all its
// output written and the gate named on stderr; one that meets it exits 0.
TEST(Cli, RegressionGatesExitFourWithTheOutputWritten) {
  const fs::path base = fresh("gates");
  const fs::path two = base / "two.yaml", small = base / "small.yaml";
  write(two, two_hex_rings());
  write(small, kSmallHex);
  // The oracle's boxes on two rings: every pick TP, every topmost ring picked.
  const CmdResult met = run("bench --config " + two.string() + " --detector oracle --tests 2 --overlays 0 "
                            "--min-precision 100 --min-recall 100 --min-ar 0 --no-progress --out " + (base / "met").string());
  EXPECT_EQ(met.exit_code, 0) << met.output;
  // At 3 x the sensor's noise (4.8 px of edge jitter) a hex ring's angle is
  // lost, so 8 rings do not all pick right.
  const fs::path under = base / "under";
  const CmdResult u = run("bench --config " + small.string() + " --detector oracle --tests 1 --overlays 0 "
                          "--noise-scale 3 --min-precision 100 --no-progress --out " + under.string());
  EXPECT_EQ(u.exit_code, 4) << u.output;
  EXPECT_NE(u.output.find("binpick: gate failed: small: precision "), std::string::npos) << u.output;
  EXPECT_NE(u.output.find("is under --min-precision 100. " + (under / "report.md").string() + " has the FP reasons and the scores"),
            std::string::npos) << u.output;
  for (const char* f : {"report.md", "per_pick.csv", "summary.json"}) EXPECT_TRUE(fs::is_regular_file(under / f)) << f;
  // A merge is gated as the unsharded run would be.
  const std::string common = "bench --config " + two.string() + " --detector oracle --tests 2 --overlays 0";
  ASSERT_EQ(run(common + " --shard 0/2 --out " + (base / "s0").string()).exit_code, 0);
  ASSERT_EQ(run(common + " --shard 1/2 --out " + (base / "s1").string()).exit_code, 0);
  const CmdResult m = run("bench --merge " + (base / "s0").string() + " " + (base / "s1").string() +
                          " --min-precision 100 --out " + (base / "merged").string());
  EXPECT_EQ(m.exit_code, 0) << m.output;
  // The same merge under an AR gate no pose set can reach.
  const CmdResult ma = run("bench --merge " + (base / "s0").string() + " " + (base / "s1").string() +
                           " --min-ar 1 --out " + (base / "merged_ar").string());
  EXPECT_EQ(ma.exit_code, 4) << ma.output;
  EXPECT_NE(ma.output.find("binpick: gate failed: two: BOP AR "), std::string::npos) << ma.output;
  EXPECT_NE(ma.output.find(" is under --min-ar 1. "), std::string::npos) << ma.output;
  EXPECT_TRUE(fs::is_regular_file(base / "merged_ar" / "report.md"));
  // eval --min-ar: the scores are written either way.
  const fs::path ds = base / "ds", est = base / "run";
  ASSERT_EQ(run("dataset --config " + small.string() + " --scenes 1 --format bop --no-progress --out " + ds.string())
                .exit_code, 0);
  ASSERT_EQ(run("run --source file:" + ds.string() + " --config " + small.string() +
                " --detector geometric --overlays 0 --out " + est.string()).exit_code, 0);
  const std::string eval = "eval --dataset " + ds.string() + " --estimates " + (est / "estimates.csv").string();
  const CmdResult e0 = run(eval + " --min-ar 0 --out " + (base / "e0").string());
  EXPECT_EQ(e0.exit_code, 0) << e0.output;
  const CmdResult e1 = run(eval + " --min-ar 1 --out " + (base / "e1").string());
  EXPECT_EQ(e1.exit_code, 4) << e1.output;
  EXPECT_NE(e1.output.find("binpick: gate failed: AR "), std::string::npos) << e1.output;
  EXPECT_TRUE(fs::is_regular_file(base / "e1" / "scores.json"));
  EXPECT_TRUE(fs::is_regular_file(base / "e1" / "errors.csv"));
}

// A cluster task may run again (a retry, the job submitted again): with
// --resume a shard that finished is done at once, one whose write was cut
// short runs again, and another command's shard is refused untouched.
TEST(Cli, ARetriedBenchShardSkipsWhatItFinishedAndRedoesACutWrite) {
  const fs::path base = fresh("bench_resume");
  const fs::path cfg = base / "two.yaml";
  write(cfg, two_hex_rings());
  const std::string common = "bench --config " + cfg.string() + " --detector oracle --tests 2 --overlays 1";
  const fs::path s0 = base / "s0";
  const CmdResult first = run(common + " --shard 0/2 --no-progress --out " + s0.string());
  ASSERT_EQ(first.exit_code, 0) << first.output;
  const auto done = binpick::test::files_under(s0);
  ASSERT_EQ(done.size(), 2u) << "expected one overlay and shard.json";
  const std::string overlay = done.begin()->first;  // "overlays/..." sorts before "shard.json"
  ASSERT_EQ(overlay.rfind("overlays/", 0), 0u) << overlay;

  const CmdResult again = run(common + " --shard 0/2 --resume --out " + s0.string());
  EXPECT_EQ(again.exit_code, 0) << again.output;
  EXPECT_NE(again.output.find("shard 0/2 is done: " + s0.string() + " holds its shard.json"), std::string::npos)
      << again.output;
  EXPECT_TRUE(binpick::test::files_under(s0) == done);
  EXPECT_NE(run(common + " --shard 0/2 --out " + s0.string()).exit_code, 0);  // without --resume: not empty
  // Another command's or shard's folder is refused, untouched.
  const CmdResult other = run(common + " --seed 3 --shard 0/2 --resume --out " + s0.string());
  EXPECT_NE(other.exit_code, 0);
  EXPECT_NE(other.output.find("holds shard 0/2 of `binpick " + common + "`, not shard 0/2 of `binpick " + common +
                              " --seed 3`"),
            std::string::npos)
      << other.output;
  const CmdResult shard1 = run(common + " --shard 1/2 --resume --out " + s0.string());
  EXPECT_NE(shard1.exit_code, 0);
  EXPECT_NE(shard1.output.find("not shard 1/2 of"), std::string::npos) << shard1.output;
  EXPECT_TRUE(binpick::test::files_under(s0) == done);

  // Cut short while writing: its overlay there, shard.json only a temp file.
  const fs::path cut = base / "cut";
  write(cut / overlay, done.at(overlay));
  write(cut / ".shard.json.other-node.7.tmp", "{\"binpick_bench_sh");
  const CmdResult redo = run(common + " --shard 0/2 --resume --out " + cut.string());
  ASSERT_EQ(redo.exit_code, 0) << redo.output;
  EXPECT_NE(redo.output.find("wrote " + (cut / "shard.json").string()), std::string::npos) << redo.output;
  const auto redone = binpick::test::files_under(cut);  // shard.json's stage times are the run's own
  EXPECT_EQ(redone.size(), 2u);
  EXPECT_TRUE(redone.count("shard.json") && redone.count(overlay) && redone.at(overlay) == done.at(overlay));
  // A folder with anything else in it is no shard's and stays as it was.
  const fs::path foreign = base / "foreign";
  write(foreign / overlay, "x");
  write(foreign / "notes.txt", "mine");
  const CmdResult refused = run(common + " --shard 0/2 --resume --out " + foreign.string());
  EXPECT_NE(refused.exit_code, 0);
  EXPECT_NE(refused.output.find("output folder exists and is not empty"), std::string::npos) << refused.output;
  EXPECT_EQ(binpick::test::files_under(foreign).size(), 2u);
  // --resume belongs to shards.
  const CmdResult alone = run(common + " --resume --out " + (base / "alone").string());
  EXPECT_NE(alone.exit_code, 0);
  EXPECT_NE(alone.output.find("--resume: continues a --shard i/N run"), std::string::npos) << alone.output;
  EXPECT_TRUE(nothing_written(base / "alone"));
}

// scripts/cluster: a job in shards, through each way a task learns its shard
// (local.sh's BINPICK_SHARD, a Slurm array's, a Kubernetes Indexed Job's), and
// finish.sh, writes what one run of the job writes.
TEST(Cli, ClusterScriptsShardAJobAndFinishIt) {
  const fs::path base = fresh("cluster");
  const fs::path cfg = base / "three.yaml";
  write(cfg, "objects:\n  - model: " + std::string(BINPICK_SOURCE_DIR) + "/assets/objects/hex_ring\n    count: 3\n");
  // No scheduler's variables from the machine running the tests.
  const std::string clean = "env -u BINPICK_SHARD -u SLURM_ARRAY_TASK_ID -u SLURM_ARRAY_TASK_MIN -u JOB_COMPLETION_INDEX ";

  const std::string ds = "dataset --config " + cfg.string() + " --scenes 3 --frames-per-scene 2 --format bop,darknet";
  ASSERT_EQ(run(ds + " --no-progress --out " + (base / "ds_one").string()).exit_code, 0);
  const CmdResult l = run_shell(clean + "scripts/cluster/local.sh 2 " + ds + " --out " + (base / "ds_two").string());
  ASSERT_EQ(l.exit_code, 0) << l.output;
  const auto one = binpick::test::files_under(base / "ds_one");
  EXPECT_GT(one.size(), 20u);
  EXPECT_TRUE(one == binpick::test::files_under(base / "ds_two")) << "the sharded dataset differs from one run";
  EXPECT_TRUE(fs::exists(base / "ds_two.logs" / "1.log"));

  const std::string bench = "bench --config " + cfg.string() + " --detector oracle --tests 2 --overlays 1";
  const fs::path b_one = base / "b_one", b_two = base / "b_two";
  ASSERT_EQ(run(bench + " --no-progress --out " + b_one.string()).exit_code, 0);
  const std::string job = bench + " --out " + b_two.string();
  const CmdResult slurm = run_shell(clean + "SLURM_ARRAY_TASK_ID=11 SLURM_ARRAY_TASK_MIN=10 SLURM_ARRAY_TASK_COUNT=2 "
                                            "scripts/cluster/task.sh " + job);
  ASSERT_EQ(slurm.exit_code, 0) << slurm.output;
  EXPECT_TRUE(fs::exists(base / "b_two.shards" / "1" / "shard.json"));
  const CmdResult retried = run_shell(clean + "BINPICK_SHARD=1/2 scripts/cluster/task.sh " + job);
  EXPECT_EQ(retried.exit_code, 0) << retried.output;
  EXPECT_NE(retried.output.find("shard 1/2 is done"), std::string::npos) << retried.output;
  // finish.sh stops, writing nothing, while a shard is missing.
  const CmdResult early = run_shell(clean + "scripts/cluster/finish.sh " + job);
  EXPECT_NE(early.exit_code, 0) << early.output;
  EXPECT_TRUE(nothing_written(b_two));
  const CmdResult k8s = run_shell(clean + "JOB_COMPLETION_INDEX=0 BINPICK_SHARDS=2 scripts/cluster/task.sh " + job);
  ASSERT_EQ(k8s.exit_code, 0) << k8s.output;
  const CmdResult fin = run_shell(clean + "scripts/cluster/finish.sh " + job);
  ASSERT_EQ(fin.exit_code, 0) << fin.output;
  for (const char* f : {"per_pick.csv", "summary.json"})
    EXPECT_EQ(binpick::read_file(b_one / f), binpick::read_file(b_two / f)) << f;
  size_t pngs = 0;
  for (const auto& [name, bytes] : binpick::test::files_under(b_one))
    if (fs::path(name).extension() == ".png") {
      ++pngs;
      EXPECT_EQ(bytes, binpick::read_file(b_two / name)) << name;
    }
  EXPECT_GE(pngs, 3u);

  // A job whose task failed is run again as it was: the task that finished
  // is done at once, the other runs, and the finish follows.
  const fs::path b_three = base / "b_three";
  write(base / "b_three.shards" / "1", "a file where shard 1's folder goes");
  // The job's gate goes to the merge (finish.sh), not to the shards, which
  // refuse any gate.
  const std::string job3 = bench + " --min-precision 0 --min-ar=0 --out " + b_three.string();
  const CmdResult failed = run_shell(clean + "scripts/cluster/local.sh 2 " + job3);
  EXPECT_EQ(failed.exit_code, 1) << failed.output;
  EXPECT_TRUE(fs::exists(base / "b_three.shards" / "0" / "shard.json"));
  fs::remove(base / "b_three.shards" / "1");
  const CmdResult rerun = run_shell(clean + "scripts/cluster/local.sh 2 " + job3);
  ASSERT_EQ(rerun.exit_code, 0) << rerun.output;
  EXPECT_NE(binpick::read_file(base / "b_three.logs" / "0.log").find("shard 0/2 is done"), std::string::npos);
  for (const char* f : {"per_pick.csv", "summary.json"})
    EXPECT_EQ(binpick::read_file(b_one / f), binpick::read_file(b_three / f)) << f;

  // A task that fails is named, and the job is not finished.
  const CmdResult bad = run_shell(clean + "scripts/cluster/local.sh 2 bench --config " + (base / "none.yaml").string() +
                                  " --out " + (base / "bad").string());
  EXPECT_EQ(bad.exit_code, 1) << bad.output;
  EXPECT_NE(bad.output.find("2 of 2 shards failed; see " + (base / "bad.logs" / "0.log").string()), std::string::npos)
      << bad.output;
  EXPECT_TRUE(nothing_written(base / "bad"));
  // Usage errors: no shard to take, a shard given by hand, no --out.
  const CmdResult none = run_shell(clean + "scripts/cluster/task.sh " + job);
  EXPECT_EQ(none.exit_code, 2);
  EXPECT_NE(none.output.find("no shard: set BINPICK_SHARD=i/N"), std::string::npos) << none.output;
  const CmdResult own = run_shell(clean + "scripts/cluster/local.sh 2 " + job + " --shard 0/2");
  EXPECT_EQ(own.exit_code, 2);
  EXPECT_NE(own.output.find("--shard is this script's to set; leave it out of the job"), std::string::npos) << own.output;
  const CmdResult no_out = run_shell(clean + "BINPICK_SHARD=0/2 scripts/cluster/task.sh " + bench);
  EXPECT_EQ(no_out.exit_code, 2);
  EXPECT_NE(no_out.output.find("the job has no --out DIR"), std::string::npos) << no_out.output;
}
