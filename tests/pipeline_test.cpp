// The pipeline on seeded synthetic piles: the depth filter search (fast ==
// naive), the geometric detector against ground truth, Pipeline::process
// with the oracle detector, YOLO through OpenCV DNN, and bad input.
#include <gtest/gtest.h>

#include <cstdio>
#include <unistd.h>

#include <fstream>
#include <functional>
#include <map>
#include <opencv2/imgcodecs.hpp>

#include "bench/dataset/dataset_job.hpp"
#include "bench/experiments/oracle_detector.hpp"
#include "bench/metrics/pose_error.hpp"
#include "bench/experiments/sim_source.hpp"
#include "bench/train/darknet_cfg.hpp"
#include "bench/train/evaluate.hpp"
#include "pipeline/detect/geometric_detector.hpp"
#include "pipeline/detect/yolo_detector.hpp"
#include "pipeline/pipeline.hpp"
#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"
#include "pipeline/types/rng.hpp"
#include "tests/scratch_dir.hpp"

#include <opencv2/core/utility.hpp>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

using namespace binpick;
namespace fs = std::filesystem;

namespace {

fs::path config(const std::string& name) { return fs::path(BINPICK_SOURCE_DIR) / "assets/experiments" / name; }

struct SimFrame {
  Frame frame;
  scene::FrameGroundTruth gt;
};

struct Experiment {
  ExperimentSpec spec;
  ExperimentModels models;
  EncodeParams enc;
  std::vector<SimFrame> frames;  // 2 piles, 3 picks each
};

// Seeded frames of the paper's piles, made once per test binary.
const Experiment& experiment(const std::string& cfg) {
  static std::map<std::string, Experiment> cache;
  auto it = cache.find(cfg);
  if (it != cache.end()) return it->second;
  Experiment e;
  e.spec = load_experiment(config(cfg));
  e.models = load_models(e.spec);
  e.enc = encode_params_for(e.spec);
  SimSource src(e.spec, e.models, 2, 3);
  SimFrame f;
  while (src.next(f.frame, f.gt)) e.frames.push_back(f);
  return cache.emplace(cfg, std::move(e)).first->second;
}

std::vector<RingClass> ring_classes(const Experiment& e) {
  std::vector<RingClass> c;
  for (size_t i = 0; i < e.models.models.size(); ++i) c.push_back(ring_class(e.models.models[i], static_cast<int>(i)));
  return c;
}


bool same(const std::vector<Detection>& a, const std::vector<Detection>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (a[i].box != b[i].box || a[i].class_id != b[i].class_id || a[i].score != b[i].score) return false;
  return true;
}

const char* kConfigs[] = {"paper_hex.yaml", "paper_circular.yaml"};

// What the Pipeline sets (fill_filter_guess).
void set_guess(const Experiment& e, FilterParams& p) {
  std::vector<ModelCloud> clouds;
  for (const ObjectModel& m : e.models.models) clouds.push_back(make_model_cloud(m));  // the Pipeline's density
  std::vector<const ModelCloud*> ptrs;
  for (const auto& c : clouds) ptrs.push_back(&c);
  fill_filter_guess(p, ptrs);
}

struct BothSearches {
  FilterResult naive, fast;
};
// The paper's loop and the fast search on one frame, same detector.
BothSearches both_searches(const Experiment& e, const SimFrame& f, Detector& det, bool guess = true) {
  const cv::Mat encoded = encode_frame(f.frame.depth_mm, f.frame.ir, e.enc);
  FilterParams p;
  p.search = FilterParams::Search::Naive;
  BothSearches b;
  b.naive = filtered_detect(encoded, f.frame, e.enc, det, p);
  p.search = FilterParams::Search::Fast;
  if (guess) set_guess(e, p);
  else p.guess_area_mm2 = 0;  // coarse levels
  b.fast = filtered_detect(encoded, f.frame, e.enc, det, p);
  return b;
}

}  // namespace

// The search is exact for a detector whose detections, once found, persist
// within the bracket it bisects; the oracle is such a detector (its reveal
// count only grows with t). Fast must then equal naive exactly, both from
// the guesses (the Pipeline's default) and from coarse levels.
TEST(DepthFilter, FastSearchEqualsNaiveWithFarFewerDetectorRuns) {
  for (const char* cfg : kConfigs)
    for (const bool guess : {true, false}) {
      const Experiment& e = experiment(cfg);
      OracleDetector det;
      int naive_runs = 0, fast_runs = 0;
      for (const SimFrame& f : e.frames) {
        det.set_ground_truth(&f.gt);
        const auto [naive, fast] = both_searches(e, f, det, guess);
        ASSERT_TRUE(naive.found) << cfg;
        EXPECT_EQ(fast.t_mm, naive.t_mm) << cfg << " guess " << guess;
        EXPECT_TRUE(same(fast.detections, naive.detections)) << cfg << " guess " << guess;
        EXPECT_EQ(cv::norm(fast.filtered, naive.filtered, cv::NORM_INF), 0.0);
        naive_runs += naive.detector_runs;
        fast_runs += fast.detector_runs;
      }
      std::printf("%s, oracle, %s: detector runs naive %d, fast %d (%.1fx fewer)\n", cfg,
                  guess ? "guesses" : "coarse levels", naive_runs, fast_runs, double(naive_runs) / fast_runs);
      // Measured at this commit: guesses 44.8x (hex) / 16.6x (round), coarse 11.2x / 8.0x.
      EXPECT_LT(fast_runs * (guess ? 10 : 5), naive_runs) << cfg;
    }
}

// The same with the shipped YOLO models, whose logit margin aims the fast
// search (FilterParams::aim_logits_per_level): fast == naive on every
// seeded frame. Not guaranteed for a trained net (it need not be monotone
// in t), so this is a regression test of the shipped models and the search.
TEST(DepthFilter, FastSearchEqualsNaiveWithTheShippedYoloModels) {
  for (const char* cfg : kConfigs) {
    const Experiment& e = experiment(cfg);
    const auto det = YoloDetector::from_dir(fs::path(BINPICK_SOURCE_DIR) / "assets/detectors" /
                                            (std::string(cfg) == kConfigs[0] ? "hex_ring" : "circular_ring"));
    int naive_runs = 0, fast_runs = 0, unaimed_runs = 0;
    for (const SimFrame& f : e.frames) {
      const auto [naive, fast] = both_searches(e, f, *det);
      ASSERT_TRUE(naive.found) << cfg;
      EXPECT_EQ(fast.t_mm, naive.t_mm) << cfg;
      EXPECT_TRUE(same(fast.detections, naive.detections)) << cfg;
      const cv::Mat encoded = encode_frame(f.frame.depth_mm, f.frame.ir, e.enc);
      FilterParams p;
      set_guess(e, p);
      p.aim_logits_per_level = 0;  // the margin ignored
      const FilterResult unaimed = filtered_detect(encoded, f.frame, e.enc, *det, p);
      EXPECT_EQ(unaimed.t_mm, naive.t_mm) << cfg;
      naive_runs += naive.detector_runs;
      fast_runs += fast.detector_runs;
      unaimed_runs += unaimed.detector_runs;
    }
    std::printf("%s, shipped YOLO: detector runs naive %d, fast %d (%.1fx fewer), without the margin %d\n", cfg,
                naive_runs, fast_runs, double(naive_runs) / fast_runs, unaimed_runs);
    EXPECT_LE(fast_runs, unaimed_runs) << cfg;
  }
}

namespace {
// Finds one object once at least `need` ch3 pixels show inside `area`.
struct RevealDetector : Detector {
  cv::Rect area;
  int need = 0;
  std::vector<Detection> detect(const cv::Mat& img, const Frame&) override {
    int shown = 0;
    for (int v = area.y; v < area.br().y; ++v)
      for (int u = area.x; u < area.br().x; ++u) shown += img.at<cv::Vec3b>(v, u)[2] > 0;
    if (shown < need) return {};
    return {Detection{area, 0, 1.0f}};
  }
  std::string name() const override { return "reveal"; }
};

// ... and says how near it is, as a YOLO net's objectness does: a logit
// margin of `logits_per_px` per pixel short of `need`.
struct MarginDetector : RevealDetector {
  double logits_per_px = 0;
  double margin = 0;
  std::vector<Detection> detect(const cv::Mat& img, const Frame& f) override {
    int shown = 0;
    for (int v = area.y; v < area.br().y; ++v)
      for (int u = area.x; u < area.br().x; ++u) shown += img.at<cv::Vec3b>(v, u)[2] > 0;
    margin = logits_per_px * (shown - need);
    return RevealDetector::detect(img, f);
  }
  double last_logit_margin() const override { return margin; }
};

// A thin strip (the rim) at 600 mm, and a disc of radius 20 px whose depth
// rises 1 mm per pixel row from 650 mm.
struct DiscFrame {
  Frame f;
  cv::Mat encoded = cv::Mat(120, 160, CV_8UC3, cv::Scalar(0, 0, 0));
  EncodeParams enc;
  cv::Rect disc;
  DiscFrame() {
    f.depth_mm = cv::Mat(120, 160, CV_32F, cv::Scalar(750));
    for (int u = 5; u < 155; ++u)
      for (int v = 5; v < 8; ++v) {  // 150 x 3 px strip
        f.depth_mm.at<float>(v, u) = 600;
        encoded.at<cv::Vec3b>(v, u) = cv::Vec3b(1, 1, 255);
      }
    const cv::Point c(80, 60);
    const int R = 20;
    for (int v = c.y - R; v <= c.y + R; ++v)
      for (int u = c.x - R; u <= c.x + R; ++u)
        if ((u - c.x) * (u - c.x) + (v - c.y) * (v - c.y) <= R * R) {
          f.depth_mm.at<float>(v, u) = static_cast<float>(650 + (v - (c.y - R)));  // 650 .. 690
          encoded.at<cv::Vec3b>(v, u) = cv::Vec3b(1, 1, 255);
        }
    enc.depth_min_mm = 590;
    enc.depth_max_mm = 720;
    disc = cv::Rect(c.x - R, c.y - R, 2 * R + 1, 2 * R + 1);
  }
  // Guess: 200 px at 650-ish mm in a region 10-60 px in both directions.
  FilterParams fast() const {
    const double mm_per_px = 655.0 / f.camera.fx;
    FilterParams p;
    p.guess_area_mm2 = 200 * mm_per_px * mm_per_px;
    p.guess_min_extent_mm = 10 * mm_per_px;
    p.guess_extent_mm = 60 * mm_per_px;
    return p;
  }
};
}  // namespace

// Known answer for the margin: the detector fires once 700 disc pixels show
// (the disc's first 23 rows: 672 mm), 13 levels past the first guess. Its
// margin (0.015 logits per pixel short, ~0.6 per level at the disc's middle,
// as aim_logits_per_level assumes) says nothing at the first guesses (more
// than aim_max_logits short), then aims the probe at the level itself.
TEST(DepthFilter, TheDetectorsMarginAimsTheNextLevel) {
  const DiscFrame d;
  MarginDetector det;
  det.area = d.disc;
  det.need = 700;
  det.logits_per_px = 0.015;
  FilterParams p;
  p.search = FilterParams::Search::Naive;
  const FilterResult naive = filtered_detect(d.encoded, d.f, d.enc, det, p);
  ASSERT_TRUE(naive.found);
  EXPECT_EQ(naive.t_mm, 672);
  p = d.fast();
  const FilterResult aimed = filtered_detect(d.encoded, d.f, d.enc, det, p);
  p.aim_logits_per_level = 0;
  const FilterResult unaimed = filtered_detect(d.encoded, d.f, d.enc, det, p);
  EXPECT_EQ(aimed.t_mm, naive.t_mm);
  EXPECT_EQ(unaimed.t_mm, naive.t_mm);
  EXPECT_LT(aimed.detector_runs, unaimed.detector_runs);
  EXPECT_LE(aimed.detector_runs, 5);  // 5 at this commit, 8 without
  std::printf("naive %d runs; fast %d runs aimed by the margin, %d without\n", naive.detector_runs,
              aimed.detector_runs, unaimed.detector_runs);
}

// Known answer for the guesses: a thin strip (the rim) at 600 mm, and a disc
// whose depth rises 1 mm per pixel row from 650 mm. The strip never looks
// like an object; the disc does once its region covers guess_area_mm2.
// The detector fires once 300 disc pixels show (661 mm); fast finds the
// naive loop's level in a handful of runs.
TEST(DepthFilter, GuessesStartWhereARegionLooksLikeAnObject) {
  const DiscFrame d;
  const Frame& f = d.f;
  const cv::Mat& encoded = d.encoded;
  const EncodeParams& enc = d.enc;
  RevealDetector det;
  det.area = d.disc;
  det.need = 300;  // rows 0-10 of the disc (650-660 mm) hold 300-ish pixels
  FilterParams p;
  p.search = FilterParams::Search::Naive;
  const FilterResult naive = filtered_detect(encoded, f, enc, det, p);
  ASSERT_TRUE(naive.found);
  p = d.fast();
  const FilterResult fast = filtered_detect(encoded, f, enc, det, p);
  EXPECT_EQ(fast.t_mm, naive.t_mm);
  EXPECT_GT(fast.guess_t_mm, 650);  // not the strip at 600
  EXPECT_LT(fast.guess_t_mm, naive.t_mm);
  EXPECT_LE(fast.detector_runs, 4);  // 3 at this commit (659 empty, 661 hit, 660 empty)
  std::printf("naive t %.0f mm in %d runs; fast: first guess %.0f mm, %d runs\n", naive.t_mm, naive.detector_runs,
              fast.guess_t_mm, fast.detector_runs);
}

// The filter at t keeps exactly the ch3 pixels with valid depth <= t.
TEST(DepthFilter, LevelKeepsExactlyThePixelsAtOrAboveT) {
  const Experiment& e = experiment("paper_hex.yaml");
  const SimFrame& f = e.frames[0];
  const cv::Mat encoded = encode_frame(f.frame.depth_mm, f.frame.ir, e.enc);
  for (double t : {650.0, 680.0, 690.0}) {
    cv::Mat img = encoded.clone();
    depth_filter(img, f.frame.depth_mm, t);
    for (int v = 0; v < img.rows; ++v)
      for (int u = 0; u < img.cols; ++u) {
        const float d = f.frame.depth_mm.at<float>(v, u);
        const uchar before = encoded.at<cv::Vec3b>(v, u)[2], after = img.at<cv::Vec3b>(v, u)[2];
        ASSERT_EQ(after, d > 0 && d <= t ? before : 0) << u << "," << v;
      }
  }
}

// The geometric detector on the same frames: its precision against the
// topmost ground truth, and how often the fast search reproduces the naive
// loop for it (it is not strictly monotone in t: noise can make a ring
// flicker between levels). Numbers are recorded in README.md.
TEST(GeometricDetector, FindsTopmostRingsOfSeededPiles) {
  for (const char* cfg : kConfigs) {
    const Experiment& e = experiment(cfg);
    GeometricDetector det(ring_classes(e), e.enc);
    int tp = 0, fp = 0, frames_found = 0, agree = 0, naive_runs = 0, fast_runs = 0;
    for (const SimFrame& f : e.frames) {
      const auto [naive, r] = both_searches(e, f, det);
      agree += same(naive.detections, r.detections);
      naive_runs += naive.detector_runs;
      fast_runs += r.detector_runs;
      frames_found += r.found;
      for (const Detection& d : r.detections) {
        bool ok = false;
        const scene::ObjectGroundTruth* best = nullptr;
        for (const auto& o : f.gt.objects) {
          if (o.px_count_visib > 0 && o.topmost && box_iou(d.box, o.bbox_visib) >= 0.5) ok = true;
          if (o.px_count_visib > 0 && (!best || box_iou(d.box, o.bbox_visib) > box_iou(d.box, best->bbox_visib))) best = &o;
        }
        (ok ? tp : fp) += 1;
        if (!ok && best)
          std::printf("  FP: box iou %.2f with object %d (topmost %d, visib %.2f, %d px under others)\n",
                      box_iou(d.box, best->bbox_visib), best->id, best->topmost, best->visib_fract,
                      best->px_occluded_by_objects);
      }
    }
    const int n = static_cast<int>(e.frames.size());
    std::printf("%s, geometric: %d/%d frames with detections, %d TP, %d FP (precision %.2f); fast == naive on "
                "%d/%d frames; runs naive %d fast %d\n",
                cfg, frames_found, n, tp, fp, tp / std::max(1.0, double(tp + fp)), agree, n, naive_runs, fast_runs);
    EXPECT_GE(2 * frames_found, n);
    EXPECT_GE(tp, fp);
  }
}

// Pipeline::process with the oracle detector: every topmost ring the oracle
// reports gets a pose close to the truth (noisy sensor, default parameters).
TEST(Pipeline, OracleDetectionsGivePosesNearTheTruth) {
  for (const char* cfg : kConfigs) {
    const Experiment& e = experiment(cfg);
    auto oracle = std::make_shared<OracleDetector>();
    PipelineParams pp;
    pp.encode = e.enc;
    const Pipeline pipe(e.models.models, oracle, pp);
    int n = 0, good = 0;
    for (const SimFrame& f : e.frames) {
      oracle->set_ground_truth(&f.gt);
      const PipelineResult r = pipe.process(f.frame);
      ASSERT_TRUE(r.filter.found);
      // One estimate per detection, then any found deeper (pipeline/verify).
      ASSERT_GE(r.objects.size(), r.filter.detections.size());
      EXPECT_GT(r.times.total, 0);
      for (const ObjectEstimate& o : r.objects) {
        // The ground-truth object behind this oracle box.
        const scene::ObjectGroundTruth* gt = nullptr;
        for (const auto& g : f.gt.objects)
          if (g.bbox_visib == o.detection.box) gt = &g;
        ASSERT_NE(gt, nullptr);
        const Eigen::Vector3d dt = o.reg.T_cam_obj.translation() - gt->T_cam_obj.translation();
        const double axis_deg = std::acos(std::min(1.0, std::abs(o.reg.T_cam_obj.linear().col(2).dot(
                                                            gt->T_cam_obj.linear().col(2))))) * 180 / M_PI;
        ++n;
        if (!(o.ok && dt.norm() < 3.0 && axis_deg < 3.0))
          std::printf("  miss: its %d ok %d dt %.1f mm axis %.1f deg, points %d selected %zu fitness %.2f rmse %.2f\n", o.reg.iterations, o.ok,
                      dt.norm(), axis_deg, o.region_points, o.plane.selected.size(), o.reg.fitness,
                      o.reg.inlier_rmse_mm);
        good += o.ok && dt.norm() < 3.0 && axis_deg < 3.0;
      }
    }
    std::printf("%s, oracle + pipeline: %d/%d poses within 3 mm and 3 deg (axis)\n", cfg, good, n);
    EXPECT_GE(good, 0.8 * n);
  }
}

// A seed must give the same output on a 2-core laptop and a 64-core
// server. Embree's ray casts, the sensor's per-pixel noise, the poses
// (posed a batch of one per core at a time, kept as if one by one) and
// OpenCV's DNN all run on many threads: 1 and 7 of each give the same frame
// bytes and the same detections and poses, bit for bit.
TEST(Pipeline, TheSameFramesAndPosesWhateverTheThreadCount) {
  const ExperimentSpec spec = load_experiment(config(kConfigs[0]));
  const ExperimentModels models = load_models(spec);
  const std::shared_ptr<Detector> det =
      YoloDetector::from_dir(fs::path(BINPICK_SOURCE_DIR) / "assets/detectors/hex_ring");
  PipelineParams pp;
  pp.encode = encode_params_for(spec);
  const Pipeline pipe(models.models, det, pp);
  struct Run {
    std::vector<Frame> frames;  // a pile's first two frames
    std::vector<PipelineResult> results;
  };
  // More threads than this machine's cores are allowed, as a larger one has.
  const tbb::global_control allow(tbb::global_control::max_allowed_parallelism, 8);
  const int old_cv_threads = cv::getNumThreads();
  auto run_with = [&](int threads) {
    Run r;
    cv::setNumThreads(threads);
    tbb::task_arena arena(threads);
    arena.execute([&] {
      SimSource src(spec, models, 1, 2);
      SimFrame f;
      while (src.next(f.frame, f.gt)) {
        r.frames.push_back(f.frame);
        r.results.push_back(pipe.process(f.frame));
      }
    });
    return r;
  };
  const Run one = run_with(1), seven = run_with(7);
  cv::setNumThreads(old_cv_threads);
  ASSERT_EQ(one.frames.size(), 2u);
  ASSERT_EQ(seven.frames.size(), 2u);
  int posed = 0;
  for (size_t k = 0; k < 2; ++k) {
    EXPECT_EQ(cv::norm(one.frames[k].depth_mm, seven.frames[k].depth_mm, cv::NORM_INF), 0) << k;
    EXPECT_EQ(cv::norm(one.frames[k].ir, seven.frames[k].ir, cv::NORM_INF), 0) << k;
    const PipelineResult &a = one.results[k], &b = seven.results[k];
    EXPECT_EQ(a.filter.t_mm, b.filter.t_mm) << k;
    EXPECT_TRUE(same(a.filter.detections, b.filter.detections)) << k;
    ASSERT_EQ(a.objects.size(), b.objects.size()) << k;
    for (size_t i = 0; i < a.objects.size(); ++i) {
      const ObjectEstimate &x = a.objects[i], &y = b.objects[i];
      EXPECT_EQ(x.detection.box, y.detection.box) << k << " " << i;
      EXPECT_EQ(x.ok, y.ok) << k << " " << i;
      EXPECT_TRUE(x.reg.T_cam_obj.matrix() == y.reg.T_cam_obj.matrix()) << k << " " << i;
      EXPECT_EQ(x.verify.pass, y.verify.pass) << k << " " << i;
      posed += x.ok;
    }
  }
  EXPECT_GT(posed, 0);
}

// A detector's box can be off the object: then the plane fit and the
// silhouette see only part of the top face, plus a neighbour. Reboxing
// (3.1-3.2 again from the model's box at the first pose) recovers the pose:
// oracle boxes shifted by a quarter of their size, TP-grade poses (MSSD <=
// 0.1 x diameter) with and without it.
TEST(Pipeline, ReboxingRecoversPosesFromShiftedBoxes) {
  const Experiment& e = experiment("paper_hex.yaml");
  const ObjectModel& m = e.models.models[0];
  const auto syms = metrics::symmetry_transforms(m.symmetries);
  auto oracle = std::make_shared<OracleDetector>();
  int good[2] = {0, 0}, n = 0;
  for (const int passes : {0, PipelineParams{}.rebox_passes}) {
    PipelineParams pp;
    pp.encode = e.enc;
    pp.rebox_passes = passes;
    const Pipeline pipe(e.models.models, oracle, pp);
    for (const SimFrame& f : e.frames) {
      oracle->set_ground_truth(&f.gt);
      for (const Detection& d : pipe.detect(f.frame).filter.detections) {
        const scene::ObjectGroundTruth* gt = nullptr;
        for (const auto& g : f.gt.objects)
          if (g.bbox_visib == d.box) gt = &g;
        ASSERT_NE(gt, nullptr);
        Detection shifted = d;
        shifted.box = (d.box + cv::Point(d.box.width / 4, d.box.height / 4)) & cv::Rect(0, 0, 512, 424);
        const ObjectEstimate o = pipe.estimate(f.frame, shifted);
        const double err = metrics::mssd(o.reg.T_cam_obj.linear(), o.reg.T_cam_obj.translation(), gt->T_cam_obj.linear(),
                                gt->T_cam_obj.translation(), m.mesh.vertices, syms);
        good[passes > 0] += o.ok && err <= 0.1 * m.diameter_mm;
        n += passes == 0;
      }
    }
  }
  std::printf("shifted oracle boxes, hex ring: %d / %d TP-grade poses without reboxing, %d with\n", good[0], n, good[1]);
  EXPECT_GT(good[1], good[0]);
  EXPECT_GE(good[1], 0.8 * n);  // at this commit: 2 / 10 without, 10 / 10 with (4 passes)
}

namespace {
// Finds each of its areas once a share of the area's pixels shows in ch3.
struct AreasDetector : Detector {
  struct Area {
    cv::Rect box;
    double need;  // share of the area's object pixels
    int pixels;
  };
  std::vector<Area> areas;
  std::vector<Detection> detect(const cv::Mat& img, const Frame&) override {
    std::vector<Detection> out;
    for (const Area& a : areas) {
      int shown = 0;
      for (int v = a.box.y; v < a.box.br().y; ++v)
        for (int u = a.box.x; u < a.box.br().x; ++u) shown += img.at<cv::Vec3b>(v, u)[2] > 0;
      if (shown >= a.need * a.pixels) out.push_back({a.box, 0, 1.0f});
    }
    return out;
  }
  std::string name() const override { return "areas"; }
};

bool has_box(const PipelineResult& r, const cv::Rect& b) {
  for (const ObjectEstimate& e : r.objects)
    if (e.detection.box == b) return true;
  return false;
}
}  // namespace

// Known answer for the relook (VerifyParams::relook): a flat top layer at
// 660 mm, a ramp from 650 to 690 mm (a ring leaning from below the level
// onto the top layer; its detector fires only once 99 % of it shows) and a
// flat lower layer at 700 mm. The filter stops at 660 mm, where the ramp is
// cut. The relook's run on the unfiltered image finds all three; it poses
// the ramp, which reaches above the level, and not the lower layer.
TEST(Pipeline, RelookPosesARingTheLevelCutsAndNotTheLayerBelow) {
  Frame f;
  f.camera.width = 160, f.camera.height = 120, f.camera.cx = 80, f.camera.cy = 60;
  f.camera.k1 = f.camera.k2 = f.camera.k3 = 0;
  f.depth_mm = cv::Mat(120, 160, CV_32F, cv::Scalar(750));
  f.ir = cv::Mat(120, 160, CV_32F, cv::Scalar(0));  // the bin: background in ch3
  auto det = std::make_shared<AreasDetector>();
  const cv::Rect top(10, 45, 30, 30), below(120, 45, 30, 30);
  for (const auto& [box, z] : {std::pair{top, 660.f}, std::pair{below, 700.f}}) {
    f.depth_mm(box).setTo(z);
    f.ir(box).setTo(20000);
    det->areas.push_back({box, 0.9, box.area()});
  }
  const cv::Point c(80, 60);
  const int R = 20;
  int ramp_px = 0;
  for (int v = c.y - R; v <= c.y + R; ++v)
    for (int u = c.x - R; u <= c.x + R; ++u)
      if ((u - c.x) * (u - c.x) + (v - c.y) * (v - c.y) <= R * R) {
        f.depth_mm.at<float>(v, u) = static_cast<float>(650 + (v - (c.y - R)));  // 650 .. 690
        f.ir.at<float>(v, u) = 20000;
        ++ramp_px;
      }
  const cv::Rect ramp(c.x - R, c.y - R, 2 * R + 1, 2 * R + 1);
  det->areas.push_back({ramp, 0.99, ramp_px});

  PipelineParams pp;
  pp.encode.depth_min_mm = 590;
  pp.encode.depth_max_mm = 720;
  pp.filter.search = FilterParams::Search::Naive;
  pp.verify.deeper_mm.clear();  // no deeper levels: only the relook looks past 660 mm
  pp.model_points = 20000;
  const std::vector<ObjectModel> models = {make_ring_model("ring", RingParams{})};
  pp.verify.relook = false;
  const PipelineResult off = Pipeline(models, det, pp).process(f);
  ASSERT_TRUE(off.filter.found);
  EXPECT_EQ(off.filter.t_mm, 660);
  EXPECT_EQ(off.relook_runs, 0);
  EXPECT_TRUE(has_box(off, top));
  EXPECT_FALSE(has_box(off, ramp));
  pp.verify.relook = true;
  const PipelineResult on = Pipeline(models, det, pp).process(f);
  EXPECT_EQ(on.filter.t_mm, 660);
  EXPECT_EQ(on.relook_runs, 1);
  EXPECT_TRUE(has_box(on, top));
  EXPECT_TRUE(has_box(on, ramp));
  EXPECT_FALSE(has_box(on, below));
  EXPECT_EQ(on.objects.size(), off.objects.size() + 1);
}

// Known answer for "under" (VerifyParams::under_min_px): a round ring lying
// flat at 700 mm and another tilted 30 deg across its rim, nearer the
// camera. Both verified: the flat one fails ("under"), in either order. Two
// poses of one ring, or a pose that did not verify, change nothing.
TEST(Pipeline, AVerifiedPoseOnAnotherFailsTheOneUnderIt) {
  const std::vector<ObjectModel> models = {make_ring_model("circular_ring", RingParams{70, 55, 10, 0, 0})};
  PipelineParams pp;
  pp.model_points = 20000;
  const Pipeline pipe(models, std::make_shared<AreasDetector>(), pp);
  Frame f;  // only its camera is used
  const auto estimate = [](const Eigen::Vector3d& t, double tilt_deg) {
    ObjectEstimate e;
    e.ok = true;
    e.reg.T_cam_obj = Isometry3::Identity();
    e.reg.T_cam_obj.linear() = Eigen::AngleAxisd(tilt_deg * M_PI / 180, Eigen::Vector3d::UnitX()).toRotationMatrix();
    e.reg.T_cam_obj.translation() = t;
    e.verify.checked = e.verify.pass = true;
    return e;
  };
  const ObjectEstimate flat = estimate({0, 0, 700}, 0), leaning = estimate({0, 45, 690}, 30);
  for (const bool flat_first : {true, false}) {
    std::vector<ObjectEstimate> objects = flat_first ? std::vector{flat, leaning} : std::vector{leaning, flat};
    pipe.fail_those_under(f, objects);
    const ObjectEstimate& a = objects[flat_first ? 0 : 1];
    const ObjectEstimate& b = objects[flat_first ? 1 : 0];
    EXPECT_FALSE(a.verify.pass);
    EXPECT_EQ(a.verify.reason, "under");
    EXPECT_TRUE(b.verify.pass);
  }
  std::vector<ObjectEstimate> one_ring = {leaning, estimate({0, 45.5, 689.5}, 31)};
  pipe.fail_those_under(f, one_ring);
  EXPECT_TRUE(one_ring[0].verify.pass && one_ring[1].verify.pass);
  std::vector<ObjectEstimate> unverified = {flat, leaning};
  unverified[1].verify.pass = false;
  unverified[1].verify.reason = "support";
  pipe.fail_those_under(f, unverified);
  EXPECT_TRUE(unverified[0].verify.pass);
  EXPECT_EQ(unverified[1].verify.reason, "support");
}

TEST(Pipeline, BadInputGivesAClearErrorOrANotConvergedResult) {
  const Experiment& e = experiment("paper_hex.yaml");
  auto oracle = std::make_shared<OracleDetector>();
  PipelineParams pp;
  pp.encode = e.enc;
  pp.model_points = 20000;
  const Pipeline pipe(e.models.models, oracle, pp);
  const SimFrame& f = e.frames[0];
  // An empty region (nothing valid in the box): not converged, no throw.
  Frame blank = f.frame;
  blank.depth_mm.setTo(0);
  const ObjectEstimate empty = pipe.estimate(blank, {cv::Rect(10, 10, 20, 20), 0, 1.0f});
  EXPECT_FALSE(empty.ok);
  EXPECT_EQ(empty.region_points, 0);
  EXPECT_FALSE(empty.reg.converged);
  // All-invalid depth: nothing to detect, no throw.
  GeometricDetector geo(ring_classes(e), e.enc);
  const Pipeline geo_pipe(e.models.models, std::shared_ptr<Detector>(&geo, [](Detector*) {}), pp);
  const PipelineResult r = geo_pipe.process(blank);
  EXPECT_FALSE(r.filter.found);
  EXPECT_TRUE(r.objects.empty());
  // A detector class without a model.
  struct WrongClass : Detector {
    std::vector<Detection> detect(const cv::Mat&, const Frame&) override { return {{cv::Rect(0, 0, 5, 5), 3, 1}}; }
    std::string name() const override { return "wrong"; }
  };
  const Pipeline wrong(e.models.models, std::make_shared<WrongClass>(), pp);
  EXPECT_THROW(wrong.process(f.frame), Error);
  // No models, a missing model file.
  EXPECT_THROW(Pipeline({}, oracle, pp), Error);
  EXPECT_THROW(load_object_model("/nonexistent/ring"), Error);
}

namespace {

// A tiny version of binpick's YOLO network (bench/train) at 64 x 64: enough
// to exercise loading and decoding with seeded random weights.
YoloNetSpec tiny_net(int classes, int filters) {
  YoloNetSpec n;
  n.width = n.height = 64;
  n.classes = classes;
  n.filters = {filters};
  n.pools = 1;
  n.anchors = {10, 10, 20, 20, 30, 30};
  return n;
}

fs::path temp_dir(const std::string& name) {
  const fs::path d = binpick::test::scratch_root("pipeline_test") / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

}  // namespace

TEST(YoloDetector, LoadsADarknetModelAndDecodesBoxesInsideTheImage) {
  const fs::path d = temp_dir("yolo");
  std::ofstream(d / "tiny.cfg") << yolo_cfg(tiny_net(2, 8));
  write_random_yolo_weights(tiny_net(2, 8), d / "tiny.weights", 7);
  std::ofstream(d / "tiny.names") << "hex_ring\ncircular_ring\n";
  YoloParams yp;
  yp.score_threshold = 0.0f;  // random weights: keep every box to exercise decoding and NMS
  const auto det = YoloDetector::from_dir(d, yp);
  EXPECT_EQ(det->input_size(), cv::Size(64, 64));
  EXPECT_EQ(det->class_names().size(), 2u);
  const Experiment& e = experiment("paper_hex.yaml");
  const cv::Mat encoded = encode_frame(e.frames[0].frame.depth_mm, e.frames[0].frame.ir, e.enc);
  const std::vector<Detection> a = det->detect(encoded, e.frames[0].frame);
  ASSERT_FALSE(a.empty());
  for (const Detection& x : a) {
    EXPECT_TRUE((x.box & cv::Rect(0, 0, encoded.cols, encoded.rows)) == x.box);
    EXPECT_GE(x.class_id, 0);
    EXPECT_LT(x.class_id, 2);
    EXPECT_GE(x.score, 0.0f);
  }
  EXPECT_TRUE(same(a, det->detect(encoded, e.frames[0].frame)));  // deterministic
}

// OpenCV's [yolo] layer zeroes class scores under its cfg's `thresh` (0.2
// when absent); the detector hands it its own threshold instead, so a
// lower one (AP's 0.005) sees the low scores, whatever the cfg says.
TEST(YoloDetector, ScoresBelowOpenCvsDefaultCutComeThrough) {
  // The shipped hex model on a frame of its pile.
  const fs::path d = temp_dir("yolo_thresh"), shipped = fs::path(BINPICK_SOURCE_DIR) / "assets/detectors/hex_ring";
  for (const char* f : {"hex_ring.weights", "hex_ring.names", "roi.txt"}) fs::copy_file(shipped / f, d / f);
  const Experiment& e = experiment("paper_hex.yaml");
  const cv::Mat encoded = encode_frame(e.frames[0].frame.depth_mm, e.frames[0].frame.ir, e.enc);
  const auto scores = [&](const std::string& cfg, float threshold) {
    std::ofstream(d / "hex_ring.cfg") << cfg;
    YoloParams yp;
    yp.score_threshold = threshold;
    std::vector<float> s;
    for (const Detection& x : YoloDetector::from_dir(d, yp)->detect(encoded, e.frames[0].frame)) s.push_back(x.score);
    return s;
  };
  const std::string cfg = read_file(shipped / "hex_ring.cfg");
  std::string cfg_thresh = cfg;  // a cfg with a `thresh` of its own, which the detector replaces
  cfg_thresh.replace(cfg_thresh.rfind("[yolo]"), 6, "[yolo]\nthresh = 0.6");  // the section, not the comment
  for (const std::string& c : {cfg, cfg_thresh}) {
    const std::vector<float> low = scores(c, 0.005f), high = scores(c, 0.25f);
    ASSERT_FALSE(low.empty());
    ASSERT_FALSE(high.empty());
    EXPECT_LT(*std::min_element(low.begin(), low.end()), 0.2f) << "nothing under OpenCV's default cut";
    for (const float x : low) EXPECT_GE(x, 0.005f);
    for (const float x : high) EXPECT_GE(x, 0.25f);
    EXPECT_GT(low.size(), high.size());
  }
}

// A model folder with a tiny one-class net of seeded random weights.
fs::path tiny_hex_model(const std::string& name) {
  const fs::path d = temp_dir(name);
  std::ofstream(d / "tiny.cfg") << yolo_cfg(tiny_net(1, 8));
  write_random_yolo_weights(tiny_net(1, 8), d / "tiny.weights", 7);
  std::ofstream(d / "tiny.names") << "hex_ring\n";
  return d;
}

// The NMS overlap: the model folder's nms.txt (binpick train chooses it on
// the validation split), else darknet's 0.45; YoloParams::nms_iou wins over
// both. No two kept boxes of one class overlap by more than it.
TEST(YoloDetector, NmsOverlapComesFromTheModelFolder) {
  const fs::path d = tiny_hex_model("yolo_nms");
  const Experiment& e = experiment("paper_hex.yaml");
  const cv::Mat encoded = encode_frame(e.frames[0].frame.depth_mm, e.frames[0].frame.ir, e.enc);
  YoloParams yp;
  yp.score_threshold = 0.0f;  // random weights: every box, many overlapping
  EXPECT_FLOAT_EQ(YoloDetector::from_dir(d, yp)->nms_iou(), kDefaultNmsIou);
  std::ofstream(d / "nms.txt") << "0.70\n";
  const auto loose = YoloDetector::from_dir(d, yp);
  EXPECT_FLOAT_EQ(loose->nms_iou(), 0.70f);
  yp.nms_iou = 0.3f;
  const auto tight = YoloDetector::from_dir(d, yp);
  EXPECT_FLOAT_EQ(tight->nms_iou(), 0.3f);
  const std::vector<Detection> a = loose->detect(encoded, e.frames[0].frame), b = tight->detect(encoded, e.frames[0].frame);
  EXPECT_GT(a.size(), b.size());
  for (const auto& [dets, iou] : {std::pair{a, 0.70}, std::pair{b, 0.3}})
    for (size_t i = 0; i < dets.size(); ++i)
      for (size_t j = i + 1; j < dets.size(); ++j) EXPECT_LE(box_iou(dets[i].box, dets[j].box), iou + 1e-6);
  // A bad nms.txt is an error naming it.
  yp.nms_iou = -1;
  for (const char* bad : {"1.5\n", "zero\n", "0.5 0.6\n"}) {
    std::ofstream(d / "nms.txt") << bad;
    try {
      YoloDetector::from_dir(d, yp);
      ADD_FAILURE() << "no error for nms.txt " << bad;
    } catch (const Error& x) {
      EXPECT_NE(std::string(x.what()).find("nms.txt"), std::string::npos) << x.what();
    }
  }
}

// A roi.txt that misses the frame was an OpenCV assertion inside resize
// (an internal error); one that reaches past it is cut to the frame.
TEST(YoloDetector, AWorkingAreaOutsideTheFrameIsAClearError) {
  const fs::path d = tiny_hex_model("yolo_roi");
  const Experiment& e = experiment("paper_hex.yaml");
  const cv::Mat encoded = encode_frame(e.frames[0].frame.depth_mm, e.frames[0].frame.ir, e.enc);
  std::ofstream(d / "roi.txt") << "600 500 10 10\n";
  try {
    YoloDetector::from_dir(d)->detect(encoded, e.frames[0].frame);
    ADD_FAILURE() << "no error";
  } catch (const Error& x) {
    EXPECT_NE(std::string(x.what()).find("working area (roi.txt: 600 500 10 10) lies outside the 512x424 frame"),
              std::string::npos)
        << x.what();
  }
  std::ofstream(d / "roi.txt") << "500 400 100 100\n";
  EXPECT_NO_THROW(YoloDetector::from_dir(d)->detect(encoded, e.frames[0].frame));
}

TEST(YoloDetector, MissingFilesAndMismatchedWeightsAreClearErrors) {
  const fs::path d = temp_dir("yolo_bad");
  std::ofstream(d / "tiny.cfg") << yolo_cfg(tiny_net(2, 8));
  write_random_yolo_weights(tiny_net(2, 4), d / "tiny.weights", 7);  // weights of a narrower net
  std::ofstream(d / "tiny.names") << "hex_ring\ncircular_ring\n";
  const auto message = [](const std::function<void()>& f) {
    try {
      f();
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const std::string mismatch = message([&] { YoloDetector::from_dir(d); });
  EXPECT_NE(mismatch.find("weights"), std::string::npos) << mismatch;
  EXPECT_NE(mismatch.find("tiny.cfg"), std::string::npos) << mismatch;
  write_random_yolo_weights(tiny_net(2, 8), d / "tiny.weights", 7);
  std::ofstream(d / "tiny.names") << "only_one\n";
  const std::string names = message([&] { YoloDetector::from_dir(d); });
  EXPECT_NE(names.find("names"), std::string::npos) << names;
  EXPECT_NE(message([&] { YoloDetector::from_dir(d / "missing"); }).find("not found"), std::string::npos);
  fs::remove(d / "tiny.weights");
  EXPECT_NE(message([&] { YoloDetector::from_dir(d); }).find(".weights"), std::string::npos);
  std::ofstream(d / "x.weights") << "garbage";
  std::ofstream(d / "tiny.cfg") << "not a cfg";
  EXPECT_NE(message([&] { YoloDetector::from_dir(d); }).find("Darknet cfg"), std::string::npos);
  // An input size past int or past 4096 (it was an internal error, "stoi").
  for (const char* size : {"width=99999999999999\nheight=160", "width=8192\nheight=160", "width=16\nheight=16"}) {
    std::ofstream(d / "tiny.cfg") << "[net]\n" << size << "\n";
    const std::string m = message([&] { YoloDetector::from_dir(d); });
    EXPECT_NE(m.find("tiny.cfg: [net] width"), std::string::npos) << m;
    EXPECT_NE(m.find("each must be from 32 to 4096"), std::string::npos) << m;
  }
}


// binpick's detector network (bench/train): the generated cfg and a weights
// file of its parameter count load through the pipeline's YoloDetector.
// With and without the passthrough (its route + reorg layers carry no weights).
TEST(YoloDetector, BinpicksNetworkCfgLoadsWithItsParameterCount) {
  const fs::path d = temp_dir("binpick_net");
  for (const bool passthrough : {false, true}) {
    YoloNetSpec spec;
    spec.classes = 2;
    spec.passthrough = passthrough;
    std::ofstream(d / "net.cfg") << yolo_cfg(spec);
    write_random_yolo_weights(spec, d / "net.weights", 3);
    std::ofstream(d / "net.names") << "hex_ring\ncircular_ring\n";
    EXPECT_EQ(fs::file_size(d / "net.weights"), 20 + 4 * yolo_parameter_count(spec));
    const auto det = YoloDetector::from_dir(d);
    EXPECT_EQ(det->input_size(), cv::Size(spec.width, spec.height));
    spec.width = 100;  // not a multiple of 32
    EXPECT_THROW(yolo_cfg(spec), Error);
  }
  YoloNetSpec spec;
  spec.passthrough = true;
  const size_t with = yolo_parameter_count(spec);
  spec.pools = static_cast<int>(spec.filters.size());  // no conv after the last pool to join
  EXPECT_THROW(yolo_cfg(spec), Error);
  spec.pools = 4;
  spec.passthrough = false;
  // The passthrough's 1x1 conv (128 -> 32, with batch norm: 128 x 32 + 4 x 32)
  // and the 4 x 32 = 128 more inputs of the last 3x3 conv (x 256 filters x 9).
  EXPECT_EQ(with - yolo_parameter_count(spec), size_t(128 * 32 + 4 * 32 + 128 * 256 * 9));
}

namespace {

// Replays fixed detections, one list per call (image order of the list).
struct ScriptedDetector : Detector {
  std::vector<std::vector<Detection>> per_image;
  size_t next = 0;
  std::vector<Detection> detect(const cv::Mat&, const Frame&) override { return per_image.at(next++); }
  std::string name() const override { return "scripted"; }
};

// A Darknet split of black 100 x 50 px images, listed in order: (name, its
// labels; empty: no label file).
fs::path darknet_split(const std::string& name, const std::vector<std::pair<std::string, std::string>>& images) {
  const fs::path d = temp_dir(name);
  fs::create_directories(d / "images");
  fs::create_directories(d / "labels");
  std::string list;
  for (const auto& [n, labels] : images) {
    cv::imwrite((d / "images" / (n + ".png")).string(), cv::Mat(50, 100, CV_8UC3, cv::Scalar(0)));
    if (!labels.empty()) std::ofstream(d / "labels" / (n + ".txt")) << labels;
    list += "images/" + n + ".png\n";
  }
  std::ofstream(d / "valid.txt") << list;
  return d;
}

// A two-image split: image 0 (a.png) has `labels0`, image 1 none.
fs::path tiny_darknet_split(const std::string& name, const std::string& labels0) {
  return darknet_split(name, {{"a", labels0}, {"b", ""}});
}

}  // namespace

TEST(DetectorEvaluation, KnownCasesGiveKnownApPrecisionAndRecall) {
  // Box A: x 10-30, y 10-30; box B: x 60-80, y 20-40.
  const fs::path d = tiny_darknet_split("eval", "0 0.2 0.4 0.2 0.4\n0 0.7 0.6 0.2 0.4\n");
  const Detection A{cv::Rect(10, 10, 20, 20), 0, 0.9f}, B{cv::Rect(60, 20, 20, 20), 0, 0.8f};
  ScriptedDetector perfect;
  perfect.per_image = {{A, B}, {}};
  const DetectionEval p = evaluate_detector(perfect, d, "valid.txt", 1);
  EXPECT_DOUBLE_EQ(p.ap, 1.0);
  EXPECT_DOUBLE_EQ(p.precision, 1.0);
  EXPECT_DOUBLE_EQ(p.recall, 1.0);
  EXPECT_EQ(p.ground_truth, 2);
  // A false positive scored below both hits leaves AP at 1; at the threshold
  // it costs precision (2 of 3).
  ScriptedDetector extra;
  extra.per_image = {{A, B}, {{cv::Rect(0, 0, 10, 10), 0, 0.5f}}};
  const DetectionEval e = evaluate_detector(extra, d, "valid.txt", 1);
  EXPECT_DOUBLE_EQ(e.ap, 1.0);
  EXPECT_NEAR(e.precision, 2.0 / 3, 1e-12);
  // Only A found: recall 1/2, AP 1/2. A false positive scored above it: AP 1/4.
  ScriptedDetector half;
  half.per_image = {{A}, {}};
  EXPECT_DOUBLE_EQ(evaluate_detector(half, d, "valid.txt", 1).ap, 0.5);
  ScriptedDetector worse;
  worse.per_image = {{A, {cv::Rect(40, 0, 10, 10), 0, 0.95f}}, {}};
  EXPECT_DOUBLE_EQ(evaluate_detector(worse, d, "valid.txt", 1).ap, 0.25);
  // A wrong class matches nothing.
  ScriptedDetector wrong;
  wrong.per_image = {{{A.box, 1, 0.9f}}, {}};
  EXPECT_DOUBLE_EQ(evaluate_detector(wrong, d, "valid.txt", 2).ap, 0.0);
}

// eval-detector --iou: a box 4 px off the 20 x 20 label overlaps it by
// 16 x 20 / (2 x 400 - 320) = 2/3: a hit at 0.5 and 0.6, a miss and an FP at 0.75.
TEST(DetectorEvaluation, TheIouBoundDecidesWhatMatches) {
  const fs::path d = tiny_darknet_split("eval_iou", "0 0.2 0.4 0.2 0.4\n");
  ScriptedDetector s;
  for (const double iou : {0.5, 0.6, 0.75}) {
    s.next = 0;
    s.per_image = {{{cv::Rect(14, 10, 20, 20), 0, 0.9f}}, {}};
    const DetectionEval e = evaluate_detector(s, d, "valid.txt", 1, iou);
    EXPECT_DOUBLE_EQ(e.ap, iou < 2.0 / 3 ? 1.0 : 0.0) << iou;
    EXPECT_DOUBLE_EQ(e.precision, iou < 2.0 / 3 ? 1.0 : 0.0) << iou;
  }
}

// The AP interval resamples whole piles (SCENE_FRAME.png): pile 0's two
// frames are found, pile 1's are missed. Over all frames AP is 1/2; a
// resample of pile 0 twice gives 1, of pile 1 twice 0, so the interval
// spans 0-1. With both piles found it is 1-1.
TEST(DetectorEvaluation, ApIntervalResamplesWholePiles) {
  const std::string box = "0 0.2 0.4 0.2 0.4\n";
  const fs::path d = darknet_split("eval_piles", {{"000000_000000", box}, {"000000_000001", box},
                                                  {"000001_000000", box}, {"000001_000001", box}});
  const Detection A{cv::Rect(10, 10, 20, 20), 0, 0.9f};
  ScriptedDetector half;
  half.per_image = {{A}, {A}, {}, {}};
  const DetectionEval h = evaluate_detector(half, d, "valid.txt", 1);
  EXPECT_EQ(h.piles, 2);
  EXPECT_DOUBLE_EQ(h.ap, 0.5);
  EXPECT_DOUBLE_EQ(h.ap_lo, 0.0);
  EXPECT_DOUBLE_EQ(h.ap_hi, 1.0);
  ScriptedDetector all;
  all.per_image = {{A}, {A}, {A}, {A}};
  const DetectionEval a = evaluate_detector(all, d, "valid.txt", 1);
  EXPECT_DOUBLE_EQ(a.ap, 1.0);
  EXPECT_DOUBLE_EQ(a.ap_lo, 1.0);
  EXPECT_DOUBLE_EQ(a.ap_hi, 1.0);
}

TEST(DetectorEvaluation, DontCareBoxesAreNeitherHitsNorFalsePositives) {
  // Box A is ground truth; C (x 40-50, y 0-10) is a "don't care" box.
  const fs::path d = tiny_darknet_split("eval_dont_care", "0 0.2 0.4 0.2 0.4\n");
  fs::create_directories(d / "ignore");
  std::ofstream(d / "ignore/a.txt") << "0 0.45 0.1 0.1 0.2\n";
  const Detection A{cv::Rect(10, 10, 20, 20), 0, 0.9f}, C{cv::Rect(40, 0, 10, 10), 0, 0.95f};
  ScriptedDetector s;
  s.per_image = {{A, C}, {}};
  const DetectionEval e = evaluate_detector(s, d, "valid.txt", 1);
  EXPECT_DOUBLE_EQ(e.ap, 1.0);         // C above A costs nothing
  EXPECT_DOUBLE_EQ(e.ap_strict, 0.5);  // without the band it is an FP: AP 1/2
  EXPECT_DOUBLE_EQ(e.precision, 1.0);
  EXPECT_EQ(e.dont_care, 1);
  EXPECT_EQ(e.dont_care_matched, 1);
  // A don't-care box does not count as missed, and a second detection of
  // ground truth already matched is still an FP.
  ScriptedDetector twice;
  twice.per_image = {{A, {cv::Rect(11, 10, 20, 20), 0, 0.8f}}, {}};
  const DetectionEval t = evaluate_detector(twice, d, "valid.txt", 1);
  EXPECT_DOUBLE_EQ(t.recall, 1.0);
  EXPECT_DOUBLE_EQ(t.precision, 0.5);
}

TEST(DetectorEvaluation, BadDatasetsAreClearErrors) {
  ScriptedDetector none;
  none.per_image = {{}, {}};
  const auto message = [&](const fs::path& d, const std::string& list) {
    none.next = 0;
    try {
      evaluate_detector(none, d, list, 1);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message("/nonexistent/ds", "valid.txt").find("dataset folder not found"), std::string::npos);
  const fs::path bad = tiny_darknet_split("eval_bad", "0 0.2 1.4 0.2 0.4\n");
  const std::string m = message(bad, "valid.txt");
  EXPECT_NE(m.find("labels/a.txt:1"), std::string::npos) << m;
  EXPECT_NE(m.find("outside [0, 1]"), std::string::npos) << m;
  std::ofstream(bad / "empty.txt") << "";
  EXPECT_NE(message(bad, "empty.txt").find("lists no images"), std::string::npos);
  EXPECT_NE(message(bad, "missing.txt").find("image list not found"), std::string::npos);
}
