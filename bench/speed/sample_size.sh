#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The stratified sample's size (src/estimator_detail.h, kSampleHalf) against the final estimate
# and the speed at 10⁴ pairs: builds the library with each size given (default 512 1024 4096) into
# build-sample-SIZE, runs bench/speed/sample_size_study and, at one thread, speed_bench's
# BM_PclSVD / BM_KdeIcpPreset / BM_KdeDefault at 10⁴ pairs (CPU time), then prints one Markdown
# table per measure (docs/BENCHMARKS.md, "The sample's size"). About 10 minutes per size.
#   bench/speed/sample_size.sh [SIZE...]
set -euo pipefail
cd "$(dirname "$0")/../.."
sizes=("$@")
[ ${#sizes[@]} -gt 0 ] || sizes=(512 1024 4096)
tmp="$(mktemp -d "${TMPDIR:-/tmp}/kdereg_sample_size.XXXXXX")"
trap 'rm -rf "$tmp"' EXIT
export GLIBC_TUNABLES=glibc.malloc.mmap_threshold=33554432:glibc.malloc.trim_threshold=4294967296
for h in "${sizes[@]}"; do
  dir="build-sample-$h"
  cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=Release -DKDEREG_BUILD_BENCH=ON \
    -DKDEREG_BUILD_TESTS=OFF -DKDEREG_BUILD_PYTHON=OFF -DKDEREG_BUILD_APPS=OFF \
    -DCMAKE_CXX_FLAGS="-DKDEREG_SAMPLE_HALF=$h" >/dev/null
  cmake --build "$dir" -j2 --target sample_size_study speed_bench >/dev/null
  OMP_NUM_THREADS=1 "$dir/bench/sample_size_study" > "$tmp/study_$h.txt"
  OMP_NUM_THREADS=1 "$dir/bench/speed_bench" \
    --benchmark_filter='BM_(PclSVD|KdeIcpPreset|KdeDefault)/10000/' --benchmark_min_time=2 \
    --benchmark_format=json > "$tmp/speed_$h.json" 2>/dev/null
done
/usr/bin/python3 - "$tmp" "${sizes[@]}" <<'PY'
import json, sys
tmp, sizes = sys.argv[1], sys.argv[2:]
rows = {h: [l.split() for l in open(f"{tmp}/study_{h}.txt")] for h in sizes}
print("| n | outliers | preset | " + " | ".join(f"{h}: median rot., failures" for h in sizes) + " |")
print("|---|---|---|" + "---|" * len(sizes))
totals = {h: 0 for h in sizes}
for i, r in enumerate(rows[sizes[0]]):
    cells = []
    for h in sizes:
        x = rows[h][i]
        totals[h] += int(x[6].split("/")[0])
        cells.append(f"{float(x[4]):.2e} rad, {x[6]}")
    print(f"| {r[0]} | {int(float(r[2]) * 100)} % {r[1]} | `{r[3]}` | " + " | ".join(cells) + " |")
print("| all | | | " + " | ".join(f"{totals[h]} of {40 * len(rows[h])} failed" for h in sizes) + " |")
print()
print("| sample half | PCL SVD | `Params::icp()` | `Params{}` |")
print("|---|---|---|---|")
for h in sizes:
    unit = {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}
    b = {x["name"].split("/")[0]: x["cpu_time"] * unit[x["time_unit"]]
         for x in json.load(open(f"{tmp}/speed_{h}.json"))["benchmarks"]}
    svd = b["BM_PclSVD"]
    print(f"| {h} | {svd:.3f} ms | {b['BM_KdeIcpPreset']:.3f} ms ({b['BM_KdeIcpPreset'] / svd:.2f}×) | "
          f"{b['BM_KdeDefault']:.3f} ms ({b['BM_KdeDefault'] / svd:.2f}×) |")
PY
