// A per-process scratch folder for tests that write files. gtest_discover_tests runs each test
// in its own process, so a folder named by pid and never removed leaks one per test: this one
// is removed when the process exits.
#pragma once

#include <filesystem>
#include <string>
#include <system_error>
#include <unistd.h>

namespace blobtex::test {

// The folder temp/<prefix><pid>, created on first use and removed (with its contents) at exit.
inline const std::filesystem::path& scratch_dir(const std::string& prefix) {
  struct Folder {
    std::filesystem::path path;
    explicit Folder(const std::string& p)
        : path(std::filesystem::temp_directory_path() / (p + std::to_string(::getpid()))) {
      std::filesystem::remove_all(path);
      std::filesystem::create_directories(path);
    }
    ~Folder() {
      std::error_code ec;
      std::filesystem::remove_all(path, ec);
    }
  };
  static const Folder folder(prefix);
  return folder.path;
}

}  // namespace blobtex::test
