#!/usr/bin/env bash
# Installs (with apt-get) whatever AWM needs that this Debian machine lacks.
# Idempotent: packages already present are skipped, and apt is not touched at
# all when nothing is missing.
set -euo pipefail

PACKAGES=(
  build-essential cmake git pkg-config ccache
  libtorch-dev libgloo-dev libopenblas0-pthread
  libeigen3-dev libyaml-cpp-dev libfmt-dev libhdf5-dev
  libgtest-dev libgmock-dev libcli11-dev
  python3 python3-torch python3-h5py python3-matplotlib python3-numpy
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "[setup] all ${#PACKAGES[@]} packages present"
  exit 0
fi

echo "[setup] installing: ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
