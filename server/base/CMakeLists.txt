# The room below the live server, the dashboard and the command line: the
# process's log (spdlog), its configuration (every key, its default, its
# check) and the clocks that tick the dashboard and the lobby (an Asio timer
# on a thread of its own). It holds no sockets and no state of a run; live/,
# admin/ and cli/ include it, and it includes none of them.
add_library(crowddrone_base
  clock.cpp clock.hpp
  config.cpp config.hpp
  log.cpp log.hpp)
add_library(crowddrone::base ALIAS crowddrone_base)
target_include_directories(crowddrone_base PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(crowddrone_base
  PUBLIC crowddrone::study crowddrone::sim crowddrone::aggregators spdlog::spdlog
  PRIVATE nlohmann_json::nlohmann_json Boost::system Threads::Threads crowddrone_warnings)
