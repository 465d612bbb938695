# sim/physics: Bullet appears only here (bin, drop, settle, remove, re-settle).
add_library(binpick_physics physics/pile.cpp physics/collision_shapes.cpp)
target_link_libraries(binpick_physics PUBLIC binpick_types binpick_model
                      PRIVATE PkgConfig::BULLET ${BULLET_HACD_LIB})
target_include_directories(binpick_physics PRIVATE ${BULLET_INCLUDE_DIRS})

# binpick_sim: the virtual world as one link target.
add_library(binpick_sim INTERFACE)
target_link_libraries(binpick_sim INTERFACE binpick_physics)
