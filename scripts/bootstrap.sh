#!/usr/bin/env bash
# One-step set-up and run on a fresh Debian/Ubuntu machine.
#   bash scripts/bootstrap.sh demo [ARGS]   -> acemsl demo (the main job)
#   bash scripts/bootstrap.sh test [ARGS]   -> the test suite (pytest)
#   bash scripts/bootstrap.sh ARGS          -> any acemsl subcommand
# Installs what is missing: the EGL/Mesa Debian packages for headless rendering (when running
# as root, or with sudo), a virtual environment in .venv with the package and its test extras.
set -euo pipefail
cd "$(dirname "$0")/.."

apt_missing=()
for pkg in libegl1 libgl1-mesa-dri; do
  dpkg -s "$pkg" >/dev/null 2>&1 || apt_missing+=("$pkg")
done
PY="${PYTHON:-}"
if [ -z "$PY" ]; then
  for cand in python3.11 python3.12 python3; do
    if command -v "$cand" >/dev/null 2>&1; then PY="$cand"; break; fi
  done
fi
if [ -z "$PY" ]; then apt_missing+=(python3 python3-venv); PY=python3; fi
if ! "$PY" -c 'import venv, ensurepip' >/dev/null 2>&1; then apt_missing+=(python3-venv); fi
if [ "${#apt_missing[@]}" -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then SUDO=""; elif command -v sudo >/dev/null 2>&1; then SUDO="sudo"; else SUDO="none"; fi
  if [ "$SUDO" = none ]; then
    echo "bootstrap: missing Debian packages ${apt_missing[*]} and no root/sudo to install them" >&2
  else
    echo "bootstrap: installing ${apt_missing[*]}" >&2
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${apt_missing[@]}" >/dev/null
  fi
fi

if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
stamp=.venv/.acemsl-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  .venv/bin/python -m pip install -q --upgrade pip >/dev/null
  .venv/bin/python -m pip install -q -e ".[test]"
  touch "$stamp"
fi

export MUJOCO_GL="${MUJOCO_GL:-egl}"
case "${1:-demo}" in
  demo) shift || true; exec .venv/bin/acemsl demo "$@" ;;
  test) shift; exec .venv/bin/python -m pytest "$@" ;;
  *) exec .venv/bin/acemsl "$@" ;;
esac
