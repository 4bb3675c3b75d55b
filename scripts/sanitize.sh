#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Sanitizer runs (CI): the whole test suite under AddressSanitizer + UndefinedBehaviorSanitizer, and
# the concurrency test under ThreadSanitizer; then each libFuzzer target for a short bounded time.
# Builds go to build-asan/, build-tsan/, build-fuzz/ (override the root with KDEREG_SAN_ROOT).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
# Ninja for a new build tree (an existing one keeps its generator): it compiles a target's objects
# while the libraries it links are still building, where Make waits for them.
export CMAKE_GENERATOR="${CMAKE_GENERATOR:-Ninja}"
source scripts/stage_time.sh
root="${KDEREG_SAN_ROOT:-.}"
mkdir -p "$root"
jobs="$(nproc)"
fuzz_seconds="${KDEREG_FUZZ_SECONDS:-30}"
# Optimisation for the instrumented builds: -O1 with line tables only (-g1, clang's
# -gline-tables-only), the level the sanitizers' and libFuzzer's documentation recommend: stack
# traces keep function, file and line, and the compile is cheaper than -O2 -g (measured in
# docs/RELIABILITY.md, "Build time"). NDEBUG as in the other builds.
san_opt="-O1 -g1 -DNDEBUG"

stage_begin "ASan + UBSan: build"
# The Python module is off in the sanitizer builds: an instrumented extension cannot load into
# the uninstrumented interpreter (scripts/test.sh runs its tests on the Release build).
cmake -S . -B "$root/build-asan" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DKDEREG_BUILD_APPS=ON -DKDEREG_BUILD_PYTHON=OFF \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="$san_opt" \
  -DCMAKE_CXX_FLAGS="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer" \
  -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" >/dev/null
cmake --build "$root/build-asan" -j"$jobs"
stage_end
stage_begin "ASan + UBSan: full test suite"
# alloc_dealloc_mismatch=0: Debian's libpcl_registration itself frees with operator delete what
# was malloc'ed (CorrespondenceRejectorMedianDistance::setSourcePoints, seen in PCL's code, not
# ours); every other check stays on.
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:alloc_dealloc_mismatch=0 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --test-dir "$root/build-asan" --output-on-failure -j"$jobs"
stage_end

stage_begin "TSan: concurrency test (OpenMP off: libgomp is not instrumented)"
# Only the concurrency test and what it links (the core without the hand-eye solvers, and the
# plugin) are built.
cmake -S . -B "$root/build-tsan" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DKDEREG_BUILD_APPS=OFF -DKDEREG_BUILD_PYTHON=OFF \
  -DKDEREG_BUILD_HANDEYE=OFF \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="$san_opt" \
  -DKDEREG_USE_OPENMP=OFF -DCMAKE_CXX_FLAGS="-fsanitize=thread -fno-omit-frame-pointer" \
  -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=thread" >/dev/null
# Set before the build: gtest_discover_tests runs the binary at build time.
export TSAN_OPTIONS="halt_on_error=1 suppressions=$PWD/tests/threads/tsan.supp"
cmake --build "$root/build-tsan" -j"$jobs" --target kdereg_test_threads
"$root/build-tsan/tests/kdereg_test_threads"
unset TSAN_OPTIONS
stage_end

stage_begin "libFuzzer: ${fuzz_seconds}s per target, ${jobs} at a time"
# PCL on for fuzz_pcd (the tools' .pcd reader); only the fuzz targets are built, not the plugin,
# and the core without the hand-eye solvers (no target calls them).
CC=clang CXX=clang++ cmake -S . -B "$root/build-fuzz" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DKDEREG_BUILD_HANDEYE=OFF \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -gline-tables-only -DNDEBUG" \
  -DKDEREG_BUILD_PCL=ON -DKDEREG_BUILD_APPS=OFF -DKDEREG_BUILD_TESTS=OFF -DKDEREG_BUILD_FUZZ=ON -DKDEREG_BUILD_PYTHON=OFF \
  -DKDEREG_USE_OPENMP=OFF -DCMAKE_CXX_FLAGS="-fsanitize=fuzzer-no-link,address,undefined" >/dev/null
cmake --build "$root/build-fuzz" -j"$jobs" --target fuzz_table_reader fuzz_estimator fuzz_pose_file fuzz_pcd
# Each target runs alone in one process for fuzz_seconds; up to $jobs of them at once, one per core.
run_fuzzer() {
  local target="$1" name corpus status=0
  name="$(basename "$target")"
  corpus="$(mktemp -d)"
  [ -d "fuzz/corpus/${name#fuzz_}" ] && cp -r "fuzz/corpus/${name#fuzz_}/." "$corpus/"
  "$target" -max_total_time="$fuzz_seconds" -rss_limit_mb=2048 -print_final_stats=1 "$corpus" \
    >"$fuzz_logs/$name.log" 2>&1 || status=$?
  rm -rf "$corpus"
  echo "$status" >"$fuzz_logs/$name.status"
}
fuzz_logs="$(mktemp -d)"
pids=()
for target in "$root"/build-fuzz/fuzz/fuzz_*; do
  [ -x "$target" ] || continue
  if [ "${#pids[@]}" -ge "$jobs" ]; then
    wait "${pids[0]}"
    pids=("${pids[@]:1}")
  fi
  run_fuzzer "$target" &
  pids+=("$!")
done
for pid in "${pids[@]}"; do wait "$pid"; done
failed=0
for status_file in "$fuzz_logs"/*.status; do
  name="$(basename "$status_file" .status)"
  log="$fuzz_logs/$name.log"
  status="$(cat "$status_file")"
  grep -E "^stat::number_of_executed_units|^stat::peak_rss_mb|^Done [0-9]+ runs" "$log" | sed "s/^/$name: /" >&2 || true
  if [ "$status" -ne 0 ]; then
    tail -50 "$log" >&2
    echo "$name: FAILED (exit $status)" >&2
    failed=1
  fi
done
rm -rf "$fuzz_logs"
[ "$failed" -eq 0 ] || exit 1
stage_end
echo "sanitizers and fuzzers: OK"
