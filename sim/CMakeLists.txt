# The world: physics, scenarios and their kinds, the arena, metrics, bots, and
# rendering (camera, map, JPEG).
find_package(PkgConfig REQUIRED)
pkg_check_modules(ODE REQUIRED IMPORTED_TARGET ode)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)

# Scenario kinds: each is one file, kinds/NAME.cpp, defining kinds::NAME()
# (scenario_rules.hpp). They are found by this one glob and registered in a
# generated table, so that adding a kind touches no list: one file plus its
# scenario JSON. Everything else is listed by hand.
file(GLOB kind_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/kinds/*.cpp)
list(SORT kind_sources)
set(KIND_DECLARATIONS "")
set(KIND_ENTRIES "")
foreach(source IN LISTS kind_sources)
  get_filename_component(kind ${source} NAME_WE)
  string(APPEND KIND_DECLARATIONS "const ScenarioRules& ${kind}();\n")
  string(APPEND KIND_ENTRIES "      &kinds::${kind}(),\n")
endforeach()
configure_file(kinds/registry.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/kinds_registry.cpp @ONLY)

add_library(crowddrone_sim
  arena.cpp
  bots.cpp
  controller.cpp
  crowd_model.cpp
  geometry.cpp
  gl_context_osmesa.cpp
  jpeg.cpp
  metrics.cpp
  physics.cpp
  scenario.cpp
  scenario_rules.cpp
  scene_renderer.cpp
  simulation.cpp
  top_down.cpp
  ${kind_sources}
  ${CMAKE_CURRENT_BINARY_DIR}/kinds_registry.cpp)
add_library(crowddrone::sim ALIAS crowddrone_sim)
target_include_directories(crowddrone_sim PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(crowddrone_sim
  PUBLIC crowddrone::aggregators nlohmann_json::nlohmann_json  # crowd_model.hpp's JSON
  PRIVATE PkgConfig::ODE PkgConfig::OSMESA ${OpenCV_LIBS} crowddrone_warnings)
target_include_directories(crowddrone_sim SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
