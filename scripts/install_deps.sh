#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Installs kdereg's Debian 12 build dependencies (and any packages named as arguments) with apt,
# only those that are missing.
set -euo pipefail
packages=(cmake ninja-build make g++ pkg-config libpcl-dev libeigen3-dev libflann-dev libboost-program-options-dev
          nlohmann-json3-dev libyaml-cpp-dev gnuplot-nox googletest libgtest-dev libbenchmark-dev
          clang libclang-rt-14-dev
          python3-dev python3-pybind11 pybind11-dev python3-numpy python3-pytest python3-yaml)
# Further packages a caller needs (scripts/test.sh: python3-opencv, a test-only peer).
packages+=("$@")
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  echo "kdereg: installing missing packages: ${missing[*]}" >&2
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
