include(GoogleTest)

function(binpick_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE binpick_bench GTest::gtest_main nlohmann_json::nlohmann_json)
  target_compile_definitions(${name} PRIVATE BINPICK_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                             BINPICK_EXE="$<TARGET_FILE:binpick>")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

binpick_test(model_test model_test.cpp)
binpick_test(config_test config_test.cpp)
binpick_test(physics_test physics_test.cpp)
binpick_test(cli_test cli_test.cpp)
add_dependencies(cli_test binpick)
binpick_test(sensor_test sensor_test.cpp)
binpick_test(dataset_test dataset_test.cpp)
binpick_test(register_test register_test.cpp)
target_link_libraries(register_test PRIVATE binpick_register)
