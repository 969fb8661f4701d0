// Where a test writes its files: one directory per test process
// (TMPDIR/crowddrone-test-PID), made on first use and removed when the
// process's tests end (tests/main.cpp), so that runs leave nothing in /tmp.
// A process that crashes leaves its directory behind, as evidence.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>

namespace crowddrone::test {

/// Where this process's directory is (nothing made).
inline std::filesystem::path scratch_root_path() {
  return std::filesystem::temp_directory_path() / ("crowddrone-test-" + std::to_string(::getpid()));
}

/// This process's directory (made on first use).
inline const std::filesystem::path& scratch_root() {
  static const std::filesystem::path root = [] {
    const std::filesystem::path r = scratch_root_path();
    std::filesystem::create_directories(r);
    return r;
  }();
  return root;
}

/// An empty directory NAME in it (emptied when it was there).
inline std::filesystem::path scratch_dir(const std::string& name) {
  const std::filesystem::path d = scratch_root() / name;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

/// The path of a file NAME in it (nothing made but the directory).
inline std::filesystem::path scratch_file(const std::string& name) { return scratch_root() / name; }

}  // namespace crowddrone::test
