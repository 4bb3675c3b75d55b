#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Configures and builds kdereg into ${KDEREG_BUILD_DIR:-build} (Release), installing deps first.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
# Ninja for a new build tree (an existing one keeps its generator): it compiles a target's objects
# while the libraries it links are still building, where Make waits for them.
export CMAKE_GENERATOR="${CMAKE_GENERATOR:-Ninja}"
build_dir="${KDEREG_BUILD_DIR:-build}"
cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE=Release "$@" >/dev/null
cmake --build "$build_dir" -j"$(nproc)"
