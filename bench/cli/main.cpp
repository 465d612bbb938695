// The `binpick` command line. CLI11 is seen only by this file.
#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <map>
#include <sstream>
#include <optional>

#include "bench/dataset/dataset_job.hpp"
#include "bench/experiments/capture_job.hpp"
#include "bench/experiments/noise_job.hpp"
#include "bench/experiments/sensor_fit.hpp"
#include "bench/experiments/render_job.hpp"
#include "bench/experiments/run_job.hpp"
#include "bench/eval/eval_job.hpp"
#include "bench/experiments/bench_job.hpp"
#include "bench/train/evaluate.hpp"
#include "bench/train/train_job.hpp"
#include "pipeline/detect/yolo_detector.hpp"
#include "bench/experiments/scene_job.hpp"
#include "pipeline/model/object_model.hpp"
#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"
#include "pipeline/types/parse_id.hpp"

namespace fs = std::filesystem;
using namespace binpick;

namespace {

// Exit codes: 0 done; 1 bad input (binpick::Error); 3 a fault of binpick's
// own; CLI11's 101-115 usage errors; 4 a run that finished and wrote all its
// output, with a score under a regression gate (bench --min-precision /
// --min-recall / --min-ar, eval --min-ar).
constexpr int kExitGateFailed = 4;

std::string command_line(int argc, char** argv) {
  std::string s = "binpick";
  for (int i = 1; i < argc; ++i) s += std::string(" ") + argv[i];
  return s;
}

// The command line less the named options with their values ("--out DIR"
// or "--out=DIR") and the named flags: what every shard of a bench run has
// in common.
std::string command_without(int argc, char** argv, const std::vector<std::string>& options,
                            const std::vector<std::string>& flags) {
  const auto has = [](const std::vector<std::string>& v, const std::string& a) {
    return std::find(v.begin(), v.end(), a) != v.end();
  };
  std::string s = "binpick";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const size_t eq = a.find('=');
    if (has(flags, a)) continue;
    if (has(options, a.substr(0, eq))) {
      if (eq == std::string::npos) ++i;  // its value is the next argument
      continue;
    }
    s += " " + a;
  }
  return s;
}

int model_ring(const RingParams& p, const RingMaterial& mat, std::string name, const fs::path& out,
               const std::string& command) {
  if (name.empty()) name = out.filename().string();
  if (name.empty() || name == "." || name == "..")
    throw make_error("--out " + out.string(), "cannot derive a class name from the folder", "Pass --name");
  const ObjectModel model = make_ring_model(name, p, mat);  // validates first: nothing written on bad input
  const std::string ply = mesh_to_ply(model.mesh, "binpick ring, mm; made by: " + command);
  const std::string yaml = object_yaml(model, name + ".ply", command);
  check_output_folder_for(out, {name + ".ply", "object.yaml"});
  const auto created = create_directories_tracked(out);
  try {
    write_file_atomic(out / (name + ".ply"), ply);
    write_file_atomic(out / "object.yaml", yaml);
  } catch (...) {
    std::error_code ec;
    fs::remove(out / (name + ".ply"), ec);
    remove_created_directories(created);
    throw;
  }
  std::printf("wrote %s (%zu vertices, %zu faces) and object.yaml: diameter %.4f mm, volume %.1f mm^3, mass %.2f g\n",
              (out / (name + ".ply")).c_str(), model.mesh.vertices.size(), model.mesh.faces.size(),
              model.diameter_mm, model.volume_mm3, model.mass_g);
  return 0;
}

// A drop's progress on stderr, for piles of hundreds of objects, which take
// minutes: nothing in the first 2 s, then one line that a terminal updates
// in place, or a line every 10 s into a log.
class DropProgressLine {
 public:
  DropProgressLine() : tty_(::isatty(2)), t0_(std::chrono::steady_clock::now()) {}
  ~DropProgressLine() {
    if (printed_ && tty_) std::fputc('\n', stderr);
  }
  DropProgressFn fn() {
    return [this](const physics::DropProgress& p) {
      const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
      if (el < 2 || (!tty_ && el < last_ + 10)) return;
      last_ = el;
      printed_ = true;
      if (p.settling)
        std::fprintf(stderr, "%ssettling %d objects: %.1f s simulated, %.0f s%s", tty_ ? "\r" : "", p.total,
                     p.sim_time_s, el, tty_ ? "   " : "\n");
      else
        std::fprintf(stderr, "%sdropping: %d of %d objects, %.1f s simulated, %.0f s%s", tty_ ? "\r" : "",
                     p.spawned, p.total, p.sim_time_s, el, tty_ ? "   " : "\n");
      std::fflush(stderr);
    };
  }

 private:
  bool tty_, printed_ = false;
  double last_ = -1e9;
  std::chrono::steady_clock::time_point t0_;
};

int scene_cmd(const fs::path& config, std::optional<uint64_t> seed, const fs::path& out) {
  const ExperimentSpec spec = load_experiment(config);
  const ExperimentModels models = load_models(spec);
  check_output_folder_for(out, {"scene.json", "topview.png"});  // before the drop, which may take minutes
  SceneResult result;
  {
    DropProgressLine progress;
    result = run_scene(spec, models, seed.value_or(spec.seed), progress.fn());
  }
  write_scene(out, spec, result);
  std::cout << scene_summary(spec, result);
  std::cout << "  wrote " << (out / "scene.json").string() << " and " << (out / "topview.png").string() << "\n";
  return 0;  // escaped objects are reported in the summary and scene.json, not an error
}

int render_frame(const fs::path& config, std::optional<uint64_t> seed, const fs::path& out, const fs::path& sensor) {
  const ExperimentSpec spec = load_experiment(config, sensor);
  const ExperimentModels models = load_models(spec);
  check_output_folder_for(out, {"depth.png", "ir.png", "mask.png", "gt.json"});
  RenderResult r;
  {
    DropProgressLine progress;
    r = run_render(spec, models, seed.value_or(spec.seed), progress.fn());
  }
  write_render(out, spec, r);
  int topmost = 0, visible = 0, valid = 0;
  for (const auto& o : r.frame.gt.objects) {
    topmost += o.topmost;
    visible += o.px_count_visib > 0;
  }
  const cv::Mat& d = r.frame.sensor.frame.depth_mm;
  for (int v = 0; v < d.rows; ++v)
    for (int u = 0; u < d.cols; ++u) valid += d.at<float>(v, u) > 0;
  std::cout << scene_summary(spec, r.scene);
  std::printf("  frame %dx%d, S = %d: %d objects visible, %d topmost, %.1f %% valid depth pixels\n", d.cols, d.rows,
              spec.sensor.samples_per_pixel, visible, topmost, 100.0 * valid / (d.rows * d.cols));
  std::printf("  render + ground truth: %.3f s\n", r.render_wall_s);
  std::cout << "  wrote depth.png, ir.png, mask.png and gt.json in " << out.string() << "\n";
  return 0;
}

}  // namespace

// The ablation flags shared by run and bench.
void apply_ablations(PipelineParams& p, const std::string& search, const std::string& method,
                     const std::string& channels, bool no_filter, bool no_plane, bool no_verify) {
  const std::map<std::string, FilterParams::Search> searches = {{"fast", FilterParams::Search::Fast},
                        {"naive", FilterParams::Search::Naive}};
  const std::map<std::string, RegisterMethod> methods = {{"fast", RegisterMethod::Fast},
                     {"pcl", RegisterMethod::PclIcp},
                     {"pcl-normals", RegisterMethod::PclIcpNormals}};
  const std::map<std::string, PipelineParams::Channels> chans = {{"all", PipelineParams::Channels::All},
                         {"depth", PipelineParams::Channels::DepthOnly},
                         {"ir", PipelineParams::Channels::IrOnly}};
  if (!searches.count(search)) throw make_error("--search " + search, "unknown", "Use fast or naive");
  if (!methods.count(method)) throw make_error("--register " + method, "unknown", "Use fast, pcl or pcl-normals");
  if (!chans.count(channels)) throw make_error("--channels " + channels, "unknown", "Use all, depth or ir");
  p.filter.search = searches.at(search);
  p.filter.enabled = !no_filter;
  p.plane.enabled = !no_plane;
  p.verify.enabled = !no_verify;
  p.reg.method = methods.at(method);
  p.channels = chans.at(channels);
}

// `--out ''` (an unset shell variable) reached std::filesystem as an empty
// path, which some commands took for the current folder and others for an
// internal error. No option of binpick means anything by an empty value.
// Nor by nan or inf for a number, which CLI::Range lets through (nan
// compares false): --iou nan gave "AP@nan".
void refuse_empty_and_non_finite_values(const CLI::App& app) {
  for (const CLI::Option* opt : app.get_options())
    for (const std::string& v : opt->results()) {
      if (v.empty())
        throw make_error(opt->get_name(), "is empty", "Give a value, or leave the option out for its default");
      const std::string type = opt->get_type_name();
      if (type.rfind("FLOAT", 0) == 0 && !std::isfinite(std::strtod(v.c_str(), nullptr)))
        throw make_error(opt->get_name() + " " + v, "is not a finite number", "Give a number such as 0.5");
      // CLI11 clamps a whole number past its type's range (a --seed of
      // 1e20 became 2^64 - 1) and wraps -1 into an unsigned one.
      const bool is_uint = type.rfind("UINT", 0) == 0, is_int = type.rfind("INT", 0) == 0;
      if (is_uint || is_int) {
        errno = 0;
        char* end = nullptr;
        if (is_uint) std::strtoull(v.c_str(), &end, 0);
        else std::strtoll(v.c_str(), &end, 0);
        if (errno == ERANGE || (is_uint && v.find('-') != std::string::npos))
          throw make_error(opt->get_name() + " " + v,
                           is_uint ? "is not a whole number from 0 to 18446744073709551615"
                                   : "is not a whole number from -9223372036854775808 to 9223372036854775807",
                           "Give one in that range, e.g. 7");
      }
    }
  for (const CLI::App* sub : app.get_subcommands()) refuse_empty_and_non_finite_values(*sub);
}

// Every whole-number option is read in decimal, as the configs are:
// CLI11 takes a leading 0 for octal (--seed 010 was seed 8, and --seed 08
// "could not convert"). Hex (0x10) stays as CLI11 reads it.
void read_whole_numbers_in_decimal(CLI::App& app) {
  const CLI::Validator decimal([](std::string& v) { v = binpick::without_leading_zeros(v); return std::string(); },
                               "", "decimal");
  for (CLI::Option* opt : app.get_options()) {
    const std::string type = opt->get_type_name();
    if (type.rfind("UINT", 0) == 0 || type.rfind("INT", 0) == 0) opt->transform(decimal);
  }
  for (CLI::App* sub : app.get_subcommands([](CLI::App*) { return true; })) read_whole_numbers_in_decimal(*sub);
}

int main(int argc, char** argv) {
  CLI::App app{"binpick: simulation and benchmark harness for robotic bin picking"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("binpick ") + BINPICK_VERSION);

  auto* model = app.add_subcommand("model", "Generate object models")->require_subcommand(1);
  auto* ring = model->add_subcommand("ring", "A ring with an n-gon or round outer boundary and a round hole");
  RingParams rp;
  RingMaterial mat;
  std::string name;
  fs::path ring_out;
  ring->add_option("--outer-mm", rp.outer_mm, "Outer size: across flats (n-gon) or diameter (round)")->required();
  ring->add_option("--inner-mm", rp.inner_mm, "Hole diameter")->required();
  ring->add_option("--height-mm", rp.height_mm, "Thickness along the axis")->required();
  ring->add_option("--sides", rp.sides, "Outer boundary: n-gon sides, 0 = round")->capture_default_str();
  ring->add_option("--segments", rp.segments, "Angular samples, 0 = auto")->capture_default_str();
  ring->add_option("--name", name, "Class name (default: the --out folder's name)");
  ring->add_option("--ir-albedo", mat.ir_albedo, "IR reflectance in [0, 1]")->capture_default_str();
  ring->add_option("--density-g-cm3", mat.density_g_cm3, "Material density")->capture_default_str();
  ring->add_option("--friction", mat.friction, "Friction coefficient")->capture_default_str();
  ring->add_option("--restitution", mat.restitution, "Restitution")->capture_default_str();
  ring->add_option("--out", ring_out, "Output folder (assets/objects/NAME)")->required();

  // `scene` and `render` take the same three options.
  struct PileArgs {
    fs::path config, out, sensor;
    std::optional<uint64_t> seed;
  } scene_args, render_args;
  auto add_pile_args = [](CLI::App* sub, PileArgs& a) {
    sub->add_option("--config", a.config, "Experiment YAML (assets/experiments/*.yaml)")->required();
    sub->add_option("--seed", a.seed, "Seed (default: the config's seed)");
    sub->add_option("--out", a.out, "Output folder")->required();
  };
  auto* sc = app.add_subcommand("scene", "Drop an experiment's pile and write scene.json + topview.png");
  add_pile_args(sc, scene_args);
  auto* rd = app.add_subcommand("render", "Drop a pile and render one Kinect v2 frame with ground truth");
  add_pile_args(rd, render_args);
  const char* sensor_help = "Sensor profile instead of the config's, e.g. assets/sensors/kinect_v2_bilateral.yaml";
  rd->add_option("--sensor", render_args.sensor, sensor_help);

  auto* ds = app.add_subcommand("dataset", "Generate a synthetic dataset (BOP, COCO, Darknet/YOLO)");
  DatasetOptions dopt;
  std::string formats = "bop,coco,darknet", shard = "0/1";
  ds->add_option("--config", dopt.config, "Experiment YAML")->required();
  ds->add_option("--scenes", dopt.scenes, "Number of scenes (piles)")->required();
  ds->add_option("--out", dopt.out, "Output folder")->required();
  ds->add_option("--sensor", dopt.sensor, sensor_help);
  ds->add_option("--format", formats, "Comma list of bop, coco, darknet")->capture_default_str();
  ds->add_option("--frames-per-scene", dopt.frames_per_scene, "Frames along a pick sequence (or of the still pile: --still)")
      ->capture_default_str();
  ds->add_flag("--still", dopt.still,
               "Frames of the unchanged pile, each with its own sensor noise, as a camera records a still bin");
  ds->add_option("--shard", shard, "i/N: write only the scenes s with s % N == i")->capture_default_str();
  ds->add_flag("--resume", dopt.resume, "Continue a killed run: done frames are kept, nothing is redone");
  ds->add_flag("--no-progress", [&](int64_t) { dopt.progress = false; }, "No progress bar");
  ds->add_option("--jobs", dopt.jobs, "Scenes written side by side (0: one per core); the output is the same")
      ->capture_default_str();

  auto* run = app.add_subcommand("run", "Run the paper's pipeline on recorded or simulated frames");
  RunOptions ropt;
  std::string search = "fast", method = "fast", channels = "all";
  bool no_filter = false, no_plane = false, no_verify = false;
  run->add_option("--source", ropt.source,
                  "file:DIR (BOP scene or dataset folder), sim:CONFIG.yaml or kinect[:SERIAL] (live Kinect v2)")
      ->required();
  run->add_option("--detector", ropt.detector, "yolo:MODEL_DIR, geometric or oracle (sim only)")->capture_default_str();
  run->add_option("--config", ropt.config, "Experiment YAML for file sources (objects, working area)");
  run->add_option("--sensor", ropt.sensor, sensor_help);
  run->add_option("--out", ropt.out, "Output folder (new or empty)")->required();
  run->add_option("--scenes", ropt.scenes, "sim: number of piles (default 1); file: the first N scene folders (default all)");
  run->add_option("--frames", ropt.frames_per_scene,
                  "sim: frames per pile, along a pick sequence (default 5); kinect: live frames (default 5); "
                  "file: the first N pipeline runs of each scene (default all)");
  run->add_option("--fuse", ropt.fuse,
                  "kinect, file: consecutive frames of a still bin per pipeline run, fused per pixel (the median of the "
                  "surface most of them see)")
      ->capture_default_str();
  run->add_option("--average", ropt.average,
                  "kinect, file: (fused) frames of a still bin per pipeline run; each pose is averaged with the same "
                  "object's poses in them")
      ->capture_default_str();
  auto* run_kinect_pipeline = run->add_option("--kinect-pipeline", ropt.kinect.pipeline, "kinect: libfreenect2's depth decoding, cpu | opengl | opencl | cuda")
      ->capture_default_str();
  run->add_option("--overlays", ropt.overlays, "Overlay PNGs for the first N frames")->capture_default_str();
  run->add_option("--search", search, "Depth filter search: fast or naive (the paper's loop)")->capture_default_str();
  run->add_flag("--no-filter", no_filter, "Ablation: one detector run on the unfiltered image");
  run->add_flag("--no-plane", no_plane, "Ablation: no plane fit + shift, all box points to ICP");
  run->add_flag("--no-verify", no_verify, "Ablation: no pose verification against the depth image");
  run->add_option("--register", method, "fast, pcl (point-to-point, the paper's) or pcl-normals")->capture_default_str();
  run->add_option("--channels", channels, "Ablation of the encoding: all, depth or ir")->capture_default_str();

  auto* cap = app.add_subcommand("capture", "Record live Kinect v2 depth + IR frames as a BOP scene folder (replay: run --source file:DIR)");
  CaptureOptions copt;
  bool keep_mirror = false;
  cap->add_option("--out", copt.out, "Output folder (new or empty)")->required();
  cap->add_option("--frames", copt.frames, "Consecutive frames")->capture_default_str();
  cap->add_option("--serial", copt.kinect.serial, "Device serial number (default: the first Kinect v2)");
  cap->add_option("--pipeline", copt.kinect.pipeline, "libfreenect2's depth decoding: cpu | opengl | opencl | cuda")
      ->capture_default_str();
  cap->add_flag("--keep-mirror", keep_mirror, "Keep libfreenect2's mirrored images (binpick flips them back by default)");

  auto* nz = app.add_subcommand("noise", "Sensor noise statistics of N frames of one still scene, simulated or recorded");
  NoiseOptions nopt;
  nz->add_option("--source", nopt.source, "sim:CONFIG.yaml (its first pile, rendered N times), file:DIR (a BOP scene "
                                          "folder of a still scene, e.g. from binpick capture) or kinect[:SERIAL]")
      ->required();
  nz->add_option("--frames", nopt.frames, "sim: renders; kinect: consecutive frames; file: the first N frames (0: all)")->capture_default_str();
  nz->add_option("--out", nopt.out, "Output folder (new or empty): noise.json, noise.md")->required();
  nz->add_option("--sensor", nopt.sensor, "sim: a sensor profile instead of the config's");
  std::vector<int> edge_roi;
  nz->add_option("--edge-roi", edge_roi, "U0,V0,U1,V1: a pixel region across one straight depth edge; adds its "
                                         "edge pixels' spread about a fitted line (lateral noise as usually measured)")
      ->expected(4)
      ->delimiter(',');
  nz->add_option("--fit", nopt.fit, "CONFIG.yaml of the recorded scene (with --edge-roi): also sensor_fit.yaml, its "
                                    "sensor profile with the edge jitter and the flat noise fitted to these frames");

  auto* bn = app.add_subcommand("bench", "The paper's pick loop on simulated piles, scored (Tables 2-3, BOP, ablations)");
  BenchOptions bopt;
  std::string b_search = "fast", b_method = "fast", b_channels = "all";
  bool b_no_filter = false, b_no_plane = false, b_no_verify = false;
  std::string b_shard;
  std::vector<std::string> b_merge;
  bn->add_option("--config", bopt.configs, "Experiment YAML, once per object type (its bench: section)");
  bn->add_option("--out", bopt.out, "Output folder (new or empty), e.g. results/paper_reproduction")->required();
  bn->add_option("--detector", bopt.detector, "yolo:MODEL_DIR, geometric or oracle (default: each config's)");
  bn->add_option("--tests", bopt.tests, "Piles per config (default, or 0: each config's bench.tests)");
  bn->add_option("--jobs", bopt.jobs,
                 "Piles side by side, each with its own pipeline (0: one per core); every output but the times is "
                 "the same")
      ->capture_default_str();
  bn->add_option("--seed", bopt.seed, "Seed of the piles (default: each config's seed); another one gives held-out piles");
  bn->add_option("--noise-scale", bopt.noise_scale, "x every sensor noise effect")->capture_default_str();
  bn->add_option("--sensor", bopt.sensor, sensor_help);
  bn->add_option("--sweep", bopt.sweep, "Ablations: all, or a comma list of default, depth_only, ir_only, "
                                        "no_filter, no_plane, no_verify, geometric, oracle, noise_0, noise_0.5, noise_2, noise_4, "
                                        "capture_5; each changes one setting of this command's");
  bn->add_option("--overlays", bopt.overlays, "TP and FP overlay PNGs each")->capture_default_str();
  bn->add_option("--search", b_search, "Depth filter search: fast or naive")->capture_default_str();
  bn->add_flag("--no-filter", b_no_filter, "Ablation: no depth filter");
  bn->add_flag("--no-plane", b_no_plane, "Ablation: no plane fit + shift");
  bn->add_flag("--no-verify", b_no_verify, "Ablation: no pose verification (pick among all detections)");
  bn->add_option("--register", b_method, "fast, pcl or pcl-normals")->capture_default_str();
  bn->add_option("--channels", b_channels, "Ablation of the encoding: all, depth or ir")->capture_default_str();
  bn->add_option("--capture-frames", bopt.capture_frames,
                 "Frames of the static bin per pick, fused per pixel (the median of the surface most of them see; 0: "
                 "the config's, 1 = the paper's)");
  bn->add_option("--average-frames", bopt.average_frames,
                 "Frames of the static bin per pick whose poses of the picked object are averaged (1 = the paper's)")
      ->capture_default_str();
  bn->add_flag("--no-progress", [&](int64_t) { bopt.progress = false; }, "No progress lines");
  bn->add_option("--shard", b_shard,
                 "i/N: only the piles t with t % N == i, written to OUT/shard.json for --merge (one machine each)");
  bn->add_flag("--resume", bopt.resume,
              "With --shard: a retried task. Done if OUT holds this shard's shard.json; a write cut short "
              "is run again");
  bn->add_option("--merge", b_merge,
                 "Shard folders (--out of every --shard i/N run of one command): write OUT as one run would; "
                 "takes no other option but --out (and the gates)");
  bn->add_option("--min-precision", bopt.min_precision,
                 "Regression gate (%): exit 4, the report written, when a config's precision is under it");
  bn->add_option("--min-recall", bopt.min_recall,
                 "Regression gate (%): exit 4, the report written, when a config's recall of topmost objects is "
                 "under it");
  bn->add_option("--min-ar", bopt.min_ar,
                 "Regression gate (0-1): exit 4, the report written, when a config's BOP AR is under it");

  auto* ev = app.add_subcommand("eval", "BOP scores (AR_VSD, AR_MSSD, AR_MSPD) of a BOP results CSV on a BOP dataset");
  EvalOptions eopt;
  ev->add_option("--dataset", eopt.dataset, "BOP dataset folder (models/ and a split folder such as train_pbr/ or test/)")->required();
  ev->add_option("--estimates", eopt.estimates, "BOP results CSV, e.g. binpick run's estimates.csv")->required();
  ev->add_option("--out", eopt.out, "Output folder (new or empty)")->required();
  ev->add_option("--split", eopt.split, "Split folder of the scenes, e.g. test (default: the one that holds each scene)");
  ev->add_option("--targets", eopt.targets,
                 "BOP targets JSON, e.g. DATASET/test_targets_bop19.json: score its images, as bop_toolkit does "
                 "(default: the images with estimates)")
      ->check(CLI::ExistingFile);
  ev->add_option("--models", eopt.models, "Models folder (default: DATASET/models_eval, else DATASET/models)");
  ev->add_flag("--vsd-integer-pixels", eopt.vsd_integer_pixel_centres,
               "VSD renders sample pixel i at x = i of K (OpenCV's convention, binpick's simulator's) instead of "
               "bop_toolkit's x = i + 0.5");
  ev->add_option("--vsd-delta", eopt.vsd_delta_mm,
                 "VSD's misalignment tolerance in mm (default: bop_toolkit's, 5 where the results file's BOP name "
                 "METHOD_DATASET-SPLIT.csv names itodd, else 15)")
      ->check(CLI::PositiveNumber);
  ev->add_option("--min-ar", eopt.min_ar, "Regression gate: exit 4, the scores written, when AR is under it (0-1)");

  auto* tr = app.add_subcommand("train", "Train the YOLO detector with darknet on a binpick Darknet dataset");
  TrainOptions topt;
  std::string input = "auto";
  tr->add_option("--dataset", topt.dataset, "A binpick dataset made with --format darknet")->required();
  tr->add_option("--out", topt.out, "Model folder, e.g. assets/detectors/NAME (new or empty)")->required();
  tr->add_option("--iterations", topt.net.iterations, "darknet iterations (batches)")->capture_default_str();
  tr->add_option("--batch", topt.net.batch, "Images per iteration")->capture_default_str();
  tr->add_option("--learning-rate", topt.net.learning_rate, "darknet's base learning rate")->capture_default_str();
  tr->add_option("--init-weights", topt.init_weights,
                 "Fine-tune: start from these weights (same network and --input), e.g. a shipped model's")
      ->check(CLI::ExistingFile);
  tr->add_option("--input", input, "Net input WxH, multiples of 32, or auto (the bin's working area, roi.txt)")->capture_default_str();
  tr->add_flag("--passthrough", topt.net.passthrough,
               "YOLOv2's passthrough: the stride-8 features, reorganised, join the head's (bench/train/darknet_cfg.hpp)");

  auto* de = app.add_subcommand("eval-detector", "AP (at box IoU 0.5 unless --iou), with its 95 % interval over piles, of a YOLO model folder on a binpick Darknet dataset split");
  std::filesystem::path de_model, de_dataset;
  std::string de_list = "valid.txt";
  double de_threshold = 0.25, de_iou = 0.5;
  de->add_option("--model", de_model, "Model folder (NAME.cfg, NAME.weights, NAME.names), e.g. assets/detectors/hex_ring")->required();
  de->add_option("--dataset", de_dataset, "A binpick dataset made with --format darknet")->required();
  de->add_option("--list", de_list, "Image list inside the Darknet folder")->capture_default_str();
  de->add_option("--threshold", de_threshold, "Score threshold of the precision and recall")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  de->add_option("--iou", de_iou, "Box IoU a detection needs to match a labelled ring (0.5: AP@0.5; 0.75: COCO's AP75)")
      ->check(CLI::Range(0.05, 0.95))
      ->capture_default_str();
  double de_nms = -1;
  bool de_choose_nms = false;
  auto* de_nms_opt = de->add_option("--nms", de_nms, "NMS overlap instead of the model's (its nms.txt, else 0.45)")
                         ->check(CLI::Range(0.01, 0.99));
  de->add_flag("--choose-nms", de_choose_nms,
               "Try NMS overlaps 0.30-0.80 on this split and write the one with the best AP@0.5 to MODEL/nms.txt "
               "(choose it on a validation split, not a test set)")
      ->excludes(de_nms_opt);

  read_whole_numbers_in_decimal(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    refuse_empty_and_non_finite_values(app);
    if (ring->parsed()) return model_ring(rp, mat, name, ring_out, command_line(argc, argv));
    if (sc->parsed()) return scene_cmd(scene_args.config, scene_args.seed, scene_args.out);
    if (rd->parsed()) return render_frame(render_args.config, render_args.seed, render_args.out, render_args.sensor);
    if (run->parsed()) {
      if (run_kinect_pipeline->count() && ropt.source.rfind("kinect", 0) != 0)
        throw make_error("--kinect-pipeline", "is for --source kinect", "Leave it out for recorded and simulated frames");
      apply_ablations(ropt.pipeline, search, method, channels, no_filter, no_plane, no_verify);
      const RunReport r = run_pipeline_job(ropt);
      const double n = std::max(1, r.frames);
      std::printf("run %s: %d frames, %d detections, %d poses (converged), %.1f s\n", ropt.out.c_str(), r.frames,
                  r.detections, r.poses_ok, r.wall_s);
      std::printf("  per frame: %.1f detector runs; ms: encode %.2f, filter + detect %.2f, back-project %.2f, "
                  "plane %.2f, register %.2f, verify %.2f, total %.2f\n",
                  r.detector_runs / n, r.time_ms.encode / n, r.time_ms.filter_detect / n, r.time_ms.back_project / n,
                  r.time_ms.plane / n, r.time_ms.reg / n, r.time_ms.verify / n, r.time_ms.total / n);
      std::printf("  wrote estimates.csv%s (BOP), detections.jsonl, frames.jsonl and overlays/\n",
                  ropt.pipeline.verify.enabled ? " and estimates_verified.csv" : " (no estimates_verified.csv: --no-verify)");
      return 0;
    }
    if (cap->parsed()) {
      copt.kinect.unmirror = !keep_mirror;
      const CaptureReport r = run_capture(copt);
      std::printf("capture %s: %d frames from Kinect v2 %s, %.1f s\n", copt.out.c_str(), r.frames, r.serial.c_str(),
                  r.wall_s);
      std::printf("  wrote scene_camera.json, depth/ and ir/ (replay: binpick run --source file:%s --config CFG)\n",
                  copt.out.c_str());
      return 0;
    }
    if (nz->parsed()) {
      if (!edge_roi.empty()) nopt.edge_roi = PixelRect{edge_roi[0], edge_roi[1], edge_roi[2], edge_roi[3]};
      SensorFit fit;
      const NoiseStats n = run_noise(nopt, command_line(argc, argv), &fit);
      std::printf("noise %s: %d frames; temporal depth std %.3f mm flat, %.3f mm at edges; neighbour correlation "
                  "flat %.3f / %.3f, edges %.3f / %.3f (right / below); invalid %.4f\n",
                  nopt.out.c_str(), n.frames, n.flat_median_std_mm, n.edge_median_std_mm, n.flat.right, n.flat.down,
                  n.edge.right, n.edge.down, n.invalid_frac);
      if (n.straight_edge)
        std::printf("  straight edge: edge pixels spread %.3f px about a fitted line (%d lines, %.1f deg)\n",
                    n.straight_edge->spread_px, n.straight_edge->lines, n.straight_edge->slope_deg);
      if (!nopt.fit.empty()) {
        std::printf("  fitted to %s: lateral_noise.sigma_px %.3f (spread %.3f px against %.3f), axial and amplitude "
                    "noise x %.3f (flat std %.3f mm against %.3f), %zu settings tried\n",
                    nopt.fit.c_str(), fit.fitted.sigma_px, fit.fitted.spread_px, fit.target.spread_px,
                    fit.fitted.noise_scale, fit.fitted.flat_std_mm, fit.target.flat_std_mm, fit.steps.size());
        for (const std::string& w : fit.warnings) std::fprintf(stderr, "binpick: warning: %s\n", w.c_str());
      }
      std::printf("  wrote noise.json and noise.md%s\n", nopt.fit.empty() ? "" : " and sensor_fit.yaml");
      return 0;
    }
    if (ev->parsed()) {
      const EvalResult r = run_eval(eopt);
      for (const std::string& w : r.warnings) std::fprintf(stderr, "binpick: warning: %s\n", w.c_str());
      const metrics::ArScores& s = r.ar;
      const EstimateErrors& e = r.errors;
      std::printf("eval %s: AR %.3f (VSD %.3f, MSSD %.3f, MSPD %.3f), %d estimates, %d targets; VSD delta %g mm\n",
                  eopt.out.c_str(), s.ar, s.ar_vsd, s.ar_mssd, s.ar_mspd, s.estimates, s.targets, r.vsd_delta_mm);
      if (e.matched == 0)
        std::printf("  no estimate lies near a ground-truth object of its obj_id\n");
      else
        std::printf("  estimates' errors (median / 90th percentile): te %.2f / %.2f mm, re %.2f / %.2f deg, MSSD %.2f / "
                    "%.2f mm; MSSD <= 0.1 x diameter: %d of %d\n",
                    e.te_median_mm, e.te_p90_mm, e.re_median_deg, e.re_p90_deg, e.mssd_median_mm, e.mssd_p90_mm,
                    e.within_tenth_diameter, e.matched);
      if (r.average_time_per_image_s >= 0)
        std::printf("  average time per image (the estimates' time column): %.3f s\n", r.average_time_per_image_s);
      else
        std::printf("  average time per image: -1 (a row has no time, or -1)\n");
      if (eopt.min_ar && !(s.ar >= *eopt.min_ar)) {
        std::fprintf(stderr, "binpick: gate failed: AR %.4f is under --min-ar %g. %s has the scores\n", s.ar,
                     *eopt.min_ar, (eopt.out / "scores.json").c_str());
        return kExitGateFailed;
      }
      return 0;
    }
    if (bn->parsed()) {
      if (!b_merge.empty()) {  // the shards hold the configs and options
        for (const CLI::Option* opt : bn->get_options())
          if (opt->count() > 0 && opt->get_name() != "--merge" && opt->get_name() != "--out" &&
              opt->get_name() != "--no-progress" && opt->get_name() != "--min-precision" &&
              opt->get_name() != "--min-recall" && opt->get_name() != "--min-ar")
            throw make_error(opt->get_name(), "is taken from the shards with --merge",
                             "Pass only --merge SHARD_DIR... --out DIR");
        for (const std::string& d : b_merge) bopt.merge.emplace_back(d);
      }
      if (!b_shard.empty()) {
        parse_shard(b_shard, bopt.shard_index, bopt.shard_count);
        bopt.shard = true;
        // --jobs changes no output: shards run with other --jobs still merge.
        bopt.rerun_command = command_without(argc, argv, {"--shard", "--out", "--jobs"}, {"--no-progress", "--resume"});
      }
      apply_ablations(bopt.pipeline, b_search, b_method, b_channels, b_no_filter, b_no_plane, b_no_verify);
      bopt.command = command_line(argc, argv);
      if (bopt.resume && bench_shard_done(bopt)) {
        std::printf("bench: shard %s is done: %s holds its shard.json\n", b_shard.c_str(), bopt.out.c_str());
        return 0;
      }
      const std::vector<BenchTotals> totals = run_bench(bopt);
      for (const BenchTotals& t : totals)
        std::printf("bench %s%s: %d picks, TP %d, FP %d, precision %.1f %% (95 %% CI %.1f-%.1f), recall of topmost "
                    "%.1f %%, %d of %d left in the bin, BOP AR %.3f\n",
                    t.config.c_str(), bopt.shard ? (", shard " + b_shard + "'s piles").c_str() : "", t.picks, t.tp,
                    t.fp, t.precision, t.precision_lo, t.precision_hi, t.recall_topmost, t.left_in_bin, t.objects,
                    t.ar);
      const char* wrote = bopt.shard ? "shard.json" : fs::exists(bopt.out / "sweep.md") ? "sweep.md" : "report.md";
      std::printf("  wrote %s\n", (bopt.out / wrote).c_str());
      const std::vector<std::string> failed = bench_gate_failures(totals, bopt);
      for (const std::string& f : failed)
        std::fprintf(stderr, "binpick: gate failed: %s. %s has the FP reasons and the scores\n", f.c_str(),
                     (bopt.out / wrote).c_str());
      return failed.empty() ? 0 : kExitGateFailed;
    }
    if (de->parsed()) {
      YoloParams yp;
      yp.score_threshold = 0.005f;  // AP needs the low scores too
      yp.roi = cv::Rect(0, 0, 1 << 20, 1 << 20);  // the whole image: the dataset's images are already roi.txt's crop
      yp.nms_iou = static_cast<float>(de_nms);
      if (de_choose_nms && de_iou != 0.5) throw make_error("--choose-nms", "chooses by AP@0.5", "Leave out --iou");
      const std::filesystem::path dn = darknet_folder(de_dataset);
      if (de_choose_nms) {
        const int classes = static_cast<int>(YoloDetector::from_dir(de_model, yp)->class_names().size());
        const NmsChoice c = choose_nms_iou(de_model, yp, dn, de_list, classes);
        for (const auto& [iou, e] : c.evals)
          std::printf("nms %.2f: AP@0.5 %.3f (95 %% CI %.3f-%.3f; strict %.3f), precision %.3f recall %.3f at %.2f\n", iou,
                      e.ap, e.ap_lo, e.ap_hi, e.ap_strict, e.precision, e.recall, de_threshold);
        write_file_atomic(de_model / "nms.txt", nms_text(c.best));
        std::printf("eval-detector: the best NMS overlap on %s is %.2f; wrote %s\n", (dn / de_list).c_str(), c.best,
                    (de_model / "nms.txt").c_str());
        return 0;
      }
      const std::unique_ptr<YoloDetector> det = YoloDetector::from_dir(de_model, yp);
      const DetectionEval e = evaluate_detector(*det, dn, de_list, static_cast<int>(det->class_names().size()), de_iou,
                                                de_threshold);
      std::printf("eval-detector %s (NMS %.2f) on %s (%d images of %d piles, %d boxes, %d don't care): AP@%.2g %.3f "
                  "(95 %% CI %.3f-%.3f; strict %.3f), "
                  "precision %.3f recall %.3f at %.2f (%d of its detections on don't-care boxes), %.1f ms per image\n",
                  de_model.c_str(), det->nms_iou(), (dn / de_list).c_str(), e.images, e.piles, e.ground_truth, e.dont_care, de_iou, e.ap,
                  e.ap_lo, e.ap_hi, e.ap_strict,
                  e.precision, e.recall, de_threshold, e.dont_care_matched, e.ms_per_image);
      return 0;
    }
    if (tr->parsed()) {
      int w = 0, h = 0;
      char x = 0;
      std::string rest;
      std::istringstream in(input);
      // 0x0 read as auto, and 192x160abc as 192x160, before.
      if (input != "auto" && (!(in >> w >> x >> h) || x != 'x' || (in >> rest) || w < 32 || h < 32 || w > 4096 ||
                              h > 4096))
        throw make_error("--input " + input, "not WxH with W and H from 32 to 4096", "Use e.g. 192x160, or auto");
      topt.net.width = w;
      topt.net.height = h;
      topt.command = command_line(argc, argv);
      const TrainReport r = run_training(topt);
      std::printf("train %s: %d iterations, final avg loss %.3f, %d checkpoints; best AP@0.5 %.3f at iteration %d "
                  "(valid split), %.0f s\n",
                  topt.out.c_str(), r.iterations_run, r.final_loss, r.checkpoints, r.best_ap, r.best_iteration,
                  r.wall_s);
      return 0;
    }
    if (ds->parsed()) {
      parse_formats(formats, dopt);
      parse_shard(shard, dopt);
      const DatasetReport r = run_dataset(dopt);
      std::string finished;  // what the last scene's run writes, of the chosen formats
      if (r.finalized) {
        for (const auto& [on, what] : {std::pair{dopt.coco, "COCO"}, std::pair{dopt.darknet, "Darknet lists"},
                                       std::pair{dopt.bop, "models / BOP targets"}})
          if (on) finished += std::string(finished.empty() ? "" : " / ") + what;
        finished = "; all scenes done, " + finished + " written";
      }
      std::printf("dataset %s: %d frames written, %d already done, %d scenes in shard %s, %.1f s (%.2f frames/s)%s\n",
                  dopt.out.c_str(), r.frames_written, r.frames_skipped, r.scenes_in_shard, shard.c_str(), r.wall_s,
                  r.frames_written / std::max(r.wall_s, 1e-9), finished.c_str());
      std::printf("  time%s: physics %.1f s, render + ground truth %.1f s, writing %.1f s (%.1f frames/s)\n",
                  r.jobs > 1 ? (", summed over " + std::to_string(r.jobs) + " scenes side by side").c_str() : "",
                  r.physics_s, r.render_s, r.write_s, r.frames_written / std::max(r.write_s, 1e-9));
      return 0;
    }
  } catch (const Error& e) {
    std::fprintf(stderr, "binpick: error: %s\n", e.what());
    return 1;
  } catch (const fs::filesystem_error& e) {
    // A path this user may not read or write, or one that went away while
    // binpick ran: the user's to fix, not a fault of binpick's.
    std::fprintf(stderr, "binpick: error: %s: %s. Check the path and its permissions\n",
                 e.path1().c_str(), e.code().message().c_str());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "binpick: internal error: %s (please report it)\n", e.what());
    return 3;
  }
  return 0;
}
