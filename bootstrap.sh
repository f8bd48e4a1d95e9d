#!/usr/bin/env bash
# Set up synergy-lab in this checkout and run something.
#
#   bash bootstrap.sh main    set up, then run the main job (synergy pipeline) on the default data
#   bash bootstrap.sh test    set up with the test tools, then run the whole test suite
#   bash bootstrap.sh setup   only set up
#
# What it does (safe to re-run; finished steps are skipped):
#   1. Debian/Ubuntu packages: Python 3.11+ with venv, Mesa's headless OpenGL (EGL, OSMesa).
#      As root they are installed with apt-get; otherwise with sudo if available, or the
#      script stops and prints the apt-get line for an administrator.
#   2. A virtual environment in .venv/ with the pinned versions of constraints.txt.
set -euo pipefail
cd "$(dirname "$0")"

ACTION="${1:-main}"
shift || true
APT_PACKAGES=(python3 python3-venv python3-pip libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libosmesa6
              xvfb xdotool libportaudio2 libjack-jackd2-0
              # Qt's xcb platform (PsychoPy's participant dialog): libraries PyQt6 does not ship
              libxcb-icccm4 libxcb-keysyms1 libxcb-image0 libxcb-render-util0 libxcb-shape0
              libxcb-xkb1 libxkbcommon-x11-0 libxcb-cursor0)
EXTRAS="render,c3d,distributed,experiments,analysis,test"
# Only for the test suite: the BIDS validator (npm) and a headless browser for the reports.
TEST_APT_PACKAGES=(chromium)
BIDS_VALIDATOR_VERSION=1.15.0

log() { printf '[bootstrap] %s\n' "$*"; }

install_apt() {  # install_apt PACKAGE...: those not installed yet
  local missing=()
  for p in "$@"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  if ! command -v apt-get >/dev/null; then
    log "not a Debian/Ubuntu system: install these (or their equivalents) yourself: ${missing[*]}"
    return 0
  fi
  local sudo=""
  if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null && sudo -n true 2>/dev/null; then sudo="sudo"; else
      log "missing system packages: ${missing[*]}"
      log "ask an administrator to run: apt-get install -y ${missing[*]}"
      exit 1
    fi
  fi
  log "installing system packages: ${missing[*]}"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
}

find_python() {
  for py in "${PYTHON:-}" python3.13 python3.12 python3.11 python3; do
    [ -n "$py" ] || continue
    if command -v "$py" >/dev/null 2>&1 && "$py" -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null; then
      echo "$py"; return 0
    fi
  done
  return 1
}

pick_python() {
  if find_python; then return 0; fi
  # an older distribution (e.g. Ubuntu 22.04 ships 3.10): its python3.11 packages
  if command -v apt-get >/dev/null && [ -z "${PYTHON:-}" ]; then
    install_apt python3.11 python3.11-venv >&2
    if find_python; then return 0; fi
  fi
  log "Python >= 3.11 is needed (set PYTHON=/path/to/python3.11)" >&2; exit 1
}

setup_venv() {
  local py stamp want
  py="$(pick_python)"
  if [ ! -x .venv/bin/python ]; then
    log "creating .venv with $py"
    "$py" -m venv .venv
  fi
  want="$(cat constraints.txt pyproject.toml | sha256sum | cut -d' ' -f1) $EXTRAS"
  stamp=.venv/.synergy-installed
  if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && .venv/bin/python -c 'import synergy_core, pyrender' 2>/dev/null; then
    return 0
  fi
  log "installing Python packages (pinned by constraints.txt)"
  .venv/bin/python -m pip install -q --disable-pip-version-check --upgrade "pip>=24"
  .venv/bin/python -m pip install -q --disable-pip-version-check -c constraints.txt -e ".[$EXTRAS]"
  .venv/bin/python -m pip install -q --disable-pip-version-check -c constraints.txt --no-deps pyrender
  echo "$want" > "$stamp"
}

setup_test_tools() {  # the official BIDS validator in .tools/bids (node), checked by its version
  local bin=.tools/bids/node_modules/.bin/bids-validator
  if [ -x "$bin" ] && [ "$("$bin" --version 2>/dev/null)" = "$BIDS_VALIDATOR_VERSION" ]; then return 0; fi
  log "installing bids-validator $BIDS_VALIDATOR_VERSION (npm) into .tools/bids"
  npm install --prefix .tools/bids --no-audit --no-fund --silent "bids-validator@$BIDS_VALIDATOR_VERSION"
  [ "$("$bin" --version)" = "$BIDS_VALIDATOR_VERSION" ]
}

install_apt "${APT_PACKAGES[@]}"
if [ "$ACTION" = test ]; then
  install_apt "${TEST_APT_PACKAGES[@]}"
  command -v npm >/dev/null || install_apt nodejs npm
fi
setup_venv
if [ "$ACTION" = test ]; then setup_test_tools; fi
export PATH="$PWD/.venv/bin:$PATH"

case "$ACTION" in
  setup) log "ready: activate with 'source .venv/bin/activate'" ;;
  main) exec synergy pipeline "$@" ;;
  test) exec python -m pytest -n 2 -q "$@" ;;
  *) log "unknown action '$ACTION' (main, test or setup)"; exit 2 ;;
esac
