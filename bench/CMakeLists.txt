# bench/config: experiment YAML -> ExperimentSpec (strict, errors name file + key path).
add_library(binpick_bench_config config/experiment.cpp config/sensor_profile.cpp)
target_link_libraries(binpick_bench_config PUBLIC binpick_types binpick_model binpick_physics binpick_sensor binpick_encode
                      PRIVATE binpick_config_yaml nlohmann_json::nlohmann_json)

# bench/metrics: BOP pose errors and scores. Eigen and the object model only.
add_library(binpick_metrics metrics/pose_error.cpp metrics/scores.cpp)
target_link_libraries(binpick_metrics PUBLIC binpick_model Eigen3::Eigen)

# bench/report: images and summaries (OpenCV).
add_library(binpick_report report/height_map.cpp report/plot.cpp)
target_link_libraries(binpick_report PUBLIC binpick_types binpick_model ${OpenCV_LIBS})
target_include_directories(binpick_report PUBLIC ${OpenCV_INCLUDE_DIRS})

# bench/experiments: jobs behind the CLI commands (scene, ...).
add_library(binpick_experiments experiments/scene_job.cpp experiments/render_job.cpp experiments/sim_source.cpp
            experiments/oracle_detector.cpp)
target_link_libraries(binpick_experiments PUBLIC binpick_bench_config binpick_sim binpick_report binpick_pipeline
                      PRIVATE nlohmann_json::nlohmann_json)

# bench/dataset: BOP, COCO and Darknet/YOLO writers and readers.
add_library(binpick_dataset dataset/coco_rle.cpp dataset/dataset_job.cpp dataset/bop_reader.cpp)
target_link_libraries(binpick_dataset PUBLIC binpick_experiments binpick_encode binpick_sources
                      PRIVATE nlohmann_json::nlohmann_json TBB::tbb)

# bench/train: the detector network's cfg, darknet training (a subprocess:
# darknet.h is never included) and evaluation (AP on a Darknet split).
add_library(binpick_train train/darknet_cfg.cpp train/evaluate.cpp train/train_job.cpp)
target_link_libraries(binpick_train PUBLIC binpick_types binpick_detect
                      PRIVATE opencv_imgcodecs opencv_imgproc nlohmann_json::nlohmann_json)

# bench/experiments/run_job: `binpick run` (the pipeline over a frame source);
# capture_job: `binpick capture` (live Kinect v2 frames into a BOP scene folder);
# noise_job: `binpick noise` (sensor noise statistics of a still scene, simulated or recorded);
# sensor_fit: `binpick noise --fit` (the sensor profile under which a config's scene shows a recording's noise);
# pose_average: a pose averaged over frames of the still bin (run --average, bench --average-frames).
add_library(binpick_run experiments/run_job.cpp experiments/capture_job.cpp experiments/noise_job.cpp
            experiments/sensor_fit.cpp experiments/pose_average.cpp)
target_link_libraries(binpick_run PUBLIC binpick_dataset binpick_pipeline binpick_metrics
                      PRIVATE nlohmann_json::nlohmann_json)

# bench/experiments/bench_job: `binpick bench` (the paper's pick loop, scored; its shards and their merge).
add_library(binpick_bench_job experiments/bench_job.cpp experiments/bench_shard.cpp)
target_link_libraries(binpick_bench_job PUBLIC binpick_run binpick_metrics PRIVATE nlohmann_json::nlohmann_json TBB::tbb)

# bench/eval: `binpick eval` (BOP scores of a results CSV on a BOP dataset).
add_library(binpick_eval eval/eval_job.cpp)
target_link_libraries(binpick_eval PUBLIC binpick_metrics PRIVATE binpick_dataset nlohmann_json::nlohmann_json)

add_library(binpick_bench INTERFACE)
target_link_libraries(binpick_bench INTERFACE binpick_experiments binpick_dataset binpick_sources binpick_run binpick_train
                      binpick_bench_job binpick_metrics binpick_eval)

# The CLI: CLI11 is seen only by this file (compile cost, TOOLCHAIN.md).
add_executable(binpick cli/main.cpp)
target_link_libraries(binpick PRIVATE binpick_bench CLI11::CLI11 spdlog::spdlog)
target_compile_definitions(binpick PRIVATE BINPICK_VERSION="${PROJECT_VERSION}")

if(BINPICK_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_executable(binpick_perf_physics perf/physics_bench.cpp)
  target_link_libraries(binpick_perf_physics PRIVATE binpick_bench benchmark::benchmark)
  target_compile_definitions(binpick_perf_physics PRIVATE
                             BINPICK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_executable(binpick_perf_render perf/render_bench.cpp)
  target_link_libraries(binpick_perf_render PRIVATE binpick_bench benchmark::benchmark)
  target_compile_definitions(binpick_perf_render PRIVATE BINPICK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_executable(binpick_perf_pipeline perf/pipeline_bench.cpp)
  target_link_libraries(binpick_perf_pipeline PRIVATE binpick_bench benchmark::benchmark)
  target_compile_definitions(binpick_perf_pipeline PRIVATE BINPICK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
