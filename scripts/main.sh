#!/usr/bin/env bash
# Set everything up (idempotent) and run the main job on a project (default: the bundled sample).
# Usage: bash scripts/main.sh [PROJECT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
python=$(bash scripts/setup.sh | tail -n 1)
exec "$python" -m uw_stereo_addon run "${1:-sample_projects/flat_port_pair}"
