#!/usr/bin/env bash
# Configures and builds Pelt (Release, with tests and benchmarks) into build/release.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake --preset release >/dev/null
cmake --build --preset release
