// What every harness shares: an invariant that does not hold is a crash
// (libFuzzer keeps the input and reports it like any other).
#pragma once

#include <cstdio>
#include <cstdlib>

namespace crowddrone::fuzz {

[[noreturn]] inline void broken(const char* what, const char* file, int line) {
  std::fprintf(stderr, "%s:%d: invariant broken: %s\n", file, line, what);
  std::abort();
}

}  // namespace crowddrone::fuzz

/// Aborts (a finding) when `condition` is false.
#define FUZZ_CHECK(condition, what) \
  ((condition) ? void(0) : ::crowddrone::fuzz::broken(what, __FILE__, __LINE__))
