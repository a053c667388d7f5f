#!/usr/bin/env bash
# Run the ROS tests N times in a row (default 20), each with its own ROS_DOMAIN_ID; stop at the first failure.
# One line per run: rc, wall seconds, load average, pytest's summary. Start a background load first to test under it.
set -u
cd "$(dirname "$0")/.."
n=${1:-20}
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
for i in $(seq 1 "$n"); do
  export ROS_DOMAIN_ID=$(( 30 + i % 60 ))
  log=$(mktemp)
  start=$(date +%s)
  .venv/bin/python -m pytest -q -p no:cacheprovider tests/ros > "$log" 2>&1; rc=$?
  echo "run $i rc=$rc $(( $(date +%s) - start ))s load=$(cut -d' ' -f1 /proc/loadavg) $(tail -1 "$log")"
  if [ $rc -ne 0 ]; then echo "output of run $i: $log"; exit $rc; fi
  rm -f "$log"
done
