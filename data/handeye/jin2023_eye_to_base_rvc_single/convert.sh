#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Converts the original files of this dataset into kdereg_handeye's pose-mode inputs:
#   POSES.txt          robot/tcpEx.txt unchanged (x y z mm, roll pitch yaw rad; R = Rz(yaw)Ry(pitch)Rx(roll))
#   MARKERS.txt        pointCode/N_codexyz.txt (markers 10 and 14) as 'pose_index marker_id x y z', pose_index = N - 1
#   MARKERS_corner0.txt pointUndistort/N_undistort.txt line 1 (ChArUco corner 0) as marker id 0
# Run from anywhere; rewrites the three files beside this script.
set -euo pipefail
cd "$(dirname "$0")"
n=$(wc -l < robot/tcpEx.txt)
{
  echo "# T_base_tool of each robot pose: x y z (mm) roll pitch yaw (rad), R = Rz(yaw)*Ry(pitch)*Rx(roll)"
  echo "# source: robot/tcpEx.txt (unchanged); row k (0-based) goes with pointCode/(k+1)_codexyz.txt"
  cat robot/tcpEx.txt
} > POSES.txt
{
  echo "# pose_index marker_id x y z (camera frame, mm); source: pointCode/N_codexyz.txt, pose_index = N - 1"
  for ((k = 1; k <= n; k++)); do
    awk -v p=$((k - 1)) 'NF == 4 { print p, $1, $2, $3, $4 }' "pointCode/${k}_codexyz.txt"
  done
} > MARKERS.txt
{
  echo "# pose_index marker_id x y z (camera frame, mm); ChArUco corner 0 from pointUndistort/N_undistort.txt line 1"
  for ((k = 1; k <= n; k++)); do
    awk -v p=$((k - 1)) 'NR == 1 && NF == 4 { print p, $1, $2, $3, $4 }' "pointUndistort/${k}_undistort.txt"
  done
} > MARKERS_corner0.txt
