# The admin dashboard's server side: the page and API behind the admin token
# (Gate), the live view built from the control loop's state and the log as it
# is written (Dashboard), the runs list and report (RunCatalog), CSV export.
# No sockets of its own: /ws/admin is carried by the live room's listener.
add_library(crowddrone_admin
  dashboard.cpp dashboard.hpp dashboard_util.hpp
  dashboard_controls.cpp dashboard_http.cpp
  export.cpp export.hpp
  gate.cpp gate.hpp
  runs.cpp runs.hpp)
add_library(crowddrone::admin ALIAS crowddrone_admin)
crowddrone_heavy_sources(dashboard.cpp dashboard_controls.cpp dashboard_http.cpp)
target_include_directories(crowddrone_admin PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(crowddrone_admin
  PUBLIC crowddrone::base crowddrone::live crowddrone::lab crowddrone::study crowddrone::mturk nlohmann_json::nlohmann_json
  PRIVATE SQLite::SQLite3 crowddrone_warnings)
