#!/usr/bin/env bash
# Set up .venv and run the main job: SS-RL continual offline learning on the shipped
# cheetah-vel M-R bags. Scale: bench (default; ~30-40 min on 2 cores), smoke (seconds) or paper.
#   scripts/main.sh [bench|smoke|paper]
set -euo pipefail
cd "$(dirname "$0")/.."
SCALE=${1:-bench}
scripts/setup.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
.venv/bin/ssrl inspect bags/cheetah-vel/mr/task-*.mcap
.venv/bin/ssrl learn --bags bags/cheetah-vel/mr --method ss-rl --scale "$SCALE" --out "runs/main-$SCALE"
cat "runs/main-$SCALE/results.md"
