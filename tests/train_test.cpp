// `binpick train` (bench/train): a tiny darknet run proves the loop closes
// (cfg generated, darknet runs, the weights load in OpenCV DNN, the
// evaluation runs) without asserting accuracy; bad input is a clear error
// and leaves nothing behind.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "bench/dataset/dataset_job.hpp"
#include "bench/train/evaluate.hpp"
#include "bench/train/train_job.hpp"
#include "pipeline/detect/yolo_detector.hpp"
#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"
#include "tests/scratch_dir.hpp"

using namespace binpick;
namespace fs = std::filesystem;

namespace {

fs::path temp(const std::string& name) {
  const fs::path d = binpick::test::scratch_root("train_test") / name;
  fs::remove_all(d);
  return d;
}

// A Darknet-only dataset of an experiment config.
void make_darknet_set(const fs::path& cfg, const fs::path& out, int scenes, int frames) {
  DatasetOptions o;
  o.config = cfg;
  o.out = out;
  o.scenes = scenes;
  o.frames_per_scene = frames;
  o.bop = o.coco = false;
  o.progress = false;
  run_dataset(o);
}

// A 4-image Darknet dataset of a small hex pile; valid.txt = train.txt so
// that the split is never empty.
fs::path tiny_dataset() {
  static fs::path ds;
  if (!ds.empty()) return ds;
  ds = temp("dataset");
  const fs::path cfg = temp("cfg") / "small.yaml";
  fs::create_directories(cfg.parent_path());
  std::ofstream(cfg) << "objects:\n  - model: " << BINPICK_SOURCE_DIR << "/assets/objects/hex_ring\n    count: 6\n"
                     << "encode:\n  ir_threshold: 14000\n";
  make_darknet_set(cfg, ds, 2, 2);
  fs::copy_file(ds / "darknet/train.txt", ds / "darknet/valid.txt", fs::copy_options::overwrite_existing);
  return ds;
}

std::string error_of(const TrainOptions& o) {
  try {
    run_training(o);
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

TrainOptions tiny_options(const fs::path& dataset, const fs::path& out) {
  TrainOptions o;
  o.dataset = dataset;
  o.out = out;
  o.net.iterations = 2;
  o.net.batch = 2;
  o.net.width = o.net.height = 0;  // auto: the dataset's working area
  o.command = "binpick train (test)";
  return o;
}

// AP@0.5 of the shipped models on the held-out set below
// (assets/detectors/README.md), with "don't care" boxes
// (DatasetSpec::dont_care_band) and strict (every unmatched detection an
// FP). Recorded 2026-12-17 over the whole precision-recall curve, once the
// detector passed its own threshold to OpenCV's [yolo] layer (before, OpenCV
// cut scores at 0.2: hex 0.993 / 0.915, circular 0.938 / 0.928). The hex
// model with YOLOv2's passthrough, shipped later that day: 1.000 / 0.978
// (the one it replaced: 1.000 / 0.920).
// These are at darknet's NMS overlap, 0.45. Each model's own overlap
// (nms.txt, chosen 2026-12-18 on its 240-pile valid split: hex 0.60,
// circular 0.70) keeps more boxes of overlapping rings; on this one pile it
// gives hex 0.999 / 0.975 and circular 0.980 / 0.954.
constexpr double kRecordedHexAp = 1.000, kRecordedCircularAp = 0.993;
constexpr double kRecordedHexApStrict = 0.978, kRecordedCircularApStrict = 0.976;
constexpr double kRecordedHexApOwnNms = 0.999, kRecordedCircularApOwnNms = 0.980;
constexpr double kRecordedHexApStrictOwnNms = 0.975, kRecordedCircularApStrictOwnNms = 0.954;
// hex_ring_randomized (2026-12-25): the hex model fine-tuned on piles under
// train_hex_ring_randomized.yaml's randomize:, on that config's pile 9001.
constexpr double kRecordedRandomizedAp = 1.000, kRecordedRandomizedApStrict = 0.962;
constexpr double kRecordedRandomizedApOwnNms = 0.999, kRecordedRandomizedApStrictOwnNms = 0.961;
// circular_ring_randomized (2026-12-25), the same for the circular model.
constexpr double kRecordedCircularRandomizedAp = 0.837, kRecordedCircularRandomizedApStrict = 0.814;
constexpr double kRecordedCircularRandomizedApOwnNms = 0.971, kRecordedCircularRandomizedApStrictOwnNms = 0.933;

}  // namespace

TEST(Train, TinyRunClosesTheLoop) {
  const fs::path out = temp("model");
  const TrainReport r = run_training(tiny_options(tiny_dataset(), out));
  EXPECT_EQ(r.iterations_run, 2);
  EXPECT_GE(r.checkpoints, 1);
  EXPECT_GE(r.best_ap, 0.0);
  const std::string cfg = read_file(out / "model.cfg");
  EXPECT_NE(cfg.find("[yolo]"), std::string::npos);
  EXPECT_NE(cfg.find("max_batches=2"), std::string::npos);
  EXPECT_NE(read_file(out / "train.log").find("avg"), std::string::npos);
  EXPECT_TRUE(fs::exists(out / "loss.png"));
  EXPECT_FALSE(fs::exists(out / "backup"));
  const auto ev = nlohmann::json::parse(read_file(out / "eval.json"));
  EXPECT_EQ(ev["checkpoints"].size(), static_cast<size_t>(r.checkpoints));
  EXPECT_EQ(ev["best"]["iteration"].get<int>(), r.best_iteration);
  // The NMS overlap is chosen on the same split, over the whole grid, and
  // written beside the weights.
  ASSERT_EQ(ev["nms"].size(), kNmsGrid.size());
  const float nms = read_nms_iou(out / "nms.txt");
  EXPECT_FLOAT_EQ(nms, r.nms_iou);
  EXPECT_NEAR(ev["best"]["nms_iou"].get<double>(), nms, 1e-6);
  double best_ap = -1;
  for (const auto& e : ev["nms"]) best_ap = std::max(best_ap, e["ap50"].get<double>());
  EXPECT_DOUBLE_EQ(ev["best"]["ap50_at_nms_iou"].get<double>(), best_ap);
  // The model folder loads as the pipeline's detector, with that overlap.
  const auto det = YoloDetector::from_dir(out);
  EXPECT_FLOAT_EQ(det->nms_iou(), nms);
  EXPECT_EQ(det->class_names(), std::vector<std::string>{"hex_ring"});
  // ... fed the crop it was trained on, at the working area rounded up to 32.
  const cv::Rect roi = read_roi(tiny_dataset() / "darknet/roi.txt");
  EXPECT_EQ(det->roi(), roi);
  EXPECT_EQ(det->input_size(), cv::Size((roi.width + 31) / 32 * 32, (roi.height + 31) / 32 * 32));
}

// Fine-tuning (--init-weights, --learning-rate): darknet starts from the
// given weights with its iteration count cleared, so the whole schedule runs
// (without -clear it would resume at iteration 2 of 2 and stop at once).
TEST(Train, FineTunesFromGivenWeights) {
  const fs::path first = temp("finetune_from");
  run_training(tiny_options(tiny_dataset(), first));
  TrainOptions o = tiny_options(tiny_dataset(), temp("finetune"));
  o.init_weights = first / "finetune_from.weights";
  o.net.learning_rate = 0.0002;
  const TrainReport r = run_training(o);
  EXPECT_EQ(r.iterations_run, 2);
  EXPECT_NE(read_file(o.out / "finetune.cfg").find("learning_rate=0.0002\n"), std::string::npos);
  EXPECT_NE(read_file(o.out / "train.log").find("finetune_from.weights"), std::string::npos);
  EXPECT_NO_THROW(YoloDetector::from_dir(o.out));
}

TEST(Train, BadInputIsAClearErrorAndWritesNothing) {
  const fs::path ds = tiny_dataset();
  const fs::path out = temp("bad_out");
  EXPECT_NE(error_of(tiny_options("/nonexistent/ds", out)).find("dataset folder not found"), std::string::npos);
  const fs::path empty = temp("empty");
  fs::create_directories(empty);
  std::ofstream(empty / "obj.names") << "hex_ring\n";
  std::ofstream(empty / "train.txt") << "";
  EXPECT_NE(error_of(tiny_options(empty, out)).find("empty"), std::string::npos);
  // A label outside [0, 1].
  const fs::path broken = temp("broken");
  fs::copy(ds, broken, fs::copy_options::recursive);
  const fs::path label = *fs::directory_iterator(broken / "darknet/labels");
  std::ofstream(label) << "0 0.5 1.7 0.1 0.1\n";
  const std::string m = error_of(tiny_options(broken, out));
  EXPECT_NE(m.find(label.filename().string() + ":1"), std::string::npos) << m;
  EXPECT_NE(m.find("outside [0, 1]"), std::string::npos) << m;
  // Initial weights of another network, or none at all.
  const fs::path wrong = temp("wrong_weights") / "net.weights";
  fs::create_directories(wrong.parent_path());
  std::ofstream(wrong, std::ios::binary) << std::string(1000, '\0');
  TrainOptions init = tiny_options(ds, out);
  init.init_weights = wrong;
  const std::string mw = error_of(init);
  EXPECT_NE(mw.find("does not match the generated network"), std::string::npos) << mw;
  init.init_weights = wrong.parent_path() / "missing.weights";
  EXPECT_NE(error_of(init).find("cannot read the initial weights"), std::string::npos);
  TrainOptions rate = tiny_options(ds, out);
  rate.net.learning_rate = 0;
  EXPECT_NE(error_of(rate).find("learning rate"), std::string::npos);
  // darknet not installed.
  TrainOptions no_darknet = tiny_options(ds, out);
  no_darknet.darknet = "binpick-no-such-darknet";
  EXPECT_NE(error_of(no_darknet).find("not installed"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
}

// The shipped models (assets/detectors) on a fixed held-out set: their
// training config with another seed (9001), one pile x 4 frames x 3 images
// (unfiltered + 2 depth-filtered variants). AP@0.5 through the pipeline's
// YoloDetector must not fall below what was recorded when they were shipped,
// at darknet's NMS overlap and at each model's own (nms.txt).
TEST(ShippedDetectors, LoadAndReachTheirRecordedAp) {
  struct Recorded {
    double ap, ap_strict, ap_own_nms, ap_strict_own_nms;
  };
  const std::map<std::string, Recorded> recorded = {
      {"hex_ring", {kRecordedHexAp, kRecordedHexApStrict, kRecordedHexApOwnNms, kRecordedHexApStrictOwnNms}},
      {"hex_ring_randomized",
       {kRecordedRandomizedAp, kRecordedRandomizedApStrict, kRecordedRandomizedApOwnNms, kRecordedRandomizedApStrictOwnNms}},
      {"circular_ring_randomized",
       {kRecordedCircularRandomizedAp, kRecordedCircularRandomizedApStrict, kRecordedCircularRandomizedApOwnNms,
        kRecordedCircularRandomizedApStrictOwnNms}},
      {"circular_ring",
       {kRecordedCircularAp, kRecordedCircularApStrict, kRecordedCircularApOwnNms, kRecordedCircularApStrictOwnNms}}};
  for (const auto& [ring, rec] : recorded) {
    const fs::path src = fs::path(BINPICK_SOURCE_DIR) / "assets/detectors" / ("train_" + ring + ".yaml");
    std::string yaml = read_file(src);
    const auto replace = [&](const std::string& from, const std::string& to) {
      const size_t at = yaml.find(from);
      ASSERT_NE(at, std::string::npos) << from;
      yaml.replace(at, from.size(), to);
    };
    replace("seed: ", "seed: 9001\n#");
    replace("model: ../objects/", "model: " + std::string(BINPICK_SOURCE_DIR) + "/assets/objects/");
    const fs::path cfg = temp("held_out_" + ring) / "cfg.yaml", ds = temp("held_out_ds_" + ring);
    fs::create_directories(cfg.parent_path());
    std::ofstream(cfg) << yaml;
    make_darknet_set(cfg, ds, 1, 4);
    std::ofstream(ds / "darknet/all.txt") << read_file(ds / "darknet/train.txt") << read_file(ds / "darknet/valid.txt");
    const fs::path model = fs::path(BINPICK_SOURCE_DIR) / "assets/detectors" / ring;
    for (const bool own_nms : {false, true}) {
      YoloParams yp;
      yp.score_threshold = 0.005f;  // AP needs the low scores too
      yp.roi = cv::Rect(0, 0, 1 << 20, 1 << 20);  // the images are already the crop
      if (!own_nms) yp.nms_iou = kDefaultNmsIou;
      const auto det = YoloDetector::from_dir(model, yp);  // own_nms: with the model's nms.txt
      if (own_nms) {
        EXPECT_FLOAT_EQ(det->nms_iou(), read_nms_iou(model / "nms.txt")) << ring;
      }
      const DetectionEval ev = evaluate_detector(*det, ds / "darknet", "all.txt", 1);
      const double ap_recorded = own_nms ? rec.ap_own_nms : rec.ap;
      const double ap_strict_recorded = own_nms ? rec.ap_strict_own_nms : rec.ap_strict;
      EXPECT_EQ(ev.images, 12);
      EXPECT_GE(ev.ap, ap_recorded - 0.02) << ring << " NMS " << det->nms_iou();
      EXPECT_GE(ev.ap_strict, ap_strict_recorded - 0.02) << ring << " NMS " << det->nms_iou();
      EXPECT_GT(ev.dont_care, 0) << ring;
      std::printf("%s, NMS %.2f: AP@0.5 %.3f (strict %.3f) on %d images (%d boxes, %d don't care), recorded %.3f (%.3f)\n",
                  ring.c_str(), det->nms_iou(), ev.ap, ev.ap_strict, ev.images, ev.ground_truth, ev.dont_care,
                  ap_recorded, ap_strict_recorded);
    }
    fs::remove_all(ds);
  }
}
