// The tests' main: Catch2's, then this process's scratch directory removed
// (tests/support/scratch.hpp), whatever the tests' outcome.
#define CATCH_CONFIG_RUNNER
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <string>
#include <system_error>

int main(int argc, char* argv[]) {
  const int result = Catch::Session().run(argc, argv);
  std::error_code ignored;
  std::filesystem::remove_all(
      std::filesystem::temp_directory_path() / ("crowddrone-test-" + std::to_string(::getpid())),
      ignored);
  return result;
}
