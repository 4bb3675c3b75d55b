#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Where the plugin's default spends its time at small n: a flat perf profile (one thread) of
# speed_bench's BM_KdeIcpPreset at each size given, the symbols above 2 % as Markdown lines.
#   bench/speed/profile_small_n.sh BUILD_DIR SIZE...
# Prints "perf not available" and exits 0 when perf cannot record (docs/BENCHMARKS.md says so).
set -euo pipefail
build="$1"
shift
if ! command -v perf >/dev/null || ! perf record -o /dev/null true >/dev/null 2>&1; then
  echo "perf not available"
  exit 0
fi
tmp="$(mktemp -d "${TMPDIR:-/tmp}/kdereg_profile.XXXXXX")"
trap 'rm -rf "$tmp"' EXIT
for n in "$@"; do
  OMP_NUM_THREADS=1 perf record -q -o "$tmp/$n.data" "$build/bench/speed_bench" \
    --benchmark_filter="BM_KdeIcpPreset/$n/" --benchmark_min_time=2 >/dev/null 2>&1
  echo "- $n pairs: $(perf report -i "$tmp/$n.data" --no-children --percent-limit 2 --stdio 2>/dev/null |
    awk '/^ +[0-9.]+%/ { sym = $0; sub(/^.*\] /, "", sym);
                         gsub(/\(anonymous namespace\)::/, "", sym); sub(/\(.*$/, "", sym);
                         while (sym ~ /<[^<>]*>/) gsub(/<[^<>]*>/, "", sym);
                         n = split(sym, part, "::");
                         name = n > 1 && part[n - 1] ~ /^[A-Z]/ ? part[n - 1] "::" part[n] : part[n];
                         printf "%s`%s` %s", (k++ ? ", " : ""), name, $1 }')"
done
