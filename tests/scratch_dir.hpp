#pragma once
// Where tests write their files: TMPDIR/binpick_<suite>_<pid>/, one folder
// per test process (ctest runs each test in its own process, in parallel).
// It is removed when the process exits, so repeated runs do not fill /tmp;
// it is kept, and its path printed, when a test failed or
// BINPICK_KEEP_TEST_FILES is set, for a look at what the test wrote.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <system_error>
#include <utility>

namespace binpick::test {

inline std::filesystem::path scratch_root(const std::string& suite) {
  struct Root {
    std::filesystem::path dir;
    explicit Root(std::filesystem::path d) : dir(std::move(d)) { std::filesystem::create_directories(dir); }
    ~Root() {
      std::error_code ec;
      if (::testing::UnitTest::GetInstance()->Failed() || std::getenv("BINPICK_KEEP_TEST_FILES")) {
        std::fprintf(stderr, "test files kept in %s\n", dir.c_str());
        return;
      }
      std::filesystem::remove_all(dir, ec);
    }
  };
  // Constructed after gtest's UnitTest, so destroyed before it.
  static const Root root(std::filesystem::temp_directory_path() / ("binpick_" + suite + "_" + std::to_string(::getpid())));
  return root.dir;
}

}  // namespace binpick::test
