#!/usr/bin/env bash
# Creates .venv with the independent peers the tests check us against: Cyclone DDS (a ROS 2
# middleware's own DDS), rosbag2 readers (rosbags, mcap + mcap-ros2-support) and the rerun CLI.
# Idempotent: a complete venv is reused.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=.venv
stamp="$venv/.zsel-requirements"
req=scripts/python-requirements.txt
if [ -f "$stamp" ] && cmp -s "$stamp" "$req"; then exit 0; fi
python3 -m venv "$venv"
"$venv/bin/python" -m pip install -q --upgrade pip
"$venv/bin/python" -m pip install -q -r "$req"
cp "$req" "$stamp"
