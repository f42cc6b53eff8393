#!/usr/bin/env bash
# Set everything up (idempotent) and run the whole test suite. Extra arguments go to pytest.
# Real datasets (../shared/data, never copied into the repo) are used when UWSTEREO_REAL_DATA
# points at them; it defaults to ../shared/data when that folder exists.
set -euo pipefail
cd "$(dirname "$0")/.."
python=$(bash scripts/setup.sh | tail -n 1)
if [ -z "${UWSTEREO_REAL_DATA:-}" ] && [ -d ../shared/data ]; then
  export UWSTEREO_REAL_DATA="$(cd ../shared/data && pwd)"
fi
exec "$python" -m pytest "$@"
