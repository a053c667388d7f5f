#!/usr/bin/env bash
# A separate environment for the d3rlpy peer (d3rlpy pins gymnasium==1.0.0 and pulls gym),
# so the product's .venv stays as it is. Creates .venv-bench in the repository root.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv-bench/bin/python ] || python3.11 -m venv .venv-bench
.venv-bench/bin/python -m pip install -q --disable-pip-version-check torch==2.13.0 d3rlpy==2.8.1 mcap==1.6.0 \
  mcap-ros2-support==0.6.0 numpy==2.4.6
echo "peer environment ready: .venv-bench"
