#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Configures and builds kdereg into ${KDEREG_BUILD_DIR:-build} (Release), installing deps first.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
build_dir="${KDEREG_BUILD_DIR:-build}"
cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE=Release "$@" >/dev/null
cmake --build "$build_dir" -j"$(nproc)"
