#!/usr/bin/env bash
# Idempotent set-up of everything uw-stereo needs on a Debian machine with Python 3.11:
#  - the X11/GL client libraries the bpy module loads (installed with apt-get when run as root,
#    otherwise named so you can install them);
#  - a virtual environment in .venv with the pinned requirements.txt (re-installed only when
#    requirements.txt changes).
# Usage: bash scripts/setup.sh     (prints the path of the environment's python on its last line)
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null || { echo "setup: $PY not found; install Python 3.11 (Debian: apt-get install python3.11 python3.11-venv)" >&2; exit 1; }

# sonames bpy needs -> the Debian packages that provide them
declare -A LIBS=([libX11.so.6]=libx11-6 [libXi.so.6]=libxi6 [libXrender.so.1]=libxrender1
                 [libXfixes.so.3]=libxfixes3 [libxkbcommon.so.0]=libxkbcommon0 [libSM.so.6]=libsm6
                 [libGL.so.1]=libgl1)
missing=()
for so in "${!LIBS[@]}"; do
  ldconfig -p 2>/dev/null | grep -q "$so" || missing+=("${LIBS[$so]}")
done
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "setup: installing ${missing[*]} (needed by the bpy module)" >&2
    apt-get update -qq >&2 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >&2
  else
    echo "setup: the bpy module needs these Debian packages: ${missing[*]}" >&2
    echo "       install them with: sudo apt-get install ${missing[*]}" >&2
    exit 1
  fi
fi

VENV=.venv
stamp="$VENV/.requirements.sha256"
want=$(sha256sum requirements.txt | cut -d' ' -f1)
if [ ! -x "$VENV/bin/python" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "setup: creating $VENV with requirements.txt (about a minute the first time)" >&2
  "$PY" -m venv "$VENV" >&2
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check -r requirements.txt >&2
  echo "$want" > "$stamp"
fi
echo "$PWD/$VENV/bin/python"
