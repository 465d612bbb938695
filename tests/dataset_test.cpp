// Datasets: BOP read back matches the ground truth, field names and types
// are bop_toolkit's, resume and shards are byte-identical to a single run.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <set>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "bench/dataset/bop_reader.hpp"
#include "bench/dataset/coco_rle.hpp"
#include "bench/dataset/dataset_job.hpp"
#include "bench/experiments/render_job.hpp"
#include "bench/experiments/run_job.hpp"
#include "bench/experiments/sim_source.hpp"
#include "pipeline/encode/encode.hpp"
#include "pipeline/encode/floor.hpp"
#include "pipeline/pipeline.hpp"
#include "pipeline/sources/file_source.hpp"
#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"
#include "pipeline/types/rng.hpp"
#include "sim/scene/world.hpp"
#include "tests/scratch_dir.hpp"

using namespace binpick;
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

fs::path temp(const std::string& name) {
  const fs::path d = binpick::test::scratch_root("dataset_test") / name;
  fs::remove_all(d);
  return d;
}

// A small experiment: 6 hex rings with the committed Kinect v2 profile.
fs::path small_config() {
  static fs::path cfg;
  if (cfg.empty()) {
    cfg = temp("cfg") / "small.yaml";
    fs::create_directories(cfg.parent_path());
    std::ofstream(cfg) << "seed: 4\nobjects:\n  - model: " << BINPICK_SOURCE_DIR
                       << "/assets/objects/hex_ring\n    count: 6\nsensor: " << BINPICK_SOURCE_DIR
                       << "/assets/sensors/kinect_v2.yaml\ndataset:\n  valid_fraction: 0.5\n";
  }
  return cfg;
}

DatasetOptions options(const fs::path& out, int scenes, int frames) {
  DatasetOptions o;
  o.config = small_config();
  o.out = out;
  o.scenes = scenes;
  o.frames_per_scene = frames;
  o.progress = false;
  return o;
}

using binpick::test::files_under;

}  // namespace

TEST(Encode, Eq1AndFilterAreExact) {
  cv::Mat depth(2, 3, CV_32F), ir(2, 3, CV_32F);
  depth.at<float>(0, 0) = 600; depth.at<float>(0, 1) = 650; depth.at<float>(0, 2) = 700;
  depth.at<float>(1, 0) = 0;   depth.at<float>(1, 1) = 800; depth.at<float>(1, 2) = 625;
  ir.setTo(15000);
  ir.at<float>(1, 2) = 100;  // dark: background in ch3
  EncodeParams p{600, 700, 30000, 1500};
  cv::Mat e = encode_frame(depth, ir, p);
  EXPECT_EQ(e.at<cv::Vec3b>(0, 0)[0], 0);    // (600 - 600) / 100
  EXPECT_EQ(e.at<cv::Vec3b>(0, 1)[0], 128);  // 0.5 * 255 = 127.5 -> 128
  EXPECT_EQ(e.at<cv::Vec3b>(0, 2)[0], 255);
  EXPECT_EQ(e.at<cv::Vec3b>(1, 0)[0], 0);    // invalid depth
  EXPECT_EQ(e.at<cv::Vec3b>(0, 1)[1], 128);  // IR 15000 / 30000
  EXPECT_EQ(e.at<cv::Vec3b>(0, 1)[2], 128);  // foreground: ch3 = ch2
  EXPECT_EQ(e.at<cv::Vec3b>(1, 1)[2], 0);    // outside the working area
  EXPECT_EQ(e.at<cv::Vec3b>(1, 2)[2], 0);    // darker than the threshold
  // The filter at t keeps exactly the ch3 pixels with depth <= t.
  cv::Mat f = e.clone();
  depth_filter(f, depth, 650);
  for (int v = 0; v < 2; ++v)
    for (int u = 0; u < 3; ++u) {
      const float d = depth.at<float>(v, u);
      EXPECT_EQ(f.at<cv::Vec3b>(v, u)[2], d > 0 && d <= 650 ? e.at<cv::Vec3b>(v, u)[2] : 0) << u << "," << v;
      EXPECT_EQ(f.at<cv::Vec3b>(v, u)[0], e.at<cv::Vec3b>(v, u)[0]);  // ch1, ch2 untouched
    }
}

namespace {

// The depth a camera at T_cam_bin sees of the plane z = height over the
// floor's (x, y) extent: exact, whole pixels' rays (Embree-free).
void paint_plane(cv::Mat& depth, const CameraModel& cam, const Isometry3& T_cam_bin, double height,
                 const std::function<bool(double x, double y)>& where) {
  const Isometry3 T_bin_cam = T_cam_bin.inverse();
  for (int v = 0; v < depth.rows; ++v)
    for (int u = 0; u < depth.cols; ++u) {
      const Eigen::Vector2d xy = cam.pixel_to_normalized({u, v});
      const Eigen::Vector3d dir = T_bin_cam.linear() * Eigen::Vector3d(xy.x(), xy.y(), 1);
      const double z = (height - T_bin_cam.translation().z()) / dir.z();
      const Eigen::Vector3d f = T_bin_cam.translation() + z * dir;
      if (z > 0 && where(f.x(), f.y())) depth.at<float>(v, u) = static_cast<float>(z);
    }
}

// A camera straight down over the floor's centre, 690 mm up (the paper's cells).
Isometry3 camera_over_floor(double height_mm) {
  Isometry3 T_bin_cam = Isometry3::Identity();
  T_bin_cam.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  T_bin_cam.translation() = Eigen::Vector3d(0, 0, height_mm);
  return T_bin_cam.inverse();
}

FloorParams floor_260x200(const Isometry3& T_cam_bin) {
  FloorParams p;
  p.follow = true;
  p.T_cam_bin = T_cam_bin;
  p.half_x_mm = 130;
  p.half_y_mm = 100;
  return p;
}

}  // namespace

TEST(Floor, TheConfigsOwnFloorReadsNoShiftAndARaisedCameraItsHeight) {
  const CameraModel cam;
  const Isometry3 nominal = camera_over_floor(690);
  const FloorParams p = floor_260x200(nominal);
  const auto floor = [](double x, double y) { return std::abs(x) <= 130 && std::abs(y) <= 100; };
  for (const double raise : {0.0, 20.0, -17.0, 1.0}) {
    cv::Mat depth(cam.height, cam.width, CV_32F, cv::Scalar(0));
    paint_plane(depth, cam, camera_over_floor(690 + raise), 0, floor);
    const FloorShift s = measure_floor_shift(depth, cv::Mat(), cam, p);
    EXPECT_TRUE(s.measured) << raise;
    const double expected = raise == 1.0 ? 0.0 : raise;  // under min_shift_mm (2): the sensor's error, not the camera's
    EXPECT_EQ(s.shift_mm, expected);
    EXPECT_EQ(s.floor_pixels, s.pixels) << raise;  // the whole floor is floor
    EXPECT_GT(s.pixels, 10000);
    const EncodeParams e = shifted(EncodeParams{600, 710, 30000, 1500}, s);
    EXPECT_EQ(e.depth_min_mm, 600 + expected);
    EXPECT_EQ(e.depth_max_mm, 710 + expected);
  }
}

// A turned camera sees the floor as a slope: the shift is its mean over the
// floor's pixels. Rings lying on it, a layer 5 mm above, over most of it,
// and the Kinect's noise (whole mm) do not move it.
TEST(Floor, ATurnedCameraOverAPileReadsTheFloorsMeanShift) {
  const CameraModel cam;
  const Isometry3 nominal = camera_over_floor(690);
  const FloorParams p = floor_260x200(nominal);
  Isometry3 T_bin_cam = nominal.inverse();
  T_bin_cam.translation() += Eigen::Vector3d(8, -6, 14);
  T_bin_cam.linear() = T_bin_cam.linear() * Eigen::AngleAxisd(3 * M_PI / 180, Eigen::Vector3d(0.6, 0.8, 0)).toRotationMatrix();
  const Isometry3 moved = T_bin_cam.inverse();
  cv::Mat depth(cam.height, cam.width, CV_32F, cv::Scalar(0));
  paint_plane(depth, cam, moved, 0, [](double x, double y) { return std::abs(x) <= 130 && std::abs(y) <= 100; });
  // The expected shift, from the two cameras' floor depths at each pixel the config's sees the floor in.
  cv::Mat nominal_floor(depth.size(), CV_32F, cv::Scalar(0)), moved_floor(depth.size(), CV_32F, cv::Scalar(0));
  const auto inside = [](double x, double y) { return std::abs(x) <= 115 && std::abs(y) <= 85; };  // edge_mm 15
  paint_plane(nominal_floor, cam, nominal, 0, inside);
  paint_plane(moved_floor, cam, moved, 0, [](double, double) { return true; });
  double sum = 0;
  int n = 0;
  for (int v = 0; v < depth.rows; ++v)
    for (int u = 0; u < depth.cols; ++u)
      if (nominal_floor.at<float>(v, u) > 0) sum += moved_floor.at<float>(v, u) - nominal_floor.at<float>(v, u), ++n;
  const double expected = sum / n;
  ASSERT_GT(std::abs(expected - 14), 0.5);  // the turn matters
  // Rings: discs 45 mm across on a 50 mm grid, 5 mm above the floor (about 60 % of it).
  paint_plane(depth, cam, moved, 5, [](double x, double y) {
    const double gx = x - 50 * std::round(x / 50), gy = y - 50 * std::round(y / 50);
    return std::abs(x) <= 130 && std::abs(y) <= 100 && gx * gx + gy * gy <= 22.5 * 22.5;
  });
  PixelRng rng(11);
  for (int v = 0; v < depth.rows; ++v)
    for (int u = 0; u < depth.cols; ++u)
      if (float& d = depth.at<float>(v, u); d > 0) d = std::round(d + 1.3 * rng.normal());
  const FloorShift s = measure_floor_shift(depth, cv::Mat(), cam, p);
  ASSERT_TRUE(s.measured);
  EXPECT_NEAR(s.shift_mm, expected, 1.5);  // whole mm, from cells 1 mm bins wide
  EXPECT_LT(s.floor_pixels, 0.6 * s.pixels);  // the rings are not the floor
  EXPECT_GT(s.floor_pixels, 0.25 * s.pixels);
}

// The pipeline as a config with follow_floor sets it: the frame's floor,
// 20 mm deeper than the config's camera would see it, shifts the working
// area, and so the filter's levels (an empty bin: none finds anything, and
// the search ends one step past the shifted Depth_max).
TEST(Floor, APipelineThatFollowsTheFloorEncodesAndFiltersOverTheShiftedArea) {
  const fs::path cfg = temp("cfg_floor_pipeline") / "floor.yaml";
  fs::create_directories(cfg.parent_path());
  std::ofstream(cfg) << read_file(small_config()) << "encode:\n  follow_floor: true\n";
  const ExperimentSpec spec = load_experiment(cfg);
  const ExperimentModels models = load_models(spec);
  const PipelineParams pp = pipeline_params_for(spec, {});
  ASSERT_TRUE(pp.floor.follow);
  const Pipeline pipe(models.models, make_detector("geometric", models, pp.encode, false, nullptr), pp);
  Frame f;
  f.camera = spec.sensor.camera;
  f.depth_mm = cv::Mat(f.camera.height, f.camera.width, CV_32F, cv::Scalar(0));
  f.ir = cv::Mat(f.depth_mm.size(), CV_32F, cv::Scalar(1000));  // the bin: darker than Eq. 2's threshold
  Isometry3 T_world_cam = experiment_T_world_cam(spec);
  T_world_cam.translation().z() += 20;
  paint_plane(f.depth_mm, f.camera, T_world_cam.inverse(), 0, [&](double x, double y) {
    return std::abs(x) <= spec.bin.inner_x_mm / 2 && std::abs(y) <= spec.bin.inner_y_mm / 2;
  });
  const PipelineResult r = pipe.detect(f);
  EXPECT_TRUE(r.floor.measured);
  EXPECT_EQ(r.floor.shift_mm, 20);
  EXPECT_EQ(r.encode.depth_min_mm, pp.encode.depth_min_mm + 20);
  EXPECT_EQ(r.encode.depth_max_mm, pp.encode.depth_max_mm + 20);
  EXPECT_FALSE(r.filter.found);
  EXPECT_EQ(r.filter.t_mm, pp.encode.depth_max_mm + 20 + 1);
  // Off (the config without the key): the config's area.
  PipelineParams off = pp;
  off.floor.follow = false;
  const PipelineResult r0 = Pipeline(models.models, make_detector("geometric", models, off.encode, false, nullptr), off).detect(f);
  EXPECT_FALSE(r0.floor.measured);
  EXPECT_EQ(r0.filter.t_mm, pp.encode.depth_max_mm + 1);
}

// Eq. 2 removes the bin by its darkness; a tote brighter than the config's
// passes its threshold. With ir_over_floor (1.1) the threshold stays that x
// the floor's median IR, and where the floor is darker than that, the config's.
TEST(Floor, IrOverFloorRaisesEq2sThresholdAboveABrightFloor) {
  const CameraModel cam;
  FloorParams p = floor_260x200(camera_over_floor(690));
  p.ir_over_floor = 1.1;  // encode: ir_over_floor: 1.1 (off by default)
  cv::Mat depth(cam.height, cam.width, CV_32F, cv::Scalar(0));
  paint_plane(depth, cam, camera_over_floor(690), 0, [](double x, double y) { return std::abs(x) <= 130 && std::abs(y) <= 100; });
  const EncodeParams config{600, 710, 30000, 14000};
  for (const float floor_ir : {15000.f, 12000.f}) {
    const cv::Mat ir(depth.size(), CV_32F, cv::Scalar(floor_ir));
    const FloorShift s = measure_floor_shift(depth, ir, cam, p);
    ASSERT_TRUE(s.measured);
    EXPECT_EQ(s.floor_ir, floor_ir);
    EXPECT_FLOAT_EQ(s.ir_threshold_min, 1.1 * floor_ir);
    const EncodeParams e = shifted(config, s);
    EXPECT_FLOAT_EQ(e.ir_threshold, floor_ir > 14000 / 1.1 ? 1.1 * floor_ir : 14000) << floor_ir;
    // In ch3 the floor is background either way.
    cv::Mat ch3;
    cv::extractChannel(encode_frame(depth, ir, e), ch3, 2);
    EXPECT_EQ(cv::countNonZero(ch3), 0) << floor_ir;
  }
  // Without IR, or off: the config's threshold (the floor's IR still read).
  const FloorShift no_ir = measure_floor_shift(depth, cv::Mat(), cam, p);
  EXPECT_EQ(no_ir.floor_ir, 0);
  EXPECT_EQ(shifted(config, no_ir).ir_threshold, 14000);
  p.ir_over_floor = 0;
  const FloorShift off = measure_floor_shift(depth, cv::Mat(depth.size(), CV_32F, cv::Scalar(15000)), cam, p);
  EXPECT_EQ(off.floor_ir, 15000);
  EXPECT_EQ(shifted(config, off).ir_threshold, 14000);
}

TEST(Floor, NoFloorInViewOrFollowingOffKeepsTheConfigsWorkingArea) {
  const CameraModel cam;
  const FloorParams p = floor_260x200(camera_over_floor(690));
  const cv::Mat none(cam.height, cam.width, CV_32F, cv::Scalar(0));
  FloorShift s = measure_floor_shift(none, cv::Mat(), cam, p);
  EXPECT_FALSE(s.measured);
  EXPECT_EQ(s.shift_mm, 0);
  cv::Mat depth = none.clone();
  paint_plane(depth, cam, camera_over_floor(710), 0, [](double, double) { return true; });
  FloorParams off = p;
  off.follow = false;
  s = measure_floor_shift(depth, cv::Mat(), cam, off);
  EXPECT_FALSE(s.measured);
  EXPECT_EQ(s.shift_mm, 0);
  // Depth 100 mm off the floor (the bin's wall tops, a hand) is not read as floor.
  depth.setTo(590);
  EXPECT_FALSE(measure_floor_shift(depth, cv::Mat(), cam, p).measured);
  FloorParams bad = p;
  bad.half_x_mm = 10;  // under edge_mm
  try {
    measure_floor_shift(depth, cv::Mat(), cam, bad);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("half sizes"), std::string::npos) << e.what();
  }
}

TEST(CocoRle, KnownAnswerAndRoundTrip) {
  cv::Mat m(3, 3, CV_8U, cv::Scalar(0));
  m.at<uchar>(1, 1) = 255;
  EXPECT_EQ(rle_counts(m), (std::vector<uint32_t>{4, 1, 4}));
  EXPECT_EQ(rle_to_string({4, 1, 4}), "414");
  cv::Mat big(60, 80, CV_8U, cv::Scalar(0));
  cv::circle(big, {40, 30}, 20, cv::Scalar(255), -1);
  cv::circle(big, {40, 30}, 8, cv::Scalar(0), -1);
  const auto counts = rle_counts(big);
  EXPECT_EQ(rle_from_string(rle_to_string(counts)), counts);
  EXPECT_EQ(cv::norm(rle_decode(counts, 60, 80), big, cv::NORM_INF), 0.0);
}

TEST(Dataset, BopReadBackMatchesGroundTruth) {
  const fs::path out = temp("bop");
  run_dataset(options(out, 1, 2));
  // Rebuild frame 1 of scene 0 in memory exactly as the dataset did.
  const ExperimentSpec spec = load_experiment(small_config());
  const ExperimentModels models = load_models(spec);
  const uint64_t scene_seed = mix_seed(spec.seed, 0);
  physics::Pile pile(spec.bin, spec.physics, models.models);
  pile.drop(models.drop_order, scene_seed);
  const sensor::ToFSensor tof(spec.sensor);
  scene::SimWorld world(pile, tof, experiment_T_world_cam(spec), spec.bin_ir_albedo);
  const scene::RenderedFrame f0 = world.render(mix_seed(scene_seed, 1));
  const json rec0 = json::parse(read_file(out / ".binpick/frames/000000_000000.json"));
  pile.remove(rec0["next_pick"].get<int>());
  const scene::RenderedFrame f1 = world.render(mix_seed(scene_seed, 2));

  const BopFrame b = read_bop_frame(out / "train_pbr/000000", 1);
  EXPECT_TRUE(b.K.isApprox(spec.sensor.camera.K()));
  ASSERT_EQ(b.objects.size(), f1.gt.objects.size());
  EXPECT_EQ(b.objects.size(), 5u);  // one ring was picked
  for (size_t i = 0; i < b.objects.size(); ++i) {
    const auto& g = f1.gt.objects[i];
    EXPECT_EQ(b.objects[i].obj_id, 1);
    EXPECT_TRUE(b.objects[i].R_cam_obj.isApprox(g.T_cam_obj.linear(), 1e-12));
    EXPECT_TRUE(b.objects[i].t_cam_obj_mm.isApprox(g.T_cam_obj.translation(), 1e-12));
    EXPECT_EQ(b.objects[i].px_count_visib, g.px_count_visib);
    EXPECT_EQ(b.objects[i].px_count_all, g.px_count_all);
    EXPECT_EQ(b.objects[i].bbox_visib, g.bbox_visib);
    EXPECT_EQ(cv::norm(b.objects[i].mask_visib, g.mask_visib, cv::NORM_INF), 0.0);
  }
  // Depth in 0.1 mm steps: the sensor's 1 mm quantization survives exactly.
  EXPECT_LE(cv::norm(b.depth_mm, f1.sensor.frame.depth_mm, cv::NORM_INF), 1e-3);
  EXPECT_LE(cv::norm(b.ir, f1.sensor.frame.ir, cv::NORM_INF), 0.5);
}

TEST(Dataset, FieldNamesAndTypesAreBopToolkits) {
  const fs::path out = temp("fields");
  run_dataset(options(out, 1, 1));
  const json cam = json::parse(read_file(out / "camera.json"));
  for (const char* k : {"cx", "cy", "depth_scale", "fx", "fy"}) EXPECT_TRUE(cam[k].is_number_float()) << k;
  EXPECT_TRUE(cam["width"].is_number_integer());
  EXPECT_TRUE(cam["height"].is_number_integer());
  const fs::path sd = out / "train_pbr/000000";
  const json sc = json::parse(read_file(sd / "scene_camera.json"));
  ASSERT_TRUE(sc.contains("0"));  // image ids as string keys
  EXPECT_EQ(sc["0"]["cam_K"].size(), 9u);
  EXPECT_DOUBLE_EQ(sc["0"]["depth_scale"].get<double>(), 0.1);
  EXPECT_EQ(sc["0"]["cam_R_w2c"].size(), 9u);
  const json gt = json::parse(read_file(sd / "scene_gt.json"));
  for (const auto& e : gt["0"]) {
    EXPECT_EQ(e["cam_R_m2c"].size(), 9u);
    EXPECT_EQ(e["cam_t_m2c"].size(), 3u);
    EXPECT_TRUE(e["obj_id"].is_number_integer());
  }
  const json info = json::parse(read_file(sd / "scene_gt_info.json"));
  for (const auto& e : info["0"]) {
    for (const char* k : {"px_count_all", "px_count_valid", "px_count_visib"}) EXPECT_TRUE(e[k].is_number_integer()) << k;
    EXPECT_TRUE(e["visib_fract"].is_number());
    EXPECT_EQ(e["bbox_obj"].size(), 4u);
    EXPECT_TRUE(e["bbox_visib"][0].is_number_integer());
  }
  const json mi = json::parse(read_file(out / "models/models_info.json"));
  for (const char* k : {"diameter", "min_x", "min_y", "min_z", "size_x", "size_y", "size_z"}) EXPECT_TRUE(mi["1"][k].is_number()) << k;
  EXPECT_EQ(mi["1"]["symmetries_discrete"].size(), 11u);
  EXPECT_EQ(mi["1"]["symmetries_discrete"][0].size(), 16u);
  EXPECT_TRUE(fs::exists(out / "models/obj_000001.ply"));
  const json tg = json::parse(read_file(out / "test_targets_bop19.json"));
  ASSERT_EQ(tg.size(), 1u);  // one image, one object
  for (const char* k : {"im_id", "inst_count", "obj_id", "scene_id"}) EXPECT_TRUE(tg[0][k].is_number_integer()) << k;
  const cv::Mat d = cv::imread((sd / "depth/000000.png").string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(d.type(), CV_16U);
  EXPECT_EQ(cv::imread((sd / "ir/000000.png").string(), cv::IMREAD_UNCHANGED).type(), CV_16U);
  EXPECT_EQ(cv::imread((sd / "mask_visib/000000_000000.png").string(), cv::IMREAD_UNCHANGED).type(), CV_8U);
  const json coco = json::parse(read_file(out / "coco/instances_train_pbr.json"));
  ASSERT_FALSE(coco["annotations"].empty());
  const auto& a = coco["annotations"][0];
  for (const char* k : {"id", "image_id", "category_id", "bbox", "area", "iscrowd", "segmentation"})
    EXPECT_TRUE(a.contains(k)) << k;
  EXPECT_TRUE(a["segmentation"]["counts"].is_string());
  // Darknet: the working-area crop and its depth-filtered variants, whose
  // labels are a subset of the unfiltered image's (the filter only hides).
  const cv::Rect roi = bin_roi(load_experiment(small_config()));
  EXPECT_EQ(read_file(out / "darknet/roi.txt"), std::to_string(roi.x) + " " + std::to_string(roi.y) + " " +
                                                    std::to_string(roi.width) + " " + std::to_string(roi.height) + "\n");
  const cv::Mat crop = cv::imread((out / "darknet/images/000000_000000.png").string());
  EXPECT_EQ(crop.size(), roi.size());
  const auto lines = [](const fs::path& p) {
    std::ifstream in(p);
    std::vector<std::string> v;
    for (std::string l; std::getline(in, l);) v.push_back(l);
    return v;
  };
  for (const char* variant : {"_t1", "_t2"}) {
    const auto base = lines(out / "darknet/labels/000000_000000.txt");
    for (const auto& l : lines(out / ("darknet/labels/000000_000000" + std::string(variant) + ".txt")))
      EXPECT_NE(std::find(base.begin(), base.end(), l), base.end()) << variant << ": " << l;
  }
  EXPECT_NE((read_file(out / "darknet/train.txt") + read_file(out / "darknet/valid.txt")).find("images/000000_000000_t2.png"),
            std::string::npos);
  // Darknet labels: class cx cy w h, normalized.
  std::ifstream labels(out / "darknet/labels/000000_000000.txt");
  int cls;
  double cx, cy, w, h;
  int n = 0;
  while (labels >> cls >> cx >> cy >> w >> h) {
    ++n;
    EXPECT_EQ(cls, 0);
    for (double x : {cx, cy, w, h}) {
      EXPECT_GE(x, 0.0);
      EXPECT_LE(x, 1.0);
    }
  }
  EXPECT_GT(n, 0);
}

// "Don't care" boxes (darknet/ignore/): with labels needing 95 % visibility
// and a band of 0.25, a ring 70-95 % visible goes to ignore/, never to
// labels/; a labelled ring is at least 95 % visible; no box is in both.
TEST(Dataset, DontCareBoxesAreTheRingsJustShortOfTheLabel) {
  const fs::path cfg = temp("cfg_dont_care") / "dc.yaml", out = temp("dont_care");
  fs::create_directories(cfg.parent_path());
  std::ofstream(cfg) << "seed: 5\nobjects:\n  - model: " << BINPICK_SOURCE_DIR
                     << "/assets/objects/hex_ring\n    count: 14\nsensor: " << BINPICK_SOURCE_DIR
                     << "/assets/sensors/kinect_v2.yaml\ndataset:\n  min_visib_fract: 0.95\n  dont_care_band: 0.25\n"
                        "  filter_variants: 0\n";
  DatasetOptions o = options(out, 1, 1);
  o.config = cfg;
  run_dataset(o);
  const cv::Rect roi = bin_roi(load_experiment(cfg));
  const auto lines = [](const fs::path& p) {
    std::ifstream in(p);
    std::set<std::string> v;
    for (std::string l; std::getline(in, l);) v.insert(l);
    return v;
  };
  const std::set<std::string> labels = lines(out / "darknet/labels/000000_000000.txt"),
                              ignore = lines(out / "darknet/ignore/000000_000000.txt");
  const json info = json::parse(read_file(out / "train_pbr/000000/scene_gt_info.json"))["0"];
  int in_band = 0, labelled = 0;
  for (const auto& e : info) {
    const cv::Rect b(e["bbox_visib"][0], e["bbox_visib"][1], e["bbox_visib"][2], e["bbox_visib"][3]);
    const cv::Rect c = b & roi;
    char line[160];
    std::snprintf(line, sizeof(line), "0 %.6f %.6f %.6f %.6f", (c.x - roi.x + c.width / 2.0) / roi.width,
                  (c.y - roi.y + c.height / 2.0) / roi.height, double(c.width) / roi.width,
                  double(c.height) / roi.height);
    const double visib = e["visib_fract"];
    const bool in_labels = labels.count(line), in_ignore = ignore.count(line);
    EXPECT_FALSE(in_labels && in_ignore) << line;
    if (in_labels) {
      EXPECT_GE(visib, 0.95) << line;
    }
    if (in_ignore) {
      EXPECT_GE(visib, 0.70) << line;
    }
    if (visib < 0.70) {
      EXPECT_FALSE(in_labels || in_ignore) << line;
    }
    in_band += in_ignore && visib < 0.95;
    labelled += in_labels;
  }
  EXPECT_GT(in_band, 0);  // the pile has rings in the band
  EXPECT_GT(labelled, 0);
  EXPECT_EQ(labels.size(), static_cast<size_t>(labelled));  // every label line is one of the rings
}

// test_targets_bop19.json, as bop_toolkit's enumerate_test_targets.py
// makes it: per image, the instances at least 10 % visible. 14 rings in an
// 80 mm bin bury some of them below that.
TEST(Dataset, TargetsAreTheInstancesAtLeastTenPercentVisible) {
  const fs::path cfg = temp("cfg_deep") / "deep.yaml", out = temp("deep");
  fs::create_directories(cfg.parent_path());
  std::ofstream(cfg) << "seed: 5\nbin:\n  inner_size_mm: [80, 80]\nobjects:\n  - model: " << BINPICK_SOURCE_DIR
                     << "/assets/objects/hex_ring\n    count: 14\nsensor: " << BINPICK_SOURCE_DIR
                     << "/assets/sensors/kinect_v2.yaml\n";
  DatasetOptions o = options(out, 1, 2);
  o.config = cfg;
  o.coco = o.darknet = false;
  run_dataset(o);
  const json targets = json::parse(read_file(out / "test_targets_bop19.json"));
  const json info = json::parse(read_file(out / "train_pbr/000000/scene_gt_info.json"));
  ASSERT_EQ(targets.size(), 2u);
  int buried = 0;
  for (int im = 0; im < 2; ++im) {
    int visible = 0;
    for (const auto& e : info[std::to_string(im)]) visible += e["visib_fract"].get<double>() >= 0.1;
    buried += static_cast<int>(info[std::to_string(im)].size()) - visible;
    EXPECT_EQ(targets[im], json({{"im_id", im}, {"inst_count", visible}, {"obj_id", 1}, {"scene_id", 0}}));
  }
  EXPECT_GT(buried, 0);
}

TEST(Dataset, ResumeAfterAnInterruptionIsByteIdentical) {
  const fs::path full = temp("full"), cut = temp("cut");
  run_dataset(options(full, 2, 2));
  run_dataset(options(cut, 2, 2));
  // Undo what a kill during scene 1, frame 1 would not have finished: its
  // record (written last) and the cross-scene files, plus a stray temp file.
  fs::remove(cut / ".binpick/frames/000001_000001.json");
  fs::remove(cut / "coco/instances_train_pbr.json");
  fs::remove(cut / "darknet/train.txt");
  std::ofstream(cut / "train_pbr/000001/.scene_gt.json.999.tmp") << "half";
  DatasetOptions again = options(cut, 2, 2);
  EXPECT_THROW(run_dataset(again), Error);  // refuses to overwrite without --resume
  again.resume = true;
  const DatasetReport r = run_dataset(again);
  EXPECT_EQ(r.frames_written, 1);
  EXPECT_EQ(r.frames_skipped, 3);
  EXPECT_EQ(files_under(cut), files_under(full));
}

// Killed after a scene's last record but before its scene_*.json were
// rewritten: they hold every frame but the last, and --resume completes them.
TEST(Dataset, ResumeCompletesSceneFilesOneFrameBehindTheRecords) {
  const fs::path full = temp("full_behind"), cut = temp("behind");
  run_dataset(options(full, 2, 2));
  run_dataset(options(cut, 2, 2));
  for (const char* name : {"scene_camera.json", "scene_gt.json", "scene_gt_info.json", "scene_gt_binpick.json"}) {
    const fs::path p = cut / "train_pbr/000001" / name;
    json j = json::parse(read_file(p));
    ASSERT_EQ(j.erase("1"), 1u) << p;
    std::ofstream(p) << j.dump(1) << "\n";
  }
  DatasetOptions again = options(cut, 2, 2);
  again.resume = true;
  const DatasetReport r = run_dataset(again);
  EXPECT_EQ(r.frames_written, 0);
  EXPECT_TRUE(files_under(cut) == files_under(full));
}

// --still: every frame of a scene shows the unchanged pile, each with its
// own sensor noise (the frame seeds of a pick sequence), as a camera
// records a still bin.
TEST(Dataset, StillFramesShowTheUnchangedPileWithItsOwnNoise) {
  const fs::path out = temp("still");
  DatasetOptions o = options(out, 1, 3);
  o.still = true;
  run_dataset(o);
  // Scene 0 as binpick noise --source sim: renders it: the pile dropped
  // once, rendered again and again.
  const ExperimentSpec spec = load_experiment(small_config());
  const ExperimentModels models = load_models(spec);
  SimSource src(spec, models, 1, 1);
  src.start_scene(0);
  const BopFrame b0 = read_bop_frame(out / "train_pbr/000000", 0);
  for (int im = 0; im < 3; ++im) {
    const scene::RenderedFrame f = src.render(mix_seed(src.scene_seed(), static_cast<uint64_t>(im) + 1));
    const BopFrame b = read_bop_frame(out / "train_pbr/000000", im);
    ASSERT_EQ(b.objects.size(), 6u) << "image " << im;  // nothing picked
    for (size_t i = 0; i < b.objects.size(); ++i) {
      EXPECT_EQ(b.objects[i].R_cam_obj, b0.objects[i].R_cam_obj);
      EXPECT_EQ(b.objects[i].t_cam_obj_mm, b0.objects[i].t_cam_obj_mm);
      EXPECT_EQ(cv::norm(b.objects[i].mask_visib, b0.objects[i].mask_visib, cv::NORM_INF), 0.0);
    }
    EXPECT_LE(cv::norm(b.depth_mm, f.sensor.frame.depth_mm, cv::NORM_INF), 1e-3) << "image " << im;
    if (im > 0) {
      EXPECT_GT(cv::norm(b.depth_mm, b0.depth_mm, cv::NORM_L1), 0.0) << "image " << im;
    }
  }
  EXPECT_EQ(json::parse(read_file(out / ".binpick/dataset.json"))["still"], true);
  // The same folder is not resumed as a pick sequence.
  DatasetOptions other = options(out, 1, 3);
  other.resume = true;
  EXPECT_THROW(run_dataset(other), Error);
}

TEST(Dataset, UnionOfTwoShardsEqualsASingleRun) {
  const fs::path single = temp("single"), shared = temp("shared"), a = temp("shard_a"), b = temp("shard_b");
  run_dataset(options(single, 3, 1));
  // Two shards into one folder: the second to finish writes the cross-scene files.
  for (int i = 0; i < 2; ++i) {
    DatasetOptions o = options(shared, 3, 1);
    o.shard_index = i;
    o.shard_count = 2;
    run_dataset(o);
  }
  EXPECT_EQ(files_under(shared), files_under(single));
  // Two shards on different machines, copied together, completed by --resume.
  for (int i = 0; i < 2; ++i) {
    DatasetOptions o = options(i == 0 ? a : b, 3, 1);
    o.shard_index = i;
    o.shard_count = 2;
    const DatasetReport r = run_dataset(o);
    EXPECT_FALSE(r.finalized);
    EXPECT_EQ(r.scenes_in_shard, i == 0 ? 2 : 1);
  }
  fs::copy(b, a, fs::copy_options::recursive | fs::copy_options::skip_existing);
  DatasetOptions o = options(a, 3, 1);
  o.resume = true;
  const DatasetReport r = run_dataset(o);
  EXPECT_EQ(r.frames_written, 0);
  EXPECT_TRUE(r.finalized);
  EXPECT_EQ(files_under(a), files_under(single));
}

// Scenes written side by side (--jobs; the default is one per core) give
// the same bytes as one at a time: each scene comes from its own seed, and
// each has its own Bullet world and Embree scene. Along pick sequences of
// uneven length (a pile can empty early) and as still frames.
TEST(Dataset, ScenesSideBySideWriteTheSameBytes) {
  const fs::path one = temp("jobs_1"), three = temp("jobs_3"), still_one = temp("still_1"), still_two = temp("still_2");
  DatasetOptions o = options(one, 4, 3);
  o.jobs = 1;
  EXPECT_EQ(run_dataset(o).jobs, 1);
  o = options(three, 4, 3);
  o.jobs = 3;
  const DatasetReport r = run_dataset(o);
  EXPECT_EQ(r.jobs, 3);
  EXPECT_EQ(r.frames_written, 12);
  EXPECT_EQ(files_under(three), files_under(one));
  o = options(still_one, 2, 2);
  o.still = true, o.jobs = 1;
  run_dataset(o);
  o = options(still_two, 2, 2);
  o.still = true, o.jobs = 8;  // more jobs than scenes: one per scene
  EXPECT_EQ(run_dataset(o).jobs, 2);
  EXPECT_EQ(files_under(still_two), files_under(still_one));
  o = options(temp("jobs_bad"), 1, 1);
  o.jobs = -1;
  EXPECT_THROW(run_dataset(o), Error);
  EXPECT_FALSE(fs::exists(o.out));
}

// randomize: each scene draws its camera, albedos and noise from
// its own seed. The piles are the config's own (the draws have a stream of
// their own), and the ground truth is in the moved camera: every ring's
// world pose, from either set's camera and scene_gt, is the same. The
// crop and the encoder's range stay the config's, and the bytes are the
// same whatever --jobs is.
TEST(Dataset, RandomizedScenesKeepTheirPilesAndTheirTruth) {
  const fs::path cfg = temp("cfg_randomized") / "randomized.yaml";
  fs::create_directories(cfg.parent_path());
  const std::string randomize =
      "randomize:\n  camera_offset_mm: [20, 20, 30]\n  camera_tilt_deg: 3\n  camera_roll_deg: 5\n"
      "  object_albedo_frac: 0.3\n  bin_albedo_frac: 0.3\n  noise_scale: [0.7, 1.5]\n";
  std::ofstream(cfg) << read_file(small_config()) << randomize;
  const fs::path nominal = temp("nominal"), moved = temp("moved"), moved2 = temp("moved_jobs2");
  run_dataset(options(nominal, 3, 2));
  DatasetOptions o = options(moved, 3, 2);
  o.config = cfg;
  o.jobs = 1;
  run_dataset(o);
  const ExperimentSpec spec = load_experiment(cfg);
  const RandomizeSpec& r = spec.randomize;
  ASSERT_TRUE(r.any());
  std::set<double> heights;
  for (int s = 0; s < 3; ++s) {
    const fs::path sd = fs::path("train_pbr") / ("00000" + std::to_string(s));
    const json cam_n = json::parse(read_file(nominal / sd / "scene_camera.json")),
               cam_m = json::parse(read_file(moved / sd / "scene_camera.json"));
    const json gt_n = json::parse(read_file(nominal / sd / "scene_gt.json")),
               gt_m = json::parse(read_file(moved / sd / "scene_gt.json"));
    const SceneLook look = scene_look(spec, 1, mix_seed(spec.seed, static_cast<uint64_t>(s)));
    const json& drawn = cam_m["0"]["binpick_randomized"];
    EXPECT_FALSE(cam_n["0"].contains("binpick_randomized"));
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(drawn["camera_offset_mm"][k].get<double>(), look.camera_offset_mm[k]);
      EXPECT_LE(std::abs(look.camera_offset_mm[k]), r.camera_offset_mm[k]);
    }
    EXPECT_LE(std::abs(look.camera_rotation_deg.x()), 3.0);
    EXPECT_LE(std::abs(look.camera_rotation_deg.z()), 5.0);
    EXPECT_NEAR(look.model_albedo_scale.at(0), 1.0, 0.3);
    EXPECT_GE(look.noise_scale, 0.7);
    EXPECT_LE(look.noise_scale, 1.5);
    EXPECT_EQ(drawn["noise_scale"].get<double>(), look.noise_scale);
    heights.insert(look.T_world_cam.translation().z());
    for (const auto& [im, c] : cam_m.items()) {
      const auto T_world_cam = [](const json& c) {
        Isometry3 T_cam_world = Isometry3::Identity();
        for (int i = 0; i < 3; ++i) {
          T_cam_world.translation()[i] = c["cam_t_w2c"][i].get<double>();
          for (int j = 0; j < 3; ++j) T_cam_world.linear()(i, j) = c["cam_R_w2c"][3 * i + j].get<double>();
        }
        return Isometry3(T_cam_world.inverse());
      };
      const Isometry3 T_wc_m = T_world_cam(c), T_wc_n = T_world_cam(cam_n[im]);
      EXPECT_TRUE(T_wc_m.isApprox(look.T_world_cam, 1e-9)) << "scene " << s << " image " << im;
      EXPECT_GT((T_wc_m.translation() - T_wc_n.translation()).norm(), 0.1);
      // These piles pick the same rings; others need not (a pick is a ring topmost in the moved camera's view).
      ASSERT_EQ(gt_m[im].size(), gt_n[im].size()) << "scene " << s << " image " << im;
      for (size_t g = 0; g < gt_m[im].size(); ++g) {
        const auto T_cam_obj = [](const json& o) {
          Isometry3 T = Isometry3::Identity();
          for (int i = 0; i < 3; ++i) {
            T.translation()[i] = o["cam_t_m2c"][i].get<double>();
            for (int j = 0; j < 3; ++j) T.linear()(i, j) = o["cam_R_m2c"][3 * i + j].get<double>();
          }
          return T;
        };
        const Isometry3 W_m = T_wc_m * T_cam_obj(gt_m[im][g]), W_n = T_wc_n * T_cam_obj(gt_n[im][g]);
        EXPECT_LT((W_m.translation() - W_n.translation()).norm(), 1e-6) << "scene " << s << " ring " << g;
        EXPECT_LT((W_m.linear() - W_n.linear()).norm(), 1e-9) << "scene " << s << " ring " << g;
      }
    }
  }
  EXPECT_EQ(heights.size(), 3u);  // each scene its own camera
  // The crop is the config's: the same roi.txt and image size.
  EXPECT_EQ(read_file(moved / "darknet/roi.txt"), read_file(nominal / "darknet/roi.txt"));
  const cv::Mat a = cv::imread((nominal / "darknet/images/000000_000000.png").string()),
                b = cv::imread((moved / "darknet/images/000000_000000.png").string());
  EXPECT_EQ(a.size(), b.size());
  EXPECT_GT(cv::norm(a, b, cv::NORM_L1), 0.0);
  // Side by side, the same bytes.
  o.out = moved2;
  o.jobs = 2;
  run_dataset(o);
  EXPECT_EQ(files_under(moved2), files_under(moved));
  // Unset, nothing is drawn: the config's camera and albedos exactly.
  const ExperimentSpec plain = load_experiment(small_config());
  const SceneLook l = scene_look(plain, 1, 12345);
  EXPECT_TRUE(l.T_world_cam.isApprox(experiment_T_world_cam(plain), 0));
  EXPECT_EQ(l.noise_scale, 1.0);
  EXPECT_EQ(l.bin_ir_albedo, plain.bin_ir_albedo);
  EXPECT_EQ(l.model_albedo_scale, std::vector<double>{1.0});
}

// A randomized albedo is the IR's: with every sensor effect off, IR is
// albedo x cos / r^2, so each pixel's IR scales by its surface's factor.
TEST(Dataset, RandomizedAlbedosScaleTheIrOfTheirSurfaces) {
  const ExperimentSpec spec = load_experiment(small_config());
  const ExperimentModels models = load_models(spec);
  SimSource src(spec, models, 1, 1);
  src.start_scene(0);
  const sensor::ToFSensor exact(sensor::ToFParams::exact());
  const Isometry3 T_world_cam = experiment_T_world_cam(spec);
  scene::SimWorld plain(src.pile(), exact, T_world_cam, 0.3);
  scene::SimWorld scaled(src.pile(), exact, T_world_cam, 0.3 * 0.8, {1.25});
  const scene::RenderedFrame f0 = plain.render(1), f1 = scaled.render(1);
  int objects = 0, bin = 0;
  for (int v = 0; v < f0.sensor.ids.rows; ++v)
    for (int u = 0; u < f0.sensor.ids.cols; ++u) {
      const float a = f0.sensor.frame.ir.at<float>(v, u), b = f1.sensor.frame.ir.at<float>(v, u);
      const int id = f0.sensor.ids.at<int>(v, u);
      if (a <= 0) continue;
      const double expected = id >= 0 ? 0.55 * 1.25 / 0.55 : 0.8;  // the ring's albedo 0.55 x 1.25 stays under 1
      EXPECT_NEAR(b / a, expected, 1e-5) << u << "," << v;
      (id >= 0 ? objects : bin)++;
    }
  EXPECT_GT(objects, 1000);
  EXPECT_GT(bin, 10000);
  EXPECT_THROW(scene::SimWorld(src.pile(), exact, T_world_cam, 0.3, {1.0, 1.0}), Error);  // one per model
}

// encode: follow_floor: each frame's images are encoded over the working
// area shifted by the floor its depth shows, which scene_camera records;
// for a camera moved up or down that is its height's change.
TEST(Dataset, FollowingTheFloorEncodesEachFrameOverItsShiftedWorkingArea) {
  const fs::path cfg = temp("cfg_floor") / "floor.yaml";
  fs::create_directories(cfg.parent_path());
  std::ofstream(cfg) << read_file(small_config()) << "randomize:\n  camera_offset_mm: [0, 0, 30]\nencode:\n  follow_floor: true\n";
  const ExperimentSpec spec = load_experiment(cfg);
  ASSERT_TRUE(spec.encode_follow_floor);
  EXPECT_NE(experiment_to_json(spec).find("\"follow_floor\":true"), std::string::npos);
  EXPECT_EQ(experiment_to_json(load_experiment(small_config())).find("follow_floor"), std::string::npos);
  // ir_over_floor reads the floor that follow_floor finds: alone it is a clear error.
  const fs::path bad = temp("cfg_floor_bad") / "bad.yaml";
  fs::create_directories(bad.parent_path());
  std::ofstream(bad) << read_file(small_config()) << "encode:\n  ir_over_floor: 1.1\n";
  try {
    load_experiment(bad);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("encode.ir_over_floor"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("follow_floor: true"), std::string::npos) << e.what();
  }
  std::ofstream(bad) << read_file(small_config()) << "encode:\n  follow_floor: true\n  ir_over_floor: 1.1\n";
  EXPECT_NE(experiment_to_json(load_experiment(bad)).find("\"ir_over_floor\":1.1"), std::string::npos);
  EXPECT_EQ(floor_params_for(load_experiment(bad)).ir_over_floor, 1.1);
  const fs::path out = temp("floor");
  DatasetOptions o = options(out, 3, 1);
  o.config = cfg;
  run_dataset(o);
  const EncodeParams enc = encode_params_for(spec);
  const cv::Rect roi = bin_roi(spec);
  std::set<double> shifts;
  for (int s = 0; s < 3; ++s) {
    const fs::path sd = out / "train_pbr" / ("00000" + std::to_string(s));
    const json cam = json::parse(read_file(sd / "scene_camera.json"))["0"];
    const SceneLook look = scene_look(spec, 1, mix_seed(spec.seed, static_cast<uint64_t>(s)));
    ASSERT_TRUE(cam.contains("binpick_floor_shift_mm")) << s;
    const double shift = cam["binpick_floor_shift_mm"].get<double>();
    EXPECT_NEAR(shift, look.camera_offset_mm.z(), 1.5) << "scene " << s;  // the camera straight down: its height
    shifts.insert(shift);
    // Eq. 1 over the shifted range, pixel by pixel (ch1 is the PNG's blue).
    cv::Mat depth;
    cv::imread((sd / "depth/000000.png").string(), cv::IMREAD_UNCHANGED).convertTo(depth, CV_32F, 0.1);
    const cv::Mat img = cv::imread((out / "darknet/images" / ("00000" + std::to_string(s) + "_000000.png")).string());
    ASSERT_EQ(img.size(), roi.size());
    int differ = 0;
    for (int v = 0; v < roi.height; ++v)
      for (int u = 0; u < roi.width; ++u) {
        const double d = depth.at<float>(v + roi.y, u + roi.x);
        const double x = (d - enc.depth_min_mm - shift) / (enc.depth_max_mm - enc.depth_min_mm);
        const int ch1 = d > 0 ? static_cast<int>(std::lround(255 * std::clamp(x, 0.0, 1.0))) : 0;
        differ += img.at<cv::Vec3b>(v, u)[0] != ch1;
      }
    EXPECT_EQ(differ, 0) << "scene " << s;
  }
  EXPECT_EQ(shifts.size(), 3u);
  // Without the key no frame records a shift.
  const fs::path plain = temp("floor_off");
  run_dataset(options(plain, 1, 1));
  EXPECT_FALSE(json::parse(read_file(plain / "train_pbr/000000/scene_camera.json"))["0"].contains("binpick_floor_shift_mm"));
}

// What randomize: cannot take is refused before anything is written.
TEST(Dataset, ABadRandomizationIsAClearError) {
  const auto config_with = [](const std::string& name, const std::string& randomize) {
    const fs::path cfg = temp("cfg_bad_" + name) / "bad.yaml";
    fs::create_directories(cfg.parent_path());
    std::ofstream(cfg) << read_file(small_config()) << "randomize:\n" << randomize;
    return cfg;
  };
  const auto message = [](const fs::path& cfg) {
    try {
      load_experiment(cfg);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(message(config_with("order", "  noise_scale: [2, 1]\n")).find("randomize.noise_scale"),
            std::string::npos);
  EXPECT_NE(message(config_with("tilt", "  camera_tilt_deg: 40\n")).find("camera_tilt_deg"), std::string::npos);
  EXPECT_NE(message(config_with("key", "  camera_yaw_deg: 4\n")).find("unknown key"), std::string::npos);
  // A camera moved so far that it loses the bin: no folder at all.
  DatasetOptions o = options(temp("lost_bin"), 4, 1);
  o.config = config_with("lost", "  camera_offset_mm: [400, 400, 0]\n");
  try {
    run_dataset(o);
    ADD_FAILURE() << "a camera that loses the bin was taken";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no longer sees the bin"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("Lower camera_offset_mm"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(o.out));
}

// Shards share one folder on a cluster and start in any order: a shard
// never removes the hidden temporary files of another shard's writes in
// flight (that broke the other's rename), and the unsharded finish removes
// what interrupted writes left.
TEST(Dataset, AShardLeavesAnotherShardsWritesInFlight) {
  const fs::path single = temp("single_inflight"), shared = temp("inflight");
  run_dataset(options(single, 3, 1));
  // Shard 1 on another machine is writing the manifest: only its temp file is there.
  const fs::path manifest_tmp = shared / ".binpick/.dataset.json.other-node.7.tmp";
  fs::create_directories(manifest_tmp.parent_path());
  std::ofstream(manifest_tmp) << "{\"format\": \"binp";
  DatasetOptions o = options(shared, 3, 1);
  o.shard_index = 0;
  o.shard_count = 2;
  ASSERT_NO_THROW(run_dataset(o));
  EXPECT_TRUE(fs::exists(manifest_tmp));
  EXPECT_TRUE(fs::exists(shared / ".binpick/dataset.json"));
  // Shard 1 is now writing scene 1 when shard 0 runs again (a retried task).
  const fs::path scene_tmp = shared / "train_pbr/000001/.scene_gt.json.other-node.7.tmp";
  fs::create_directories(scene_tmp.parent_path());
  std::ofstream(scene_tmp) << "half";
  ASSERT_NO_THROW(run_dataset(o));
  EXPECT_TRUE(fs::exists(scene_tmp));
  // The finish, unsharded, writes scene 1 and removes both temp files.
  o.shard_index = 0;
  o.shard_count = 1;
  o.resume = true;
  run_dataset(o);
  EXPECT_FALSE(fs::exists(manifest_tmp));
  EXPECT_FALSE(fs::exists(scene_tmp));
  EXPECT_TRUE(files_under(shared) == files_under(single));
}

// The finish (or any unsharded run) removes temporary files, so it must
// not run while a shard is writing, nor a shard while it runs. A FileLock
// held here stands for the other process (flock locks of two opens
// conflict within one process too).
TEST(Dataset, AShardAndAnUnshardedRunNeverShareTheFolder) {
  const fs::path single = temp("single_locked"), shared = temp("locked");
  run_dataset(options(single, 3, 1));
  DatasetOptions shard0 = options(shared, 3, 1);
  shard0.shard_index = 0;
  shard0.shard_count = 2;
  run_dataset(shard0);
  // Shard 1 is still running: it holds the lock and has a write in flight.
  const fs::path scene_tmp = shared / "train_pbr/000001/.scene_gt.json.node-b.7.tmp";
  fs::create_directories(scene_tmp.parent_path());
  std::ofstream(scene_tmp) << "half";
  const auto before = files_under(shared);
  DatasetOptions finish = options(shared, 3, 1);
  finish.resume = true;
  {
    FileLock shard1;
    ASSERT_TRUE(shard1.try_lock(shared / ".binpick/lock", FileLock::Mode::shared));
    const std::string m = binpick::test::error_of([&] { run_dataset(finish); });
    EXPECT_NE(m.find("another binpick dataset run is writing into this folder"), std::string::npos) << m;
    EXPECT_TRUE(files_under(shared) == before);  // the shard's write in flight is still there
    ASSERT_NO_THROW(run_dataset(shard0));         // shards share the folder
  }
  // The finish is running: a shard started now stops before it writes.
  {
    FileLock finishing;
    ASSERT_TRUE(finishing.try_lock(shared / ".binpick/lock", FileLock::Mode::exclusive));
    DatasetOptions shard1 = shard0;
    shard1.shard_index = 1;
    const std::string m = binpick::test::error_of([&] { run_dataset(shard1); });
    EXPECT_NE(m.find("an unsharded run"), std::string::npos) << m;
    EXPECT_TRUE(files_under(shared) == before);
  }
  // Once the shard has ended, the finish completes the dataset.
  run_dataset(finish);
  EXPECT_FALSE(fs::exists(scene_tmp));
  EXPECT_TRUE(files_under(shared) == files_under(single));
}

TEST(AtomicFile, LocksOfOneFileConflictAsTheirModesSay) {
  const fs::path d = temp("filelock");
  fs::create_directories(d);
  FileLock b, c, e;
  {
    FileLock a;
    EXPECT_TRUE(a.try_lock(d / "lock", FileLock::Mode::shared));
    EXPECT_TRUE(b.try_lock(d / "lock", FileLock::Mode::shared));
    EXPECT_FALSE(c.try_lock(d / "lock", FileLock::Mode::exclusive));
  }
  EXPECT_FALSE(c.try_lock(d / "lock", FileLock::Mode::exclusive));  // b still holds it
  EXPECT_TRUE(b.try_lock(d / "other", FileLock::Mode::shared));      // b lets go of "lock"
  EXPECT_TRUE(c.try_lock(d / "lock", FileLock::Mode::exclusive));
  EXPECT_FALSE(e.try_lock(d / "lock", FileLock::Mode::shared));
  EXPECT_THROW(e.try_lock(d / "missing" / "lock", FileLock::Mode::shared), Error);
}

// bench, run, eval, noise and capture write their output this way, at
// their end: the folder appears whole, and two runs cannot mix files.
TEST(AtomicFile, ANewFolderAppearsWholeOrNotAtAll) {
  const fs::path d = temp("new_folder");
  const std::vector<FolderFile> files = {{"report.md", "# r\n"}, {"overlays/tp_000.png", "png"}};
  write_new_folder(d / "a", files, {"overlays", "empty"});
  EXPECT_EQ(files_under(d), (std::map<std::string, std::string>{{"a/overlays/tp_000.png", "png"}, {"a/report.md", "# r\n"}}));
  EXPECT_TRUE(fs::is_directory(d / "a/empty"));
  // An empty folder made beforehand is taken, as check_new_output_folder allows.
  fs::create_directories(d / "b");
  write_new_folder(d / "b/", files);
  EXPECT_EQ(read_file(d / "b/report.md"), "# r\n");
  // So is one that a link points to.
  fs::create_directories(d / "c");
  fs::create_directory_symlink(d / "c", d / "latest");
  write_new_folder(d / "latest", files);
  EXPECT_TRUE(fs::is_symlink(d / "latest"));
  EXPECT_EQ(read_file(d / "c/report.md"), "# r\n");
  // Another run wrote "a" meanwhile: "a" stays as it is, and this run's
  // output is kept in the hidden folder that the error names.
  const std::string m = binpick::test::error_of([&] { write_new_folder(d / "a", {{"report.md", "# other run\n"}}); });
  EXPECT_NE(m.find("is no longer a new or empty folder"), std::string::npos) << m;
  const size_t at = m.find("This run's output is in ");
  ASSERT_NE(at, std::string::npos) << m;
  const fs::path kept = m.substr(at + 24, m.find(": rename it") - at - 24);
  EXPECT_TRUE(is_atomic_temp_name(kept.filename().string())) << kept;
  EXPECT_EQ(read_file(kept / "report.md"), "# other run\n");
  fs::remove_all(kept);
  EXPECT_EQ(read_file(d / "a/report.md"), "# r\n");
  // A name of 250 bytes: its hidden folder's name is cut short to stay
  // within the 255 bytes a name may have (it failed, at the end of the run).
  const std::string long_name(250, 'n');
  write_new_folder(d / long_name, files);
  EXPECT_EQ(read_file(d / long_name / "report.md"), "# r\n");
  fs::remove_all(d / long_name);
  // A folder that cannot be made leaves nothing.
  std::ofstream(d / "file") << "x";
  EXPECT_THROW(write_new_folder(d / "file/out", files), Error);
  EXPECT_EQ(files_under(d).size(), 7u);
}

TEST(AtomicFile, TempNamesAreKnownAndNothingElseIs) {
  EXPECT_TRUE(is_atomic_temp_name(".scene_gt.json.node-7.4242.tmp"));
  EXPECT_TRUE(is_atomic_temp_name(".shard.json.other-node.7.tmp"));
  for (const char* n : {"scene_gt.json", "x.tmp", ".tmp", ".hidden", ".a.tmp.png", ""})
    EXPECT_FALSE(is_atomic_temp_name(n)) << n;
  // A write leaves only its target.
  const fs::path d = temp("atomic");
  fs::create_directories(d);
  write_file_atomic(d / "a.json", std::string_view("{}\n"));
  EXPECT_EQ(files_under(d), (std::map<std::string, std::string>{{"a.json", "{}\n"}}));
}

// The manifest is written this way: of two jobs racing into one new
// folder, one wins and the other finds the winner's manifest.
TEST(AtomicFile, AnExclusiveWriteNeverReplacesAFile) {
  const fs::path d = temp("exclusive");
  fs::create_directories(d);
  EXPECT_TRUE(write_file_exclusive(d / "m.json", "first\n"));
  EXPECT_FALSE(write_file_exclusive(d / "m.json", "second\n"));
  EXPECT_EQ(files_under(d), (std::map<std::string, std::string>{{"m.json", "first\n"}}));  // no temp left
  EXPECT_THROW(write_file_exclusive(d / "missing" / "m.json", "x"), Error);
  EXPECT_EQ(files_under(d).size(), 1u);
}

TEST(Dataset, BadOptionsAreClearErrors) {
  DatasetOptions o;
  EXPECT_THROW(parse_formats("bop,png", o), Error);
  EXPECT_THROW(parse_shard("2/2", o), Error);
  EXPECT_THROW(parse_shard("x", o), Error);
  parse_shard("1/3", o);
  EXPECT_EQ(o.shard_index, 1);
  EXPECT_EQ(o.shard_count, 3);
}

TEST(FileSource, ReplaysABinpickDatasetFrameForFrame) {
  const fs::path out = temp("replay");
  run_dataset(options(out, 1, 2));
  FileSource src(out / "train_pbr/000000");
  ASSERT_EQ(src.image_ids(), (std::vector<int>{0, 1}));
  const ExperimentSpec spec = load_experiment(small_config());
  Frame f;
  int n = 0;
  while (src.next(f)) {
    const BopFrame b = read_bop_frame(out / "train_pbr/000000", n);
    EXPECT_EQ(cv::norm(f.depth_mm, b.depth_mm, cv::NORM_INF), 0.0);
    EXPECT_EQ(cv::norm(f.ir, b.ir, cv::NORM_INF), 0.0);
    // The camera, distortion included, is the one that rendered the frame.
    EXPECT_DOUBLE_EQ(f.camera.fx, spec.sensor.camera.fx);
    EXPECT_DOUBLE_EQ(f.camera.cy, spec.sensor.camera.cy);
    EXPECT_DOUBLE_EQ(f.camera.k2, spec.sensor.camera.k2);
    EXPECT_EQ(f.camera.width, spec.sensor.camera.width);
    ++n;
  }
  EXPECT_EQ(n, 2);
}

TEST(FileSource, MissingOrBrokenInputIsAClearError) {
  EXPECT_THROW(FileSource(temp("nothing_here")), Error);
  const fs::path d = temp("broken");
  fs::create_directories(d);
  std::ofstream(d / "scene_camera.json") << "{\"0\": {\"cam_K\": [1, 2]}}";
  EXPECT_THROW(FileSource{d}, Error);
  std::ofstream(d / "scene_camera.json") << "{\"0\": {\"cam_K\": [365, 0, 254, 0, 365, 205, 0, 0, 1], \"depth_scale\": 0.1}}";
  FileSource src(d);
  Frame f;
  try {
    src.next(f);
    FAIL() << "a missing depth image was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("depth/000000.png"), std::string::npos) << e.what();
  }
  // A camera that cannot be: each names the file and the image.
  for (const std::string bad : {"{}", "{\"a\": {\"cam_K\": [365, 0, 254, 0, 365, 205, 0, 0, 1]}}",
                                "{\"0\": {\"cam_K\": [0, 0, 254, 0, 365, 205, 0, 0, 1], \"depth_scale\": 0.1}}",
                                "{\"0\": {\"cam_K\": [365, 0, 254, 0, 365, 205, 0, 0, 1], \"depth_scale\": 0}}"}) {
    std::ofstream(d / "scene_camera.json") << bad;
    try {
      FileSource{d};
      ADD_FAILURE() << "accepted " << bad;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("scene_camera.json"), std::string::npos) << e.what();
    }
  }
  // With ir/, every frame needs its own 16-bit IR image: a lost one or an
  // 8-bit one is an error, not a frame without IR.
  std::ofstream(d / "scene_camera.json")
      << "{\"0\": {\"cam_K\": [365, 0, 254, 0, 365, 205, 0, 0, 1], \"depth_scale\": 0.1},"
         " \"1\": {\"cam_K\": [365, 0, 254, 0, 365, 205, 0, 0, 1], \"depth_scale\": 0.1}}";
  fs::create_directories(d / "depth");
  fs::create_directories(d / "ir");
  for (const char* n : {"000000.png", "000001.png"})
    cv::imwrite((d / "depth" / n).string(), cv::Mat(424, 512, CV_16U, cv::Scalar(7000)));
  cv::imwrite((d / "ir/000000.png").string(), cv::Mat(424, 512, CV_16U, cv::Scalar(20000)));
  const FileSource with_ir(d);
  EXPECT_EQ(with_ir.read(0).ir.at<float>(10, 10), 20000.0f);
  EXPECT_THROW(with_ir.read(1), Error);
  cv::imwrite((d / "ir/000001.png").string(), cv::Mat(424, 512, CV_8U, cv::Scalar(200)));
  try {
    with_ir.read(1);
    ADD_FAILURE() << "an 8-bit IR image was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("ir/000001.png"), std::string::npos) << e.what();
  }
  // Without ir/, IR is zeros.
  fs::remove_all(d / "ir");
  EXPECT_EQ(cv::countNonZero(FileSource(d).read(1).ir), 0);
}
