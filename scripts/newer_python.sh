#!/usr/bin/env bash
# The second interpreter CI tests poil on: prints the path of a CPython 3.13 or newer, building
# one from source when this machine has none (Debian 12 ships 3.11, and Debian 13's binary
# python3.13 needs a newer glibc than Debian 12's).
#
#   scripts/newer_python.sh           # print its path (finding or building it)
#   scripts/newer_python.sh --build   # build into $PREFIX even when one is found
#
# Looked for, in order: $NEWER_PYTHON; python3.14 and python3.13 on PATH; pyenv's 3.13+ builds
# ($PYENV_ROOT/versions); a build of this script's in $PREFIX. The build: the CPython source
# that Debian 13 packages (`apt-get source` with a deb-src line for trixie, signed by Debian's
# archive keyring, in a private apt state: the machine's own sources are not touched), its
# build dependencies from Debian 12, `./configure && make`, installed under $PREFIX with pip.
# About 6 minutes on 2 cores; the result is kept (PREFIX is git-ignored).
#
# Settings (environment):
#   NEWER_PYTHON  an interpreter to use as it is (its version is still checked)
#   PREFIX        the build's home (default .python/ in the checkout)
#   SOURCE        the Debian source package (default python3.13)
set -euo pipefail
cd "$(dirname "$0")/.."
PREFIX=${PREFIX:-$PWD/.python}
SOURCE=${SOURCE:-python3.13}

log() { echo "newer_python: $*" >&2; }

is_newer() {  # $1 runs, is CPython 3.13+, and has venv, ssl and the compression modules
  [[ -n $1 && -x $1 ]] && "$1" -c 'import sys, ssl, venv, lzma, bz2, zlib, sqlite3, ctypes
sys.exit(not (sys.implementation.name == "cpython" and sys.version_info >= (3, 13)))' 2>/dev/null
}

found() {
  local candidate
  if [[ -n ${NEWER_PYTHON:-} ]]; then
    is_newer "$NEWER_PYTHON" || { log "NEWER_PYTHON=$NEWER_PYTHON is not a CPython 3.13+"; exit 2; }
    echo "$NEWER_PYTHON"
    return 0
  fi
  # pyenv's shims answer on PATH only for a selected version: its builds are looked at directly.
  for candidate in $(command -v python3.14 python3.13 2>/dev/null) \
    $(ls -d "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.1[3-9]*/bin/python3 2>/dev/null | sort -rV) \
    "$PREFIX/bin/python3"; do
    if is_newer "$candidate"; then
      echo "$candidate"
      return 0
    fi
  done
  return 1
}

build() {
  local work lists o
  work=$(mktemp -d)
  trap 'rm -rf "$work"' RETURN
  lists=$work/lists
  mkdir -p "$lists/partial"
  echo "deb-src [signed-by=/usr/share/keyrings/debian-archive-keyring.gpg]" \
    "http://deb.debian.org/debian trixie main" >"$work/sources.list"
  o=(-o "Dir::Etc::SourceList=$work/sources.list" -o "Dir::Etc::SourceParts=$work/none"
    -o "Dir::State::Lists=$lists" -o "APT::Sandbox::User=root")
  log "fetching Debian 13's $SOURCE source"
  apt-get "${o[@]}" -qq update >&2
  (cd "$work" && apt-get "${o[@]}" -qq source --download-only "$SOURCE" >&2)
  local headers=(libssl-dev libffi-dev zlib1g-dev libbz2-dev liblzma-dev libsqlite3-dev
    libreadline-dev uuid-dev libncurses-dev)
  local missing=()
  for pkg in "${headers[@]}"; do
    dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
  done
  if ((${#missing[@]})); then
    log "installing the build's headers: ${missing[*]}"
    DEBIAN_FRONTEND=noninteractive apt-get -qq install -y "${missing[@]}" >&2
  fi
  tar -xJf "$work"/"${SOURCE}"_*.orig.tar.xz -C "$work"
  log "building $(basename "$work"/Python-*) into $PREFIX"
  (
    cd "$work"/Python-*/
    ./configure -q --prefix="$PREFIX" --with-ensurepip=install >&2
    make -s -j"$(nproc)" >&2
    make -s install >&2
  ) >"$work/build.log" 2>&1 || {
    tail -30 "$work/build.log" >&2
    log "the build failed"
    exit 1
  }
  is_newer "$PREFIX/bin/python3" || { log "the build in $PREFIX lacks a module poil needs"; exit 1; }
}

if [[ ${1:-} == --build ]]; then
  build
  echo "$PREFIX/bin/python3"
  exit 0
fi
[[ $# -eq 0 ]] || { log "usage: scripts/newer_python.sh [--build]"; exit 2; }
found && exit 0
log "no CPython 3.13+ here: building one (kept in $PREFIX)"
build
echo "$PREFIX/bin/python3"
