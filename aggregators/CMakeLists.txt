# The voting algorithms: pure functions of (members, votes, time); standard library only.
add_library(crowddrone_aggregators
  action.cpp
  borda.cpp
  kemeny.cpp
  latest_votes.cpp
  leader.cpp
  majority.cpp
  mob.cpp
  registry.cpp)
add_library(crowddrone::aggregators ALIAS crowddrone_aggregators)
target_include_directories(crowddrone_aggregators PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(crowddrone_aggregators PRIVATE crowddrone_warnings)
