#!/usr/bin/env bash
# Set up .venv with the test tools and run the whole test suite (ROS tests included).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh --test
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(( (RANDOM % 60) + 30 ))}
exec .venv/bin/python -m pytest -q "$@"
