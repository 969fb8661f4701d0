# The run log in SQLite: the store (writer thread), the typed rows, the run
# parameters, the log reader, the study log's and the MTurk log's reads, the
# RAII wrapper.
find_package(OpenSSL REQUIRED)  # RAND_bytes for Store::secret
add_library(crowddrone_store
  log_reader.cpp log_reader.hpp
  mturk_log.cpp mturk_log.hpp
  rows.cpp rows.hpp
  run_params.cpp run_params.hpp
  sqlite.cpp sqlite.hpp
  schema.cpp schema.hpp
  store.cpp store.hpp store_db.hpp store_file.cpp
  log_rows.hpp
  study_log.cpp study_log.hpp)
add_library(crowddrone::store ALIAS crowddrone_store)
target_include_directories(crowddrone_store PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(crowddrone_store
  PUBLIC crowddrone::sim nlohmann_json::nlohmann_json
  PRIVATE SQLite::SQLite3 Threads::Threads OpenSSL::Crypto crowddrone_warnings)
