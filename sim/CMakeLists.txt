# The world: physics, scenarios, the arena, metrics, bots, and rendering (camera, map, JPEG).
find_package(PkgConfig REQUIRED)
pkg_check_modules(ODE REQUIRED IMPORTED_TARGET ode)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)

add_library(crowddrone_sim
  arena.cpp
  bots.cpp
  controller.cpp
  geometry.cpp
  gl_context_osmesa.cpp
  jpeg.cpp
  metrics.cpp
  physics.cpp
  scenario.cpp
  scene_renderer.cpp
  simulation.cpp
  top_down.cpp)
add_library(crowddrone::sim ALIAS crowddrone_sim)
target_include_directories(crowddrone_sim PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(crowddrone_sim
  PUBLIC crowddrone::aggregators
  PRIVATE PkgConfig::ODE PkgConfig::OSMESA ${OpenCV_LIBS} nlohmann_json::nlohmann_json
          crowddrone_warnings)
target_include_directories(crowddrone_sim SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
