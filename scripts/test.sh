#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The README's test command: builds everything, runs the GoogleTest suite with ctest, then installs
# into a scratch prefix and builds + runs examples/consumer against the installed package.
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir="${KDEREG_BUILD_DIR:-build}"
scripts/build.sh
ctest --test-dir "$build_dir" --output-on-failure -j"$(nproc)"

prefix="$(mktemp -d)"
trap 'rm -rf "$prefix"' EXIT
cmake --install "$build_dir" --prefix "$prefix/install" >/dev/null
cmake -S examples/consumer -B "$prefix/consumer" -DCMAKE_PREFIX_PATH="$prefix/install" >/dev/null
cmake --build "$prefix/consumer" -j"$(nproc)" >/dev/null
"$prefix/consumer/icp_with_kdereg" data/pcl/bun0.pcd data/pcl/bun4.pcd
echo "consumer: built against the installed kdereg package and ran ICP: OK"

# Reliability stage (issue 7, docs/RELIABILITY.md): the whole suite under ASan + UBSan, the
# concurrency test under TSan, each libFuzzer target for KDEREG_FUZZ_SECONDS (30) seconds. About
# 25 minutes on 2 cores; KDEREG_SKIP_SANITIZERS=1 skips it for a quick local run.
if [ "${KDEREG_SKIP_SANITIZERS:-0}" != 1 ]; then
  KDEREG_SAN_ROOT="${KDEREG_SAN_ROOT:-build-sanitizers}" scripts/sanitize.sh
fi
