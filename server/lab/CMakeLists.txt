# The evaluation lab: headless runs, the report, statistics, replay and charts.
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
add_library(crowddrone_lab
  calibration.cpp calibration.hpp calibration_text.cpp
  charts.cpp charts.hpp
  evaluation.cpp evaluation.hpp
  fitting.cpp fitting.hpp
  habits.cpp habits.hpp
  judgement.cpp judgement.hpp
  likelihood.cpp likelihood.hpp
  replay.cpp replay.hpp
  report.cpp report.hpp
  statistics.cpp statistics.hpp)
add_library(crowddrone::lab ALIAS crowddrone_lab)
target_include_directories(crowddrone_lab PUBLIC ${PROJECT_SOURCE_DIR})
target_include_directories(crowddrone_lab SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(crowddrone_lab
  PUBLIC crowddrone::store crowddrone::sim
  PRIVATE nlohmann_json::nlohmann_json Boost::headers ${OpenCV_LIBS} crowddrone_warnings)
