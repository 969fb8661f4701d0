cmake_minimum_required(VERSION 3.25)
project(crowddrone VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Crowd-robotics server: a crowd steers a simulated quadcopter together")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

# ccache, where installed (scripts/setup installs it): a rebuild of what was
# built before, in this clone or another (CCACHE_BASEDIR makes the paths in
# the cache relative to the source tree), takes minutes less. Off with
# -DCROWDDRONE_CCACHE=OFF; a launcher given on the command line wins.
option(CROWDDRONE_CCACHE "Compile through ccache when it is installed" ON)
find_program(CROWDDRONE_CCACHE_PROGRAM ccache)
if(CROWDDRONE_CCACHE AND CROWDDRONE_CCACHE_PROGRAM AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER
      ${CMAKE_COMMAND} -E env CCACHE_BASEDIR=${PROJECT_SOURCE_DIR} CCACHE_NOHASHDIR=1
      ${CROWDDRONE_CCACHE_PROGRAM})
endif()

option(CROWDDRONE_BUILD_TESTS "Build the Catch2 tests" ON)
option(CROWDDRONE_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
option(CROWDDRONE_BUILD_FUZZERS "Build only the libFuzzer harnesses of tests/fuzz (the fuzz preset)" OFF)

# Warnings as errors for the project's own code only (never for dependencies).
add_library(crowddrone_warnings INTERFACE)
target_compile_options(crowddrone_warnings INTERFACE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Werror>
  # GCC 12 reports std::string concatenation as overlapping memcpy (GCC bug 105651).
  # (The asan preset also turns off -Wmismatched-new-delete: under -fsanitize=address
  # GCC 12 takes Asio's coroutine frames, with their own operator new and delete,
  # for a mismatched pair, GCC bug 109224.)
  $<$<CXX_COMPILER_ID:GNU>:-Wno-restrict>)

# Extra compile options for the translation units whose build time counts for
# more than their speed: the few that instantiate most of Beast and Asio (each
# room names its own with crowddrone_heavy_sources) and the tests' own code.
# The asan preset builds them at -O0: at -O2 they were over four fifths of its
# compile time (worker_session.cpp alone 310 s, 124 s at -O0), while what the
# tests spend their time running (the simulation, the aggregators, the fits)
# stays at -O2. The sanitizers check -O0 code at least as closely.
set(CROWDDRONE_HEAVY_TU_OPTIONS "" CACHE STRING
    "Compile options added to the Beast and Asio translation units and the tests' code")
function(crowddrone_heavy_sources)
  if(CROWDDRONE_HEAVY_TU_OPTIONS)
    set_property(SOURCE ${ARGN} APPEND PROPERTY COMPILE_OPTIONS ${CROWDDRONE_HEAVY_TU_OPTIONS})
  endif()
endfunction()

add_subdirectory(aggregators)
add_subdirectory(sim)
# The fuzz preset builds the harnesses and the few sources they call: no server, tests or benchmarks.
if(CROWDDRONE_BUILD_FUZZERS)
  add_subdirectory(tests/fuzz)
  return()
endif()
add_subdirectory(server)

if(CROWDDRONE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(CROWDDRONE_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
