#!/usr/bin/env bash
# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
#
# The main job on the bundled default, offline: set up (idempotent), generate a small synthetic
# scene in real nuScenes format, convert it to a rosbag2 (MCAP), play it through dvgt2_node and
# print what arrives on /dvgt2/trajectory and /dvgt2/ego_motion.
#
#   scripts/run_sample.sh                          untrained tiny model (no checkpoint needed)
#   DVGT2_CHECKPOINT=/path/dvgt2.pt scripts/run_sample.sh
#
# Environment: DVGT2_SAMPLE_DIR (default output/sample), DVGT2_FRAMES (key frames, default 8),
# DVGT2_RATE (playback rate, default 0.3: the tiny model needs ~1.3 s per 6-camera frame on a
# 2-core CPU, so real time would drop frames), ROS_DOMAIN_ID (default 37).
set -Eeuo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
OUT=${DVGT2_SAMPLE_DIR:-$ROOT/output/sample}
FRAMES=${DVGT2_FRAMES:-8}
RATE=${DVGT2_RATE:-0.3}
STEP='start'
step() { STEP=$1; echo "==> [sample] $1"; }
trap 'echo "run_sample.sh: FAILED during step: $STEP" >&2' ERR

"$ROOT/scripts/setup.sh"
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-37}

# `ros2 run dvgt2_ros <exe>`, resolved exactly like ros2cli does (ament index -> lib/dvgt2_ros)
PREFIX=$(python -c 'from ament_index_python.packages import get_package_prefix as p; print(p("dvgt2_ros"))')
exe() { echo "$PREFIX/lib/dvgt2_ros/$1"; }

step "generate the sample nuScenes scene ($FRAMES key frames, 6 cameras, 1600x900) in $OUT/nuscenes"
"$(exe make_sample_scene)" --out "$OUT/nuscenes" --frames "$FRAMES" --overwrite --no-progress

step "convert it to a rosbag2 in $OUT/bags"
"$(exe nuscenes_to_bag)" --dataroot "$OUT/nuscenes" --version v1.0-mini --out "$OUT/bags" \
  --overwrite --no-progress
BAG=$OUT/bags/scene-0103

step "start dvgt2_node (config/nuscenes.yaml, use_sim_time) -> $OUT/node.log"
node_args=(--ros-args --params-file "$ROOT/install/dvgt2_ros/share/dvgt2_ros/config/nuscenes.yaml"
           -p use_sim_time:=true -p camera_timeout:=10.0)
[[ -n ${DVGT2_CHECKPOINT:-} ]] && node_args+=(-p "checkpoint:=$DVGT2_CHECKPOINT")
"$(exe dvgt2_node)" "${node_args[@]}" > "$OUT/node.log" 2>&1 &
NODE_PID=$!
"$(exe dvgt2_echo)" --count "$FRAMES" --timeout 300 | tee "$OUT/trajectory.txt" &
ECHO_PID=$!
cleanup() { kill -INT "$NODE_PID" "$ECHO_PID" 2>/dev/null || true; wait "$NODE_PID" 2>/dev/null || true; }
trap cleanup EXIT
for _ in $(seq 1 120); do grep -q 'DVGT-2 ready' "$OUT/node.log" && break; sleep 0.5; done
grep -q 'DVGT-2 ready' "$OUT/node.log" || { cat "$OUT/node.log"; echo 'dvgt2_node did not start' >&2; false; }

step "play the bag at rate $RATE (cameras, ego status; /tf needs tf2_msgs, absent from pip ROS)"
"$(exe play_bag)" "$BAG" --rate "$RATE" --wait-for-subscribers 1 --wait-timeout 60 \
  --topics /cam_front/image_rect/compressed /cam_front_right/image_rect/compressed \
  /cam_front_left/image_rect/compressed /cam_back/image_rect/compressed \
  /cam_back_right/image_rect/compressed /cam_back_left/image_rect/compressed \
  /ego/odom /ego/accel /ego/command

step "wait for $FRAMES trajectories on /dvgt2/trajectory"
wait "$ECHO_PID"
received=$(grep -c ' trajectory ' "$OUT/trajectory.txt" || true)
kill -INT "$NODE_PID"; wait "$NODE_PID" || true
trap - EXIT
echo "--- dvgt2_node log ---"; cat "$OUT/node.log"
echo "==> [sample] done: $received/$FRAMES trajectories received (saved in $OUT/trajectory.txt)"
[[ $received -eq $FRAMES ]]
