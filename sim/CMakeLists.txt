# The world: physics, scenarios, the arena, metrics, bots (and, later, rendering).
find_package(PkgConfig REQUIRED)
pkg_check_modules(ODE REQUIRED IMPORTED_TARGET ode)
find_package(nlohmann_json 3 REQUIRED)

add_library(crowddrone_sim
  arena.cpp
  bots.cpp
  controller.cpp
  geometry.cpp
  metrics.cpp
  physics.cpp
  scenario.cpp
  simulation.cpp)
add_library(crowddrone::sim ALIAS crowddrone_sim)
target_include_directories(crowddrone_sim PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(crowddrone_sim
  PUBLIC crowddrone::aggregators
  PRIVATE PkgConfig::ODE nlohmann_json::nlohmann_json crowddrone_warnings)
