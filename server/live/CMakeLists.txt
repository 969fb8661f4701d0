# The live process: listener and sessions (all of Beast, in the *session.cpp,
# viewer.cpp and listener.cpp files), protocol, router, video and the control
# loop (the configuration and the log are in base/). TLS from OpenSSL (through Asio).
find_package(OpenSSL REQUIRED)
add_library(crowddrone_live
  admin_feed.hpp
  admin_session.cpp
  broadcast.cpp
  counters.hpp
  guard.cpp guard.hpp
  http_session.cpp
  listener.cpp listener.hpp
  live_run.cpp live_run.hpp
  off_io.hpp
  outbound.hpp
  protocol.cpp protocol.hpp
  registry.hpp
  router.cpp router.hpp
  session.hpp
  video.cpp video.hpp
  viewer.cpp
  worker_session.cpp)
add_library(crowddrone::live ALIAS crowddrone_live)
crowddrone_heavy_sources(admin_session.cpp http_session.cpp listener.cpp viewer.cpp
  worker_session.cpp)
target_include_directories(crowddrone_live PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(crowddrone_live
  PUBLIC crowddrone::base crowddrone::janus crowddrone::store crowddrone::study crowddrone::sim nlohmann_json::nlohmann_json spdlog::spdlog
  PRIVATE Boost::system OpenSSL::SSL OpenSSL::Crypto Threads::Threads crowddrone_warnings)
