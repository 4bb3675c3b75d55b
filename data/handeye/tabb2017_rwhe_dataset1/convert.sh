#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Converts the original files of this dataset into kdereg_handeye's target-pose inputs:
#   ROBOT_POSES.txt   robot_cali.txt's 88 matrices, one 4x4 row-major per line. They are T_tool_base
#                     (Tabb's B_i, OpenCV's base2gripper): read them with --invert-poses.
#   TARGET_POSES.txt  cali.txt's R (9) and t (3) per image as a 4x4 row-major: T_camera_target (mm).
# Run from anywhere; rewrites the two files beside this script.
set -euo pipefail
cd "$(dirname "$0")"
{
  echo "# T_tool_base (the inverse of T_base_tool; use --invert-poses), 4x4 row-major, mm"
  echo "# source: robot_cali.txt (row k = its matrix k, 0-based; blank lines and the count dropped)"
  awk 'NR > 1 && NF == 4 { row = row (row == "" ? "" : " ") $1 " " $2 " " $3 " " $4; if (++n % 4 == 0) { print row; row = "" } }' robot_cali.txt
} > ROBOT_POSES.txt
{
  echo "# T_camera_target of each image (chessboard pose from PnP), 4x4 row-major, mm"
  echo "# source: cali.txt fields 11-19 (R row-major) and 20-22 (t); row k = imagek.png"
  awk 'NR > 1 && NF >= 30 { print $11, $12, $13, $20, $14, $15, $16, $21, $17, $18, $19, $22, 0, 0, 0, 1 }' cali.txt
} > TARGET_POSES.txt
