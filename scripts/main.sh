#!/usr/bin/env bash
# Set everything up (idempotent) and run the main job on a project (default: the bundled sample):
# calibrate, correct, measure, write runs/<name>/ with the .blend, print the table.
# Usage: bash scripts/main.sh [PROJECT_DIR]   (an earlier run's outputs in runs/<name> are replaced)
set -euo pipefail
cd "$(dirname "$0")/.."
python=$(bash scripts/setup.sh | tail -n 1)
exec "$python" scripts/uw_job.py "${1:-sample_projects/flat_port_pair}" --overwrite
