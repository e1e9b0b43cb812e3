#!/usr/bin/env bash
# The strict-device lane (ctest -L strict): runs the test cases matching FILTER on Oclgrind, a simulator
# that checks every kernel's memory accesses, data races and OpenCL API use, and fails on a failed
# assertion or on any Oclgrind diagnostic (its log must stay empty). Tests shrink their sizes there
# (support/test_context.h: lane_size) and name what they skip.
# Usage: strict_lane.sh OCLGRIND TEST_BINARY FILTER
set -uo pipefail
oclgrind=$1
binary=$2
filter=$3
log=$(mktemp)
trap 'rm -f "$log"' EXIT
"$oclgrind" --check-api --data-races --log "$log" "$binary" "$filter" --durations yes
status=$?
if [ -s "$log" ]; then
  echo "Oclgrind diagnostics:"
  cat "$log"
  [ "$status" -eq 0 ] && status=1
fi
exit "$status"
