#pragma once
// What `binpick bench` keeps of a run before it writes its report, and the
// shard file that carries it between machines (`bench --shard i/N`, then
// `bench --merge`). Internal to bench/experiments.
//
// Piles are independent (pile t's seed is mix(seed, t)), so shard i of N
// runs the piles t with t % N == i, and writes OUT/shard.json plus its
// overlay PNGs. `--merge` reads every shard of one command, puts the piles
// back in order and writes what one run of that command writes:
// per_pick.csv, summary.json and every PNG byte for byte, report.md too
// except its wall-clock times (and the thread count beside them).
#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <utility>
#include <vector>

#include "bench/experiments/bench_job.hpp"
#include "bench/metrics/scores.hpp"
#include "pipeline/pipeline.hpp"

namespace binpick {

struct TestResult {
  int test = 0;  // pile index (0-based)
  std::vector<PickScore> picks;
  int pickable_frames = 0;  // frames with a topmost object in the bin
  int left_in_bin = 0, objects = 0;
  std::string stop;  // why the loop ended
  // encode: follow_floor: each pipeline frame's shift of the working area
  // (FloorShift), and how many frames showed too little floor to read one.
  std::vector<double> floor_shift_mm;
  int floor_unmeasured = 0;
  // bench: skip_failed_spots: the spots where a pick took nothing out, and
  // the estimates later frames had there (left out of their pick pools).
  int failed_spots = 0, skipped_estimates = 0;
};

struct Overlay {
  std::string name;  // overlays/...png
  int test = 0, pick = 0;
  bool tp = false;
  cv::Mat image;
};

struct ConfigRun {
  std::string name, detector;
  uint64_t seed = 0;  // of the piles
  std::vector<TestResult> tests;
  std::vector<metrics::ImageErrors> bop_images;  // every frame's, for ar_counts (not in shard files)
  metrics::ArCounts ar_counts;
  StageTimes time_ms;  // summed over frames
  int frames = 0, detector_runs = 0;
  int capture_frames = 1;   // sensor frames fused into each pipeline frame
  int average_frames = 1;   // pipeline frames whose poses of the picked object are averaged
  long averaged_poses = 0;  // poses that went into the picks' averages, summed
  int jobs = 1;             // piles run side by side (BenchOptions::jobs; times only)
  std::string randomized;   // the config's randomize: ranges, as the report says them; empty: unset
  bool follows_floor = false;  // encode: follow_floor (TestResult::floor_shift_mm)
  bool skips_failed_spots = false;  // bench: skip_failed_spots (TestResult::failed_spots)
  std::vector<Overlay> overlays;  // in (test, pick) order
  metrics::ArScores ar;
};

// One config under one variant ("" without --sweep).
struct VariantRun {
  std::string variant, class_name;
  ConfigRun run;
};

// What a shard was run with. Shards merge only when all but `index` agree.
struct ShardHeader {
  std::string rerun_command;  // the command without --shard and --out
  std::string sweep;
  int overlays = 4;
  int index = 0, count = 1;
};

// Writes the named files (paths inside OUT, overlays/ made), each
// atomically; a failed write removes what it wrote.
void write_bench_files(const std::filesystem::path& out,
                       const std::vector<std::pair<std::string, std::vector<unsigned char>>>& files);

// Writes OUT/shard.json and OUT/overlays/*.png (the folder must be new or
// empty); a failed write leaves nothing.
void write_shard(const std::filesystem::path& out, const ShardHeader& header, const std::vector<VariantRun>& runs);

// For --shard with --resume (a retried cluster task): true when OUT already
// holds this shard's shard.json, so there is nothing to do. False when OUT
// is new, or held only what a write cut short leaves (overlay PNGs, hidden
// temporary files), which it removes so the shard runs again. Throws
// binpick::Error, touching nothing, when OUT holds another shard's file.
bool shard_already_done(const std::filesystem::path& out, const ShardHeader& want);

// Reads the shards of one command, checks that they are shards 0..N-1 of
// it, each once, and merges them: piles in order, sums added, the first
// `overlays` TP and FP overlays in (test, pick) order. Throws
// binpick::Error naming the folder.
std::vector<VariantRun> merge_shards(const std::vector<std::filesystem::path>& shards, ShardHeader& header);

}  // namespace binpick
