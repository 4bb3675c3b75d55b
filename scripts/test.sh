#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The README's test command: builds everything, runs the GoogleTest suite with ctest, then installs
# into a scratch prefix and builds + runs examples/consumer against the installed package, then
# builds the Debian package, unpacks it into a scratch root and does the same against that root.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/stage_time.sh
# Ninja for a new build tree (an existing one keeps its generator): it compiles a target's objects
# while the libraries it links are still building, where Make waits for them.
export CMAKE_GENERATOR="${CMAKE_GENERATOR:-Ninja}"
build_dir="${KDEREG_BUILD_DIR:-build}"

# The figures the README and docs/ copy from generated tables, against those tables.
stage_begin "figures: quoted figures against their sources"
/usr/bin/python3 scripts/check_figures.py
stage_end

stage_begin "build (Release)"
scripts/build.sh
stage_end
stage_begin "ctest (Release)"
ctest --test-dir "$build_dir" --output-on-failure -j"$(nproc)"
stage_end

stage_begin "install + consumer, .deb + consumer"
prefix="$(mktemp -d)"
trap 'rm -rf "$prefix"' EXIT
cmake --install "$build_dir" --prefix "$prefix/install" >/dev/null
# The .deb (CPack, CMakeLists.txt): the same consumer against its contents, found under the scratch
# root through CMAKE_PREFIX_PATH (the package config is relocatable).
version="$(sed -n 's/^#define KDEREG_VERSION "\(.*\)"$/\1/p' "$build_dir/include/kdereg/version.h")"
(cd "$build_dir" && cpack -G DEB >/dev/null)
deb="$build_dir/kdereg_${version}_amd64.deb"
[ -f "$deb" ] || { echo "test.sh: cpack did not write $deb" >&2; exit 1; }
dpkg-deb -x "$deb" "$prefix/deb-root"
cmake -S examples/consumer -B "$prefix/consumer" -DCMAKE_PREFIX_PATH="$prefix/install" >/dev/null
cmake -S examples/consumer -B "$prefix/consumer-deb" -DCMAKE_PREFIX_PATH="$prefix/deb-root/usr" >/dev/null
grep -q "^kdereg_DIR:PATH=$prefix/deb-root/usr/" "$prefix/consumer-deb/CMakeCache.txt" ||
  { echo "test.sh: the consumer did not find kdereg under $prefix/deb-root" >&2; exit 1; }
# The two consumer builds (one unit each) side by side, one per core.
cmake --build "$prefix/consumer" >/dev/null & install_build=$!
cmake --build "$prefix/consumer-deb" >/dev/null & deb_build=$!
wait "$install_build" || { echo "test.sh: the consumer did not build against the install" >&2; exit 1; }
wait "$deb_build" || { echo "test.sh: the consumer did not build against the .deb" >&2; exit 1; }
"$prefix/consumer/icp_with_kdereg" data/pcl/bun0.pcd data/pcl/bun4.pcd
echo "consumer: built against the installed kdereg package and ran ICP (point-to-point, point-to-plane): OK"
"$prefix/consumer-deb/icp_with_kdereg" data/pcl/bun0.pcd data/pcl/bun4.pcd
"$prefix/deb-root/usr/bin/kdereg_handeye" --version
echo "consumer: built against $(basename "$deb") unpacked with dpkg-deb -x and ran ICP (point-to-point, point-to-plane): OK"
stage_end

# ---------------------------------------------------------------- Python module (python/)
# pytest with Debian's interpreter (it also runs examples/python) against the module and
# kdereg_handeye of the installed tree and of the unpacked .deb; OpenCV is a test-only peer.
if grep -q '^KDEREG_BUILD_PYTHON:BOOL=ON' "$build_dir/CMakeCache.txt"; then
  scripts/install_deps.sh python3-opencv
  for root in "$prefix/install" "$prefix/deb-root/usr"; do
    site="$root/lib/python3/dist-packages"
    PYTHONPATH="$site" /usr/bin/python3 -c "import kdereg; assert kdereg.__file__.startswith('$site'), kdereg.__file__; help(kdereg)" >/dev/null
    PYTHONPATH="$site" KDEREG_HANDEYE="$root/bin/kdereg_handeye" \
      /usr/bin/python3 -m pytest -q -p no:cacheprovider python/tests
    echo "python: import kdereg from $site, pytest and examples/python: OK"
  done
fi

# Reliability stage (docs/RELIABILITY.md): the whole suite under ASan + UBSan, the
# concurrency test under TSan, each libFuzzer target for KDEREG_FUZZ_SECONDS (30) seconds (stage
# times in docs/RELIABILITY.md); KDEREG_SKIP_SANITIZERS=1 skips it for a quick local run.
if [ "${KDEREG_SKIP_SANITIZERS:-0}" != 1 ]; then
  KDEREG_SAN_ROOT="${KDEREG_SAN_ROOT:-build-sanitizers}" scripts/sanitize.sh
fi
