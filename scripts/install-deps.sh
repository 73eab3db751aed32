#!/usr/bin/env bash
# Installs Pelt's build, test and run dependencies from Debian 12 packages.
# Idempotent: when everything is already present it prints one line and exits.
# Usage: scripts/install-deps.sh        (as root, or with sudo available)
set -euo pipefail

PACKAGES=(
  # toolchain
  build-essential cmake ninja-build pkg-config git
  # core libraries
  libopenimageio-dev openimageio-tools libopenexr-dev libimath-dev
  libopencv-dev libopencv-contrib-dev libembree-dev libglm-dev libtbb-dev
  nlohmann-json3-dev libzip-dev zlib1g-dev libpugixml-dev libcli11-dev
  # Qt 6 application
  qt6-base-dev qt6-base-dev-tools libqt6opengl6-dev libqt6openglwidgets6 libgl-dev
  # tests and benchmarks
  catch2 libbenchmark-dev python3
  # headless GUI / OpenGL tests (Xvfb + Mesa llvmpipe)
  xvfb xauth libgl1-mesa-dri libglx-mesa0 mesa-utils
  # the Debian package and its test: cpack's dependency list, the desktop/AppStream/MIME validators
  dpkg-dev desktop-file-utils appstream shared-mime-info
  # farm test: a one-node Slurm cluster on localhost (scripts/slurm-local.sh starts private
  # daemons; the packages' own services and /etc/slurm are not used)
  slurmctld slurmd slurm-client munge
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "pelt: all ${#PACKAGES[@]} dependency packages already installed"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then SUDO="sudo"; else
    echo "pelt: need root (or sudo) to install: ${missing[*]}" >&2; exit 1
  fi
fi

echo "pelt: installing ${#missing[@]} package(s): ${missing[*]}"
log=$(mktemp)
# The packages' own services (slurmctld, slurmd, munge) are not started while installing: they
# have no configuration yet, and the farm test starts private ones (scripts/slurm-local.sh). A
# policy-rc.d that refuses every start is put in place for the install when there is none.
policy=/usr/sbin/policy-rc.d own_policy=0
if [ ! -e "$policy" ]; then
  printf '#!/bin/sh\n# pelt install-deps.sh: no service starts while installing\nexit 101\n' | $SUDO tee "$policy" >/dev/null
  $SUDO chmod 755 "$policy"
  own_policy=1
fi
trap 'rm -f "$log"; [ "$own_policy" -eq 1 ] && $SUDO rm -f "$policy"' EXIT
export DEBIAN_FRONTEND=noninteractive
if ! { $SUDO apt-get update -q && \
       $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${missing[@]}"; } >"$log" 2>&1; then
  cat "$log" >&2
  echo "pelt: installing dependencies failed (apt's output above)" >&2
  exit 1
fi
echo "pelt: dependencies installed"
