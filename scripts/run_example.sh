#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Builds kdereg (scripts/build.sh) and calibrates the bundled real eye-to-hand dataset
# (data/handeye/jin2023_eye_to_base_rvc_single: 50 robot poses, 2 ChArUco markers seen by a fixed
# 3D camera) with kdereg_handeye in pose mode: prints T_base_camera (stdout) and a summary (stderr).
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir="${KDEREG_BUILD_DIR:-build}"
scripts/build.sh
data=data/handeye/jin2023_eye_to_base_rvc_single
echo "kdereg_handeye on $data (eye-to-hand, poses in mm + rad, R = Rz(yaw)*Ry(pitch)*Rx(roll)):" >&2
"$build_dir/apps/kdereg_handeye" --poses "$data/POSES.txt" --markers "$data/MARKERS.txt" \
  --mounting eye-to-hand --pose-format xyzrpy --euler zyx --compare --cv 5
