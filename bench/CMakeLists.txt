find_package(benchmark REQUIRED)
add_executable(aggregators_bench aggregators_bench.cpp)
target_link_libraries(aggregators_bench PRIVATE crowddrone_reference benchmark::benchmark crowddrone_warnings)

add_executable(simulation_bench simulation_bench.cpp)
target_link_libraries(simulation_bench PRIVATE crowddrone::sim benchmark::benchmark crowddrone_warnings)
target_compile_definitions(simulation_bench PRIVATE CROWDDRONE_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config")

add_executable(render_bench render_bench.cpp)
target_link_libraries(render_bench PRIVATE crowddrone::sim benchmark::benchmark crowddrone_warnings)
target_compile_definitions(render_bench PRIVATE CROWDDRONE_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config")

find_package(Boost 1.81 REQUIRED CONFIG COMPONENTS system)
add_executable(load_bench load_bench.cpp)
target_link_libraries(load_bench PRIVATE Boost::system crowddrone_warnings)

# Adversarial probes: an attacker from one loopback address, an
# honest client beside it; run by hand (scripts/probe).
add_executable(probe probe.cpp)
target_link_libraries(probe PRIVATE Boost::system crowddrone_warnings)

add_executable(store_bench store_bench.cpp)
target_link_libraries(store_bench PRIVATE crowddrone::store benchmark::benchmark crowddrone_warnings)
