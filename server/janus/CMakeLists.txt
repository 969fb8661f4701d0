# Video past one machine: the VP8 encoder (libavcodec, libswscale), RTP to a
# Janus streaming mountpoint on loopback, and Janus itself (its configuration,
# generated; the process, started and stopped with the server). Below live/:
# the render thread hands it pictures; it includes none of live, lab, admin,
# cli or store.
find_package(PkgConfig REQUIRED)
pkg_check_modules(FFMPEG REQUIRED IMPORTED_TARGET GLOBAL libavcodec libavutil libswscale)
add_library(crowddrone_janus
  janus_process.cpp janus_process.hpp
  rtp.cpp rtp.hpp
  sender.cpp sender.hpp
  vp8_encoder.cpp vp8_encoder.hpp)
add_library(crowddrone::janus ALIAS crowddrone_janus)
target_include_directories(crowddrone_janus PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(crowddrone_janus
  PUBLIC crowddrone::sim
  PRIVATE PkgConfig::FFMPEG nlohmann_json::nlohmann_json crowddrone_warnings)
