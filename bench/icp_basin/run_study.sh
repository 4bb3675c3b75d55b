#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The full ICP convergence-basin study (docs/ICP.md) in one command:
#   bench/icp_basin/run_study.sh [icp_basin options...]
# Builds bench/icp_basin into ${KDEREG_BENCH_BUILD_DIR:-build-bench}, writes the per-start results
# to docs/icp_basin_results.csv.gz and the Markdown tables (paired statistics) to
# docs/icp_basin_tables.md, and, if python3 has matplotlib (apt: python3-matplotlib), the curves
# docs/figures/icp_basin_{plain,rejectors}.png.
set -euo pipefail
cd "$(dirname "$0")/../.."
build_dir="${KDEREG_BENCH_BUILD_DIR:-build-bench}"
cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE=Release -DKDEREG_BUILD_BENCH=ON >/dev/null
cmake --build "$build_dir" -j"$(nproc)" --target icp_basin
"$build_dir/bench/icp_basin" --threads "$(nproc)" "$@" | gzip -n > docs/icp_basin_results.csv.gz.tmp
mv docs/icp_basin_results.csv.gz.tmp docs/icp_basin_results.csv.gz
py=""
for p in python3 /usr/bin/python3; do
  if "$p" -c "import matplotlib" 2>/dev/null; then py="$p"; break; fi
done
if [ -n "$py" ]; then
  "$py" bench/icp_basin/report.py docs/icp_basin_results.csv.gz --plots docs/figures > docs/icp_basin_tables.md
else
  echo "run_study: matplotlib not installed, tables only (apt-get install python3-matplotlib for plots)" >&2
  python3 bench/icp_basin/report.py docs/icp_basin_results.csv.gz > docs/icp_basin_tables.md
fi
echo "run_study: wrote docs/icp_basin_results.csv.gz and docs/icp_basin_tables.md" >&2
