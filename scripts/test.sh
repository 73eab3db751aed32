#!/usr/bin/env bash
# Installs the dependencies, builds Release and runs every test (ctest). CI runs this (.ci/run).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
ctest --preset release
