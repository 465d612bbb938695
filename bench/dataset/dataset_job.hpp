#pragma once
// `binpick dataset`: synthetic training and evaluation sets from simulated
// piles, in BOP, COCO and Darknet/YOLO form.
//
// Layout of DIR:
//   camera.json, models/{obj_000001.ply, models_info.json}           BOP
//   test_targets_bop19.json                                          BOP 2019 targets of every frame
//       (instances >= 10 % visible; bop_toolkit's enumerate_test_targets.py)
//   train_pbr/SSSSSS/{scene_camera,scene_gt,scene_gt_info}.json       BOP, per scene
//   train_pbr/SSSSSS/{depth,ir,mask,mask_visib}/*.png                 BOP (+ ir)
//   train_pbr/SSSSSS/scene_gt_binpick.json                            binpick ids + topmost
//   images/SSSSSS_FFFFFF.png                                          COCO: encoded image (Eq. 1-2)
//   darknet/images/SSSSSS_FFFFFF[_tK].png                             Darknet: the encoded image
//       cropped to the bin's working area (bin_roi, native resolution), and
//       dataset.filter_variants depth-filtered copies (_t1, _t2, ...)
//   darknet/{labels/*.txt, train.txt, valid.txt, obj.data, obj.names, roi.txt}
//   darknet/ignore/*.txt                                              "don't care" boxes (evaluation only;
//       darknet never reads them), see DatasetSpec::dont_care_band
//   coco/instances_train_pbr.json                                     COCO (RLE masks)
//   .binpick/frames/SSSSSS_FFFFFF.json                                per-frame record
//
// Every file is written atomically. A frame is done once its record exists
// (written last), so --resume skips done frames and redoes nothing. Files
// that span scenes (COCO, Darknet lists, models) are written by whichever run
// finds every scene of the dataset done; --resume on a folder holding the
// union of shards completes them without rendering anything.
#include <filesystem>
#include <string>

#include "bench/config/experiment.hpp"
#include "pipeline/encode/floor.hpp"

namespace binpick {

struct DatasetOptions {
  std::filesystem::path config;
  std::filesystem::path sensor;  // a sensor profile instead of the config's (--sensor)
  std::filesystem::path out;
  int scenes = 1;
  int frames_per_scene = 1;
  // The frames of a scene: along a pick sequence (a random topmost object
  // removed and the pile re-settled before each next frame), or with
  // `still` the unchanged pile, each frame with its own sensor noise, as a
  // camera records a still bin (binpick capture; binpick run --fuse and
  // --average take such frames).
  bool still = false;
  bool bop = true, coco = true, darknet = true;
  int shard_index = 0, shard_count = 1;
  bool resume = false;
  bool progress = true;  // progress bar on stderr
  // Scenes written side by side (--jobs); 0: one per core. The output is
  // the same byte for byte whatever it is.
  int jobs = 0;
};

// Parses "bop,coco,darknet" and "i/N"; throws binpick::Error with the flag.
void parse_formats(const std::string& list, DatasetOptions& o);
void parse_shard(const std::string& text, DatasetOptions& o);
void parse_shard(const std::string& text, int& index, int& count);  // the same for any job (binpick bench)

struct DatasetReport {
  int frames_written = 0;
  int frames_skipped = 0;  // already done (--resume)
  int scenes_in_shard = 0;
  bool finalized = false;  // cross-scene files written
  double wall_s = 0;
  double physics_s = 0, render_s = 0, write_s = 0;  // where the time went, summed over the scenes
  int jobs = 1;  // scenes side by side
};

DatasetReport run_dataset(const DatasetOptions& options);

// The bin's working area in the image: the inner box from its floor to its
// wall tops, projected with the camera model, 4 px margin, clipped to the
// image. Darknet images are this crop; the detector gets it back from roi.txt.
cv::Rect bin_roi(const ExperimentSpec& spec);

// Registration's silhouette edge jitter for this sensor: RegisterParams'
// Kinect v2 default x the profile's lateral noise factor (0 when it is off).
double silhouette_sigma_for(const ExperimentSpec& spec);

// Working area of the encoder for this camera and bin: from the nearest wall
// top to the farthest floor corner, 10 mm margin each side.
EncodeParams encode_params_for(const ExperimentSpec& spec);

// The bin floor as this camera sees it, for the working area to follow
// (FloorParams::follow = the config's encode: follow_floor).
FloorParams floor_params_for(const ExperimentSpec& spec);

}  // namespace binpick
