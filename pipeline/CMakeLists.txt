# pipeline/types: the sensor contract (Frame, CameraModel), poses, errors,
# atomic file output (Eigen and OpenCV only).
add_library(binpick_types types/atomic_file.cpp types/camera.cpp)
target_include_directories(binpick_types PUBLIC ${PROJECT_SOURCE_DIR} ${OpenCV_INCLUDE_DIRS})
target_link_libraries(binpick_types PUBLIC Eigen3::Eigen opencv_core)

# pipeline/config: the one place that knows YAML (strict reader: file, key path, line).
add_library(binpick_config_yaml config/yaml_reader.cpp)
target_link_libraries(binpick_config_yaml PUBLIC binpick_types PRIVATE yaml-cpp)

# pipeline/model: object models (mesh + object.yaml), ring generator, mesh checks.
# assimp appears only here.
add_library(binpick_model model/mesh.cpp model/mesh_io.cpp model/ring.cpp model/object_model.cpp)
target_link_libraries(binpick_model PUBLIC binpick_types PRIVATE binpick_config_yaml assimp::assimp yaml-cpp)

# pipeline/encode: the paper's 3-channel encoding (2.1) and depth filter (2.2).
add_library(binpick_encode encode/encode.cpp encode/floor.cpp)
target_link_libraries(binpick_encode PUBLIC binpick_types)

# pipeline/geometry: back-projection, plane fit + shift (3.1). PCL inside the .cpp only.
add_library(binpick_geometry geometry/geometry.cpp)
target_link_libraries(binpick_geometry PUBLIC binpick_types PRIVATE ${PCL_LIBRARIES})
target_include_directories(binpick_geometry SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(binpick_geometry PRIVATE ${PCL_DEFINITIONS})

# pipeline/register: PCL ICP (the reference) and the fast point-to-plane path (3.2).
find_package(nanoflann 1.4 REQUIRED)
add_library(binpick_register register/register.cpp)
target_link_libraries(binpick_register PUBLIC binpick_geometry binpick_model opencv_imgproc
                      PRIVATE ${PCL_LIBRARIES} nanoflann::nanoflann)
target_include_directories(binpick_register SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
# GCC 12 false -Warray-bounds from Eigen inside PCL ICP (TOOLCHAIN.md): this file only.
set_source_files_properties(register/register.cpp PROPERTIES COMPILE_OPTIONS "-Wno-array-bounds")

# pipeline/sources: frame sources (recorded BOP folders, a live Kinect v2) and
# the temporal fusion of a static scene's frames.
add_library(binpick_sources sources/file_source.cpp sources/freenect2_source.cpp sources/temporal_fusion.cpp)
target_link_libraries(binpick_sources PUBLIC binpick_types PRIVATE nlohmann_json::nlohmann_json opencv_imgcodecs)
# libfreenect2 is not a Debian package: the live source is built only when
# its CMake config is found (-Dfreenect2_DIR=PREFIX/lib/cmake/freenect2); it
# sets freenect2_LIBRARIES / freenect2_INCLUDE_DIRS, no imported target
# (TOOLCHAIN.md). Only freenect2_source.cpp sees its headers.
find_package(freenect2 CONFIG QUIET)
if(freenect2_FOUND)
  message(STATUS "binpick: live Kinect v2 source with libfreenect2 ${freenect2_VERSION} (${freenect2_DIR})")
  set_source_files_properties(sources/freenect2_source.cpp PROPERTIES COMPILE_DEFINITIONS BINPICK_HAVE_FREENECT2)
  target_include_directories(binpick_sources SYSTEM PRIVATE ${freenect2_INCLUDE_DIRS})
  target_link_libraries(binpick_sources PRIVATE ${freenect2_LIBRARIES})
else()
  message(STATUS "binpick: no libfreenect2 (freenect2_DIR unset): the live Kinect v2 source is off")
endif()

# pipeline/detect: the Detector interface, YOLO through OpenCV DNN (2.3) and
# the geometric baseline. OpenCV DNN appears only in yolo_detector.cpp.
add_library(binpick_detect detect/geometric_detector.cpp detect/yolo_detector.cpp)
target_link_libraries(binpick_detect PUBLIC binpick_types binpick_model binpick_encode PRIVATE opencv_imgproc opencv_dnn)

# pipeline/filter: the recursive depth-based filter around a detector (2.2).
add_library(binpick_filter filter/depth_filter_search.cpp)
target_link_libraries(binpick_filter PUBLIC binpick_encode binpick_detect)

# pipeline/verify: does a pose explain the depth image, is its object free on top?
add_library(binpick_verify verify/verify.cpp)
target_link_libraries(binpick_verify PUBLIC binpick_register PRIVATE opencv_imgproc)

# The pipeline, section by section (Pipeline::process).
add_library(binpick_pipeline pipeline.cpp)
target_link_libraries(binpick_pipeline PUBLIC binpick_filter binpick_detect binpick_geometry binpick_register
                      binpick_verify binpick_sources PRIVATE TBB::tbb)
