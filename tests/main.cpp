// The tests' main: Catch2's, then this process's scratch directory removed
// (tests/support/scratch.hpp), whatever the tests' outcome.
#define CATCH_CONFIG_RUNNER
#include <catch2/catch.hpp>
#include <filesystem>
#include <system_error>

#include "tests/support/scratch.hpp"

int main(int argc, char* argv[]) {
  const int result = Catch::Session().run(argc, argv);
  std::error_code ignored;
  std::filesystem::remove_all(crowddrone::test::scratch_root_path(), ignored);
  return result;
}
