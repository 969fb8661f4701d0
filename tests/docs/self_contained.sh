#!/usr/bin/env bash
# Nothing the build, the tests or the scripts read lies outside the
# repository: no path into a folder beside the clone (../shared, where the
# project's shared material was) and none of the machine it was written on.
# A user's clone has nothing beside it.
set -euo pipefail
cd "$1"
if hits=$(git grep -nE '\.\./shared|/work/|\$\{(CMAKE|PROJECT)_SOURCE_DIR\}/\.\.' -- \
    CMakeLists.txt CMakePresets.json cmake tests scripts .ci bench server sim aggregators static config \
    ':!tests/node_modules' ':!tests/docs/self_contained.sh'); then
  echo "paths outside the repository:" >&2
  echo "$hits" >&2
  exit 1
fi
echo "self-contained: no path outside the repository"
