#include "bench/train/train_job.hpp"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <regex>
#include <sstream>

#include "bench/train/evaluate.hpp"
#include "pipeline/detect/yolo_detector.hpp"
#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"

namespace binpick {
namespace fs = std::filesystem;

namespace {

std::vector<std::string> lines_of(const fs::path& p) {
  std::vector<std::string> out;
  std::ifstream in(p);
  for (std::string l; std::getline(in, l);)
    if (!l.empty()) out.push_back(l);
  return out;
}

bool on_path(const std::string& exe) {
  if (exe.find('/') != std::string::npos) return fs::exists(exe);
  const char* path = std::getenv("PATH");
  std::istringstream in(path ? path : "");
  for (std::string dir; std::getline(in, dir, ':');)
    if (!dir.empty() && fs::exists(fs::path(dir) / exe)) return true;
  return false;
}

std::string quoted(const fs::path& p) {
  std::string s = "'";
  for (char c : p.string()) s += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return s + "'";
}

// Average loss per iteration as a PNG line plot.
std::vector<unsigned char> loss_plot(const std::vector<std::pair<int, double>>& avg) {
  const int W = 640, H = 360, L = 50, B = 30;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  double hi = 0;
  for (const auto& [i, v] : avg) hi = std::max(hi, v);
  const int last = avg.empty() ? 1 : std::max(1, avg.back().first);
  cv::line(img, {L, H - B}, {W - 10, H - B}, {0, 0, 0});
  cv::line(img, {L, 10}, {L, H - B}, {0, 0, 0});
  for (size_t k = 1; k < avg.size(); ++k) {
    const auto pt = [&](const std::pair<int, double>& a) {
      return cv::Point(L + (W - 10 - L) * a.first / last, H - B - static_cast<int>((H - B - 10) * a.second / std::max(hi, 1e-9)));
    };
    cv::line(img, pt(avg[k - 1]), pt(avg[k]), {200, 80, 0}, 1, cv::LINE_AA);
  }
  char t[96];
  std::snprintf(t, sizeof(t), "avg loss (max %.1f) over %d iterations", hi, last);
  cv::putText(img, t, {L + 10, 25}, cv::FONT_HERSHEY_SIMPLEX, 0.5, {0, 0, 0}, 1, cv::LINE_AA);
  std::vector<unsigned char> buf;
  cv::imencode(".png", img, buf);
  return buf;
}

}  // namespace

std::string nms_text(float nms_iou) {
  char b[16];
  std::snprintf(b, sizeof(b), "%.2f\n", nms_iou);
  return b;
}

fs::path darknet_folder(const fs::path& dataset) {
  const fs::path d = fs::absolute(dataset);
  return fs::is_regular_file(d / "darknet" / "obj.names") ? d / "darknet" : d;
}

TrainReport run_training(const TrainOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  // Inputs first: nothing is written before they are checked.
  if (!fs::is_directory(o.dataset)) throw make_error(o.dataset.string(), "dataset folder not found", "Check --dataset");
  const fs::path dataset = darknet_folder(o.dataset), out = fs::absolute(o.out);
  const std::vector<std::string> names = lines_of(dataset / "obj.names");
  const std::vector<std::string> train = lines_of(dataset / "train.txt");
  if (names.empty() || train.empty())
    throw make_error(dataset.string(), "not a binpick Darknet dataset, or empty (obj.names / train.txt)",
                     "Make one with binpick dataset --format darknet");
  if (lines_of(dataset / "valid.txt").empty())
    throw make_error((dataset / "valid.txt").string(), "no validation images",
                     "Make a dataset with more scenes (dataset.valid_fraction of them go to valid.txt)");
  YoloNetSpec net = o.net;
  net.classes = static_cast<int>(names.size());
  const bool has_roi = fs::is_regular_file(dataset / "roi.txt");
  if (net.width <= 0 || net.height <= 0) {  // auto: the working area, rounded up to the net's stride
    if (!has_roi)
      throw make_error((dataset / "roi.txt").string(), "--input auto needs the working area of the dataset",
                       "Pass --input WxH, or remake the dataset with this binpick (it writes roi.txt)");
    const cv::Rect roi = read_roi(dataset / "roi.txt");
    net.width = (roi.width + 31) / 32 * 32;
    net.height = (roi.height + 31) / 32 * 32;
  }
  const std::string cfg_text = yolo_cfg(net);  // validates the net
  {  // Labels of the training list in [0, 1]: evaluating them reads and checks them.
    struct None : Detector {
      std::vector<Detection> detect(const cv::Mat&, const Frame&) override { return {}; }
      std::string name() const override { return "none"; }
    } none;
    evaluate_detector(none, dataset, "train.txt", net.classes);
  }
  if (!o.init_weights.empty()) {  // before darknet runs: a mismatch would only show as garbage training
    std::error_code e;
    const auto size = fs::file_size(o.init_weights, e);
    if (e) throw make_error(o.init_weights.string(), "cannot read the initial weights", "Check the path");
    // darknet's header: major, minor, revision (int32), then `seen` (8 bytes from version 0.2 on).
    const uintmax_t want = 20 + 4 * yolo_parameter_count(net);
    if (size != want)
      throw make_error(o.init_weights.string(),
                       "does not match the generated network (" + std::to_string(size) + " bytes, the cfg needs " +
                           std::to_string(want) + ")",
                       "Pass weights trained with the same --input and network");
  }
  if (!on_path(o.darknet))
    throw make_error("darknet", "not installed (not on PATH)", "Run scripts/setup.sh (Debian package darknet)");
  std::error_code ec;
  if (fs::exists(out, ec) && !fs::is_empty(out, ec))
    throw make_error(out.string(), "output folder exists and is not empty", "Choose a new --out");

  const std::string name = out.filename().string();
  const auto created = create_directories_tracked(out / "backup");
  TrainReport rep;
  std::string log;
  std::vector<std::pair<int, double>> avg;
  try {
    write_file_atomic(out / (name + ".cfg"), cfg_text);
    std::string names_text;
    for (const auto& n : names) names_text += n + "\n";
    write_file_atomic(out / (name + ".names"), names_text);
    if (has_roi) write_file_atomic(out / "roi.txt", read_file(dataset / "roi.txt"));
    write_file_atomic(out / "train.data", "classes = " + std::to_string(net.classes) + "\ntrain = " +
                                              (dataset / "train.txt").string() + "\nvalid = " +
                                              (dataset / "valid.txt").string() + "\nnames = " +
                                              (out / (name + ".names")).string() + "\nbackup = " +
                                              (out / "backup").string() + "\n");
    // darknet opens the listed images relative to the working folder.
    const std::string cmd = "cd " + quoted(dataset) + " && " + o.darknet + " detector train " +
                            quoted(out / "train.data") + " " + quoted(out / (name + ".cfg")) +
                            (o.init_weights.empty() ? "" : " " + quoted(fs::absolute(o.init_weights)) + " -clear") +
                            " 2>&1";
    FILE* pipe = ::popen(cmd.c_str(), "r");
    if (!pipe) throw make_error("darknet", "cannot start", "Check that darknet runs");
    static const std::regex progress(R"(^\s*(\d+):\s*([0-9.naninf-]+),\s*([0-9.naninf-]+)\s+avg)");
    char buf[4096];
    std::string partial;
    while (std::fgets(buf, sizeof(buf), pipe)) {
      partial += buf;
      if (partial.empty() || partial.back() != '\n') continue;
      log += partial;
      std::smatch m;
      if (std::regex_search(partial, m, progress)) {
        rep.iterations_run = std::stoi(m[1]);
        rep.final_loss = std::atof(m[3].str().c_str());
        avg.emplace_back(rep.iterations_run, rep.final_loss);
        if (rep.iterations_run % 50 == 0 || rep.iterations_run == net.iterations)
          std::fprintf(stderr, "train: iteration %d/%d, avg loss %.3f\n", rep.iterations_run, net.iterations,
                       rep.final_loss);
      }
      partial.clear();
    }
    const int status = ::pclose(pipe);
    write_file_atomic(out / "train.log", log);
    write_file_atomic(out / "loss.png", loss_plot(avg));
    if (status != 0 || rep.iterations_run < net.iterations) {
      // darknet's last words, since nothing is kept on failure.
      const std::string tail = log.substr(log.size() > 400 ? log.size() - 400 : 0);
      throw make_error("darknet", "training stopped at iteration " + std::to_string(rep.iterations_run) + " of " +
                                      std::to_string(net.iterations) + " (exit status " + std::to_string(status) +
                                      "); its output ended with:\n" + tail,
                       "Fix the cause above and rerun");
    }
    // Every checkpoint, through the pipeline's detector; the best AP wins.
    nlohmann::ordered_json ev = {{"command", o.command}, {"dataset", dataset.string()}, {"checkpoints", nlohmann::ordered_json::array()}};
    fs::path best;
    std::vector<fs::path> ckpts;
    for (const auto& e : fs::directory_iterator(out / "backup"))
      if (e.path().extension() == ".weights") ckpts.push_back(e.path());
    std::sort(ckpts.begin(), ckpts.end());
    rep.best_ap = -1;
    for (const fs::path& w : ckpts) {
      YoloParams yp;
      yp.score_threshold = 0.005f;  // AP needs the low-scoring detections too
      YoloDetector det(out / (name + ".cfg"), w, names, yp);
      const DetectionEval r = evaluate_detector(det, dataset, "valid.txt", net.classes);
      std::smatch m;
      const std::string stem = w.stem().string();
      static const std::regex it_re(R"(_(\d+)$)");
      const int it = std::regex_search(stem, m, it_re) ? std::stoi(m[1]) : net.iterations;  // _final
      ev["checkpoints"].push_back({{"file", w.filename().string()}, {"iteration", it}, {"ap50", r.ap},
                                   {"ap50_ci95", {r.ap_lo, r.ap_hi}}, {"ap50_strict", r.ap_strict}, {"precision_at_0.25", r.precision}, {"recall_at_0.25", r.recall},
                                   {"ms_per_image", r.ms_per_image}});
      if (r.ap > rep.best_ap || (r.ap == rep.best_ap && it > rep.best_iteration)) {
        rep.best_ap = r.ap;
        rep.best_iteration = it;
        best = w;
      }
      ++rep.checkpoints;
    }
    if (best.empty()) throw make_error("darknet", "wrote no weights", "Check its output in a manual run");
    fs::copy_file(best, out / (name + ".weights.tmp"), fs::copy_options::overwrite_existing);
    fs::rename(out / (name + ".weights.tmp"), out / (name + ".weights"));
    // Then the NMS overlap for that checkpoint, on the same split (the
    // checkpoints above are compared at darknet's 0.45).
    YoloParams yp;
    yp.score_threshold = 0.005f;
    yp.roi = cv::Rect(0, 0, 1 << 20, 1 << 20);  // the dataset's images are already the crop
    const NmsChoice nms = choose_nms_iou(out, yp, dataset, "valid.txt", net.classes);
    ev["nms"] = nlohmann::ordered_json::array();
    for (const auto& [iou, r] : nms.evals) {
      ev["nms"].push_back({{"nms_iou", std::round(iou * 100) / 100.0}, {"ap50", r.ap}, {"ap50_ci95", {r.ap_lo, r.ap_hi}}, {"ap50_strict", r.ap_strict},
                           {"precision_at_0.25", r.precision}, {"recall_at_0.25", r.recall}});
      if (iou == nms.best) rep.best_ap_at_nms = r.ap;
    }
    rep.nms_iou = nms.best;
    ev["best"] = {{"iteration", rep.best_iteration}, {"ap50", rep.best_ap}, {"nms_iou", std::round(rep.nms_iou * 100) / 100.0},
                  {"ap50_at_nms_iou", rep.best_ap_at_nms}};
    write_file_atomic(out / "nms.txt", nms_text(rep.nms_iou));
    write_file_atomic(out / "eval.json", ev.dump(2) + "\n");
    fs::remove_all(out / "backup");
    fs::remove(out / "train.data");
  } catch (...) {
    fs::remove_all(out / "backup", ec);
    for (const char* f : {"train.data", "eval.json", "roi.txt", "nms.txt"}) fs::remove(out / f, ec);
    for (const char* f : {"train.log", "loss.png"}) fs::remove(out / f, ec);
    for (const std::string ext : {".cfg", ".names", ".weights", ".weights.tmp"}) fs::remove(out / (name + ext), ec);
    remove_created_directories(created);
    throw;
  }
  rep.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return rep;
}

}  // namespace binpick
