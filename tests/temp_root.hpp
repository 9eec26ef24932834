// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
// The test process's scratch folder: one per process (ctest runs test cases as parallel processes),
// removed when the process exits so repeated runs do not fill the temp directory. Set
// SLIDEMAP_KEEP_TEST_FILES to keep it for a post-mortem.
#include <cstdlib>
#include <filesystem>
#include <string>
#include <system_error>

#include <unistd.h>

namespace slidemap::testing {

inline const std::filesystem::path& process_temp_root(const std::string& module) {
  struct Root {
    std::filesystem::path path;
    ~Root() {
      std::error_code ec;
      if (!std::getenv("SLIDEMAP_KEEP_TEST_FILES")) std::filesystem::remove_all(path, ec);
    }
  };
  static const Root root{std::filesystem::temp_directory_path() /
                         ("slidemap_test_" + module + "_" + std::to_string(::getpid()))};
  return root.path;
}

}  // namespace slidemap::testing
