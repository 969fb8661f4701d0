# Checks the TEST_CASE names of the .cpp files under DIR (cmake -DDIR=... -P):
# Catch2 v2's console reporter indents a wrapped name's later lines past its
# first ": ", and a name too long for one line whose ": " comes late never ends
# printing when the test fails: at 76 a line holds one character, and the
# reporter wrote 45 GB of '-' lines in a minute (catch.hpp, printHeaderString:
# Column(name).indent(position + 2), 79 wide). So a name longer than a line has
# its first ": " in its first 58 characters (20 to a line at least), or none.
file(GLOB_RECURSE sources "${DIR}/*.cpp")
set(bad 0)
foreach(file IN LISTS sources)
  # Packages, and the checks' own inputs below DIR (tests/layers/), are not tests.
  if(file MATCHES "/node_modules/" OR file MATCHES "^${DIR}/layers/")
    continue()
  endif()
  file(READ "${file}" text)
  string(REGEX MATCHALL "TEST_CASE\\([ \t\r\n]*(\"[^\"]*\"[ \t\r\n]*)+" cases "${text}")
  foreach(case IN LISTS cases)
    string(REGEX MATCHALL "\"[^\"]*\"" parts "${case}")
    set(name "")
    foreach(part IN LISTS parts)
      string(REGEX REPLACE "^\"(.*)\"$" "\\1" part "${part}")
      string(APPEND name "${part}")
    endforeach()
    string(LENGTH "${name}" length)
    string(FIND "${name}" ": " colon)
    if(length GREATER 76 AND colon GREATER 58)
      message(SEND_ERROR "${file}: the test name '${name}' is longer than a line and its "
                         "first ': ' comes at ${colon}, past 58: Catch2 cannot print it")
      set(bad 1)
    endif()
  endforeach()
endforeach()
if(bad)
  message(FATAL_ERROR "test names Catch2 cannot print (above)")
endif()
