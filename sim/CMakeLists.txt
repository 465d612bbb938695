# sim/physics: Bullet appears only here (bin, drop, settle, remove, re-settle).
add_library(binpick_physics physics/pile.cpp physics/collision_shapes.cpp)
target_link_libraries(binpick_physics PUBLIC binpick_types binpick_model
                      PRIVATE PkgConfig::BULLET ${BULLET_HACD_LIB})
target_include_directories(binpick_physics PRIVATE ${BULLET_INCLUDE_DIRS})

# sim/render: Embree appears only here (scene BVH, ray casting).
add_library(binpick_render render/ray_scene.cpp)
target_link_libraries(binpick_render PUBLIC binpick_types binpick_model PRIVATE embree)

# sim/sensor: Kinect v2 camera + ToF noise + IR model.
add_library(binpick_sensor sensor/tof_sensor.cpp)
target_link_libraries(binpick_sensor PUBLIC binpick_types binpick_render PRIVATE TBB::tbb opencv_imgproc)

# sim/scene: the built world (pile + ray scene + sensor) and ground truth per frame.
add_library(binpick_scene scene/ground_truth.cpp scene/world.cpp)
target_link_libraries(binpick_scene PUBLIC binpick_physics binpick_render binpick_sensor)

# binpick_sim: the virtual world as one link target.
add_library(binpick_sim INTERFACE)
target_link_libraries(binpick_sim INTERFACE binpick_physics binpick_render binpick_sensor binpick_scene)
