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
#include <map>
#include <string>
#include <system_error>
#include <utility>

#include "pipeline/types/atomic_file.hpp"
#include "pipeline/types/error.hpp"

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

// Every regular file under `dir`, by its path inside it, with its bytes: two
// outputs that should be byte-identical compare as one value.
inline std::map<std::string, std::string> files_under(const std::filesystem::path& dir) {
  std::map<std::string, std::string> out;
  for (const auto& e : std::filesystem::recursive_directory_iterator(dir))
    if (e.is_regular_file()) out[std::filesystem::relative(e.path(), dir).string()] = binpick::read_file(e.path());
  return out;
}

// The message of the binpick::Error that `f` throws, or "no error".
template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const binpick::Error& e) {
    return e.what();
  }
  return "no error";
}

}  // namespace binpick::test
