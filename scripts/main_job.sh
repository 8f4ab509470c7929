#!/usr/bin/env bash
# The main job on the built-in default data. Until `auxft train` lands, it
# fits a tiny conv net with the engine to show the pieces work end to end.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
./build/apps/auxft demo "$@"
