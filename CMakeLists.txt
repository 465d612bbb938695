cmake_minimum_required(VERSION 3.22)
project(binpick VERSION 0.1.0 LANGUAGES CXX)

# Options first: tests and benchmarks are opt-in so that `scripts/demo.sh`
# builds only what it runs.
option(BINPICK_BUILD_TESTS "Build the GoogleTest suites (ctest)" OFF)
option(BINPICK_BUILD_BENCHMARKS "Build the Google Benchmark targets in bench/perf" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

# Warnings on everywhere. Never add native-CPU or AVX flags here: Debian's PCL is
# built for baseline x86-64 and mixed Eigen alignment crashes inside RANSAC
# (see TOOLCHAIN.md).
add_compile_options(-Wall -Wextra -Wpedantic)

# --- dependencies (all Debian packages, installed by scripts/setup.sh) -------
find_package(PkgConfig REQUIRED)
pkg_check_modules(BULLET REQUIRED IMPORTED_TARGET bullet)
find_library(BULLET_HACD_LIB NAMES HACD REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(embree 3 REQUIRED)
find_package(TBB REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs dnn)
find_package(assimp 5 REQUIRED)
find_package(CLI11 2 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(yaml-cpp 0.7 REQUIRED)
find_package(spdlog 1.10 REQUIRED)
# PCL without VTK (TOOLCHAIN.md); only pipeline/geometry and pipeline/register see it.
set(CMAKE_DISABLE_FIND_PACKAGE_VTK ON)
find_package(PCL 1.13 REQUIRED COMPONENTS common kdtree search sample_consensus segmentation registration)

# --- modules: one library target per folder (DESIGN.md) ---------------------
# Dependency direction: pipeline/types <- pipeline <- sim <- bench <- CLI.
add_subdirectory(pipeline)
add_subdirectory(sim)
add_subdirectory(bench)

if(BINPICK_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
