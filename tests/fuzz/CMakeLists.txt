# libFuzzer harnesses, one executable each (NAME_fuzz.cpp, seeds in
# corpus/NAME/, a dictionary in NAME.dict where one helps), built by the fuzz
# preset alone (clang, -fsanitize=fuzzer,address,undefined) and run by
# scripts/fuzz. Only what they call is compiled: the live room's protocol,
# router and configuration without its sessions (no Beast), the study's
# phases, settings and tokens without the lobby (no SQLite), the MTurk
# answers without the client, the aggregate command's reader, and the
# aggregators and the simulator as they are.
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(Catch2 2 REQUIRED)

set(root ${PROJECT_SOURCE_DIR})
add_library(crowddrone_fuzz_targets STATIC
  ${root}/server/cli/vote_lines.cpp
  ${root}/server/base/config.cpp
  ${root}/server/live/protocol.cpp
  ${root}/server/live/router.cpp
  ${root}/server/mturk/answer.cpp
  ${root}/server/study/phases.cpp
  ${root}/server/study/settings.cpp
  ${root}/server/study/token.cpp)
target_include_directories(crowddrone_fuzz_targets PUBLIC ${root})
target_link_libraries(crowddrone_fuzz_targets
  PUBLIC crowddrone::sim crowddrone::aggregators nlohmann_json::nlohmann_json
  PRIVATE OpenSSL::Crypto crowddrone_warnings)

set(fuzzers ws_message http_router config scenario aggregate_jsonl mturk_response session_token)
foreach(name IN LISTS fuzzers)
  add_executable(${name}_fuzz ${name}_fuzz.cpp)
  target_link_libraries(${name}_fuzz PRIVATE crowddrone_fuzz_targets crowddrone_warnings)
  target_link_options(${name}_fuzz PRIVATE -fsanitize=fuzzer)
endforeach()

# What the fuzzers found, as Catch2 tests, run by scripts/fuzz before fuzzing
# (tests/CMakeLists.txt builds the same file for the other presets' ctest).
add_library(fuzz_catch_main STATIC ${root}/tests/main.cpp)
target_link_libraries(fuzz_catch_main PUBLIC Catch2::Catch2)
target_include_directories(fuzz_catch_main PRIVATE ${root})
# Catch2's main needs neither sanitizers nor coverage: without them it compiles six times faster.
target_compile_options(fuzz_catch_main PRIVATE -fno-sanitize=all -O0 -g0)
add_executable(fuzz_regressions_test regressions_test.cpp)
target_link_libraries(fuzz_regressions_test PRIVATE crowddrone_fuzz_targets fuzz_catch_main
  crowddrone_warnings)
