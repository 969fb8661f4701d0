# The process: command line and its subcommands.
find_package(nlohmann_json 3 REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(Boost 1.81 REQUIRED CONFIG COMPONENTS system)
find_package(Threads REQUIRED)

add_library(crowddrone_server
  aggregate_command.cpp
  cli.cpp
  config.cpp
  evaluate_command.cpp
  evaluation.cpp
  http_server.cpp
  live_run.cpp
  log_reader.cpp
  render_command.cpp
  replay.cpp
  router.cpp
  serve_command.cpp
  simulate_command.cpp
  statistics.cpp
  store.cpp
  video.cpp)
add_library(crowddrone::server ALIAS crowddrone_server)
target_include_directories(crowddrone_server PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(crowddrone_server
  PUBLIC crowddrone::aggregators crowddrone::sim
  PRIVATE nlohmann_json::nlohmann_json SQLite::SQLite3 Boost::system Threads::Threads
          crowddrone_warnings)
target_compile_definitions(crowddrone_server PRIVATE CROWDDRONE_VERSION="${PROJECT_VERSION}"
  CROWDDRONE_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config")

add_executable(crowddrone main.cpp)
target_link_libraries(crowddrone PRIVATE crowddrone::server crowddrone_warnings)
