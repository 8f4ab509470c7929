#!/usr/bin/env bash
# Set up (packages + build), then run every test under ctest; prints ctest's summary.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cd build
ctest --output-on-failure -j "$(nproc)" --timeout 1500
