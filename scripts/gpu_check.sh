#!/usr/bin/env bash
# The GPU check, for the GPU machines this project is lent (the device tool): their image holds
# Python 3.12 with JAX, its CUDA 13 plugin, flax, optax, numba, h5py, pytest and torch, and no
# network; a run carries at most 64 MiB of ignored files with the working tree. The check uses
# the image's own python3 and JAX and installs only what the image lacks (the pinned simulators,
# Minari, tyro and their small dependencies) from wheels brought in .whl/, with
# `pip --no-index --no-deps --target`. Then: nvidia-smi, every version poil relies on checked,
# JAX on the GPU, the GPU tests (tests/end_to_end/test_gpu.py, marker `gpu`), and
# `poil bench --json` with 1, 27 and 105 members and both PyTorch peers, then an estimate of
# Table 1 at full scale from rates measured there (scripts/table1_estimate.py), in under 8 minutes.
# Its figures go to benchmarks/RESULTS.md, the card named (docs/usage.md, "GPU").
#
#   scripts/gpu_check.sh --download   # here (PyPI): fetch those wheels for CPython 3.12 into .whl/
#   scripts/gpu_check.sh              # there: the check, its files in $OUT
#
# As one device call: carry [".whl"], command `scripts/gpu_check.sh`, timeout_s 560.
#
# Settings (environment):
#   PYTHON     the image's interpreter (default python3)
#   WHEELS     the wheel folder (default .whl, git-ignored)
#   IMAGE      the file naming the image's distributions (default scripts/gpu_image.txt): what
#              --download leaves out
#   SITE       where the wheels are installed (default a fresh folder under /tmp)
#   OUT        where nvidia-smi.txt, the logs, bench.json, table1_estimate.json and summary.txt
#              go (default gpu-check-out/; on a device machine the tool's own $OUT)
#   PEERS      the folder of peer_torch_poil.py and peer_torch_vmap.py; default shared/bench in
#              the checkout, else ../shared/bench
#   MEMBERS    the bench's member counts (default "1 27 105"); empty: no bench, no estimate
#   BUDGET     seconds for the whole check (default 470); every step runs under `timeout` with
#              at most what is left, so the bench gets whatever the steps before it did not use
#   BACKEND    the JAX backend the check insists on (default gpu; `cpu` rehearses the check on a
#              machine without one, tests/end_to_end/test_gpu_check.py)
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
WHEELS=${WHEELS:-.whl}
IMAGE=${IMAGE:-scripts/gpu_image.txt}
OUT=${OUT:-gpu-check-out}
BUDGET=${BUDGET:-470}
BACKEND=${BACKEND:-gpu}
MEMBERS=${MEMBERS-1 27 105}
CARRY_MIB=64  # what a device run carries with the working tree, at most

die() {
  echo "gpu_check: $*" >&2
  exit 2
}

if [[ ${1:-} == --download ]]; then
  # The image's platform, whatever this machine is: Linux x86_64, CPython 3.12. Under
  # --platform pip takes binary wheels only and matches each manylinux tag exactly: all of
  # them, from the oldest glibc up. poil's dependencies are resolved as a whole, then only what
  # they reach through distributions the image lacks is kept (scripts/gpu_requirements.py; the
  # versions of what the image holds are checked there, before anything runs).
  platforms=(--platform any --platform manylinux2014_x86_64)
  for n in $(seq 17 39); do platforms+=(--platform "manylinux_2_${n}_x86_64"); done
  all=$(mktemp -d)
  trap 'rm -rf "$all"' EXIT
  "$PYTHON" -m pip download -q -d "$all" --only-binary=:all: --implementation cp \
    --python-version 3.12 "${platforms[@]}" .
  chosen=$("$PYTHON" scripts/gpu_requirements.py carry "$all" "$IMAGE")
  rm -rf "$WHEELS"
  mkdir -p "$WHEELS"
  for wheel in $chosen; do cp "$all/$wheel" "$WHEELS/"; done
  ls "$WHEELS"
  kib=$(du -sk "$WHEELS" | cut -f1)
  echo "gpu_check: $(ls "$WHEELS" | wc -l) wheels, $((kib / 1024)) MiB to carry in $WHEELS" \
    "(at most $CARRY_MIB)"
  ((kib <= CARRY_MIB * 1024)) || die "$WHEELS is over the $CARRY_MIB MiB a device run carries"
  exit 0
fi
[[ $# -eq 0 ]] || die "usage: scripts/gpu_check.sh [--download]"

mkdir -p "$OUT"
: >"$OUT/summary.txt"
start=$SECONDS
failed=()
summary() { echo "$*" | tee -a "$OUT/summary.txt"; }
left() { echo $((BUDGET - (SECONDS - start))); }

# step NAME CAP CMD...: CMD under `timeout` (CAP seconds, or what is left if less), its output
# shown and kept in $OUT/NAME.log; a failure is recorded and the check goes on to the next step.
step() {
  local name=$1 cap=$2 t rc t0
  shift 2
  t=$(left)
  ((t < cap)) || t=$cap
  if ((t <= 0)); then
    summary "$name: not run (the ${BUDGET}s budget is spent)"
    failed+=("$name")
    return
  fi
  echo "== $name (at most ${t}s)"
  t0=$SECONDS
  set +e
  timeout "$t" "$@" 2>&1 | tee "$OUT/$name.log"
  rc=${PIPESTATUS[0]}
  set -e
  summary "$name: exit status $rc after $((SECONDS - t0))s$( ((rc == 124)) && echo ' (timed out)')"
  ((rc == 0)) || failed+=("$name")
}

command -v nvidia-smi >/dev/null || die "no nvidia-smi here: this check needs an NVIDIA GPU"
nvidia-smi | tee "$OUT/nvidia-smi.txt"

command -v "$PYTHON" >/dev/null || die "no $PYTHON here (set PYTHON to the image's interpreter)"
"$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 11))' \
  || die "$PYTHON is Python $("$PYTHON" -V 2>&1): poil needs 3.11 or newer"
"$PYTHON" -c 'import jax' 2>/dev/null || die "$PYTHON has no JAX: the image's own is what this uses"
if [[ $BACKEND == gpu ]]; then
  "$PYTHON" -c 'import importlib.util as u, sys
sys.exit(not any(u.find_spec(f"jax_plugins.xla_cuda{v}") for v in (13, 12)))' \
    || die "$PYTHON's JAX has no CUDA plugin (jax-cuda13-plugin or jax-cuda12-plugin)"
fi
compgen -G "$WHEELS/*.whl" >/dev/null \
  || die "no wheels in $WHEELS: run scripts/gpu_check.sh --download on a machine with PyPI" \
    "and carry $WHEELS"

SITE=${SITE:-$(mktemp -d /tmp/poil-gpu-site.XXXXXX)}
step install 120 "$PYTHON" -m pip install -q --no-index --no-deps --no-compile \
  --disable-pip-version-check --target "$SITE" "$WHEELS"/*.whl
((${#failed[@]} == 0)) || die "the install failed (see $OUT/install.log)"
# poil itself from this checkout, built with the image's setuptools (no index to fetch one);
# where that cannot build it, the checkout's src/ is imported as it is, without its metadata.
if "$PYTHON" -m pip install -q --no-index --no-deps --no-build-isolation --no-compile \
  --disable-pip-version-check --target "$SITE" . >"$OUT/install-poil.log" 2>&1; then
  summary "poil: installed from the checkout"
else
  summary "poil: not built by the image's setuptools (see $OUT/install-poil.log): src/ imported"
  export PYTHONPATH=$PWD/src${PYTHONPATH:+:$PYTHONPATH}
fi
export PYTHONPATH=$SITE${PYTHONPATH:+:$PYTHONPATH}
export PATH=$SITE/bin:$PATH
"$PYTHON" scripts/gpu_requirements.py check "$SITE" | tee "$OUT/requirements.log" \
  || die "the image lacks versions poil needs (above): carry those wheels too"
summary "versions: $("$PYTHON" -c 'import json; from poil.provenance import package_versions as v
print(json.dumps(v()))')"

# Nothing else runs if JAX is not on the backend asked for: the GPU tests would all skip, and pass.
step backend 90 "$PYTHON" -c "import jax
print(jax.__version__, jax.default_backend(), jax.devices())
raise SystemExit(jax.default_backend() != '$BACKEND')"
((${#failed[@]} == 0)) || die "JAX does not run on the $BACKEND here (see $OUT/backend.log)"

step gpu-tests 150 "$PYTHON" -m pytest -m gpu -q -rs -p no:cacheprovider tests/end_to_end/test_gpu.py

if [[ -n $MEMBERS ]]; then
  if [[ -z ${PEERS:-} ]]; then
    PEERS=shared/bench
    [[ -f $PEERS/peer_torch_vmap.py ]] || PEERS=../shared/bench
  fi
  for peer in peer_torch_poil.py peer_torch_vmap.py; do
    [[ -f $PEERS/$peer ]] || die "no $PEERS/$peer: set PEERS to the folder of both torch peers"
  done
  t=$(left)
  if ((t > 0)); then
    echo "== bench (at most ${t}s)"
    t0=$SECONDS
    set +e
    # shellcheck disable=SC2086  # MEMBERS: one word per count
    timeout "$t" "$PYTHON" -m poil.cli bench --json --members $MEMBERS \
      --peer "$PEERS/peer_torch_poil.py" "$PEERS/peer_torch_vmap.py" \
      >"$OUT/bench.json" 2>"$OUT/bench.log"
    rc=$?
    set -e
    cat "$OUT/bench.json"
    summary "bench: exit status $rc after $((SECONDS - t0))s$( ((rc == 124)) && echo ' (timed out)')"
    ((rc == 0)) || failed+=(bench)
  else
    summary "bench: not run (the ${BUDGET}s budget is spent)"
    failed+=(bench)
  fi
else
  summary "bench: not run (MEMBERS is empty)"
fi

# Table 1 at full scale on this machine, from the rates measured here (what is left of the budget).
if [[ -n $MEMBERS ]]; then
  step table1-estimate 150 "$PYTHON" scripts/table1_estimate.py --out "$OUT/table1_estimate.json"
fi

summary "total: $((SECONDS - start))s; failed: ${failed[*]:-none}"
((${#failed[@]} == 0))
