#!/usr/bin/env bash
# Set up .venv and run the main job on the shipped default data (bags/cheetah-vel).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
.venv/bin/ssrl inspect bags/cheetah-vel/mr/task-*.mcap bags/cheetah-vel/m/task-*.mcap
