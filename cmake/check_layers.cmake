# cmake -DFILES="a;b" -DFORBIDDEN=REGEX -DSTAMP=FILE -P check_layers.cmake
# Fails when any of FILES has an #include "..." matching FORBIDDEN (a folder
# prefix such as server/live/), so that two rooms of server/ cannot grow into
# each other. Touches STAMP when clean.
set(bad "")
foreach(f IN LISTS FILES)
  file(STRINGS "${f}" lines REGEX "^[ \t]*#[ \t]*include[ \t]*[\"<]${FORBIDDEN}")
  foreach(l IN LISTS lines)
    string(APPEND bad "\n  ${f}: ${l}")
  endforeach()
endforeach()
if(bad)
  message(FATAL_ERROR "layers: these includes cross a room boundary (${FORBIDDEN}):${bad}")
endif()
if(STAMP)
  file(TOUCH "${STAMP}")
endif()
