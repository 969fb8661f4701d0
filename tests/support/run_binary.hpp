// Runs the real crowddrone binary with arguments and standard input, and
// collects its exit status and what it printed.
#pragma once

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "tests/support/scratch.hpp"

struct BinaryResult {
  int status = -1;
  std::string out, err;
};

inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

inline BinaryResult run_binary(const std::string& args, const std::string& input = "") {
  const auto dir = crowddrone::test::scratch_dir("cli-run");
  { std::ofstream(dir / "in") << input; }
  const std::string cmd = std::string(CROWDDRONE_BIN) + " " + args + " < " + (dir / "in").string() +
                          " > " + (dir / "out").string() + " 2> " + (dir / "err").string();
  const int raw = std::system(cmd.c_str());
  BinaryResult r{WIFEXITED(raw) ? WEXITSTATUS(raw) : -1, slurp(dir / "out"), slurp(dir / "err")};
  std::filesystem::remove_all(dir);
  return r;
}
