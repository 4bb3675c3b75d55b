#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The point-to-plane study (docs/ICP.md, "Point-to-plane") in one command:
#   STARTS=60 bench/icp_basin/run_point_to_plane.sh
# Builds bench/icp_basin into ${KDEREG_BENCH_BUILD_DIR:-build-bench}; runs the PCL rows (ROWS,
# default svd, kde, icp_kde, lls, symmetric, plane_kde, icp_plane_kde, lls:reject=kde,
# symmetric:reject=kde) on every
# data set, condition and rejector setting; exports the same problems and runs Open3D's
# point-to-plane ICP (open3d_peer.py, 17 settings, Debian's python3-open3d under
# /usr/bin/python3) on them; writes the per-start results of both to
# docs/icp_point_to_plane_results.csv.gz and the tables (report.py, then the target spacings) to
# docs/icp_point_to_plane_tables.md. STARTS (default 80) sets the starts per offset bin.
set -euo pipefail
cd "$(dirname "$0")/../.."
build_dir="${KDEREG_BENCH_BUILD_DIR:-build-bench}"
problems=(--starts "${STARTS:-80}" --scan-points 500)
cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE=Release -DKDEREG_BUILD_BENCH=ON \
  -DKDEREG_BUILD_TESTS=OFF -DKDEREG_BUILD_PYTHON=OFF >/dev/null
nice cmake --build "$build_dir" -j2 --target icp_basin
tmp="$(mktemp -d "${TMPDIR:-/tmp}/icp_point_to_plane.XXXXXX")"
trap 'rm -rf "$tmp"' EXIT
SECONDS=0
nice -n 10 "$build_dir/bench/icp_basin" --threads 2 "${problems[@]}" \
  --estimators "${ROWS:-svd,kde,icp_kde,lls,symmetric,plane_kde,icp_plane_kde,lls:reject=kde,symmetric:reject=kde}" > "$tmp/pcl.csv"
echo "run_point_to_plane: PCL rows in $SECONDS s" >&2
nice -n 10 "$build_dir/bench/icp_basin" "${problems[@]}" --export "$tmp/problems"
OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3 bench/icp_basin/open3d_peer.py "$tmp/problems" \
  --jobs 2 --spacings "$tmp/spacings.md" > "$tmp/open3d.csv"
echo "run_point_to_plane: PCL rows, export and Open3D rows in $SECONDS s" >&2
{ cat "$tmp/pcl.csv"; tail -n +2 "$tmp/open3d.csv"; } | gzip -n > "$tmp/results.csv.gz"
{ /usr/bin/python3 bench/icp_basin/report.py "$tmp/results.csv.gz"; echo; cat "$tmp/spacings.md"; } \
  > "$tmp/tables.md"
mv "$tmp/results.csv.gz" docs/icp_point_to_plane_results.csv.gz
mv "$tmp/tables.md" docs/icp_point_to_plane_tables.md
echo "run_point_to_plane: wrote docs/icp_point_to_plane_results.csv.gz and docs/icp_point_to_plane_tables.md" >&2
