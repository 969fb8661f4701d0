# The study: the phases of an assignment, the retainer lobby, the plan and
# its settings, the session tokens. No sockets (the live room serves it).
find_package(OpenSSL REQUIRED)
add_library(crowddrone_study
  lobby.cpp lobby.hpp lobby_pay.cpp
  phases.cpp phases.hpp
  handoff.cpp handoff.hpp
  settings.cpp settings.hpp
  texts.cpp texts.hpp
  token.cpp token.hpp)
add_library(crowddrone::study ALIAS crowddrone_study)
target_include_directories(crowddrone_study PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(crowddrone_study
  PUBLIC crowddrone::store crowddrone::aggregators
  PRIVATE OpenSSL::Crypto crowddrone_warnings)
