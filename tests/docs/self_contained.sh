#!/usr/bin/env bash
# Nothing the build, the tests or the scripts read lies outside the
# repository: no path that climbs above the source tree (from the build's
# source directory, or into a folder beside the clone that holds the
# project's conformance data or its paper) and no absolute path of the
# machine it was written on. A user's clone has nothing beside it.
set -euo pipefail
cd "$1"
above='\$\{(CMAKE|PROJECT)_SOURCE_DIR\}/\.\.'
beside='\.\./(\.\./)*[A-Za-z_-]+/(conformance|paper)/'
machine='/work/'
# git grep: 0 found, 1 none found, anything else could not look (not a clone).
status=0
hits=$(git grep -nE "$above|$beside|$machine" -- \
    CMakeLists.txt CMakePresets.json cmake tests scripts .ci bench server sim aggregators static config \
    ':!tests/node_modules' ':!tests/docs/self_contained.sh') || status=$?
case $status in
  0) echo "paths outside the repository:" >&2; echo "$hits" >&2; exit 1 ;;
  1) echo "self-contained: no path outside the repository" ;;
  *) echo "self-contained: git grep failed ($status): not a git checkout?" >&2; exit 2 ;;
esac
