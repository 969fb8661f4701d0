# The live process: listener and sessions (all of Beast), protocol, router,
# video, the control loop and the configuration.
add_library(crowddrone_live
  config.cpp config.hpp
  http_server.cpp http_server.hpp
  live_run.cpp live_run.hpp
  router.cpp router.hpp
  video.cpp video.hpp)
add_library(crowddrone::live ALIAS crowddrone_live)
target_include_directories(crowddrone_live PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(crowddrone_live
  PUBLIC crowddrone::store crowddrone::sim
  PRIVATE nlohmann_json::nlohmann_json Boost::system spdlog::spdlog Threads::Threads
          crowddrone_warnings)
