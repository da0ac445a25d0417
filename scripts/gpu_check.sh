#!/usr/bin/env bash
# The GPU check: on an NVIDIA machine with no network, in the repository root of a copy of the
# working tree, within 8 minutes: install poil[cuda12,test,bench] from wheels brought along,
# print nvidia-smi, run the GPU tests (tests/end_to_end/test_gpu.py, marker `gpu`), then
# `poil bench --json` with 1, 27 and 105 members and both PyTorch peers. Its figures go to benchmarks/RESULTS.md,
# the card named (docs/usage.md, "GPU").
#
#   scripts/gpu_check.sh --download   # on a machine with PyPI: fetch every wheel into $WHEELS
#   scripts/gpu_check.sh              # on the GPU machine: the check, its files in $OUT
#
# Settings (environment):
#   WHEELS  the wheel folder (default wheels/, git-ignored)
#   OUT     where nvidia-smi.txt, the logs, bench.json and summary.txt go (default gpu-check-out/)
#   PYTHON  a Python 3.11 (poil's requires-python) to make the environment with; default python3.11
#   VENV    the environment: used as it is when it already holds poil and JAX's CUDA plugin,
#           else made with $PYTHON and filled from $WHEELS alone (pip --no-index). Default:
#           .venv when that one holds them (a carried environment), else .venv-gpu (git-ignored)
#   PEERS   the folder of peer_torch_poil.py and peer_torch_vmap.py; default shared/bench in
#           the checkout, else ../shared/bench (which a copy of the working tree lacks)
#   BUDGET  seconds for the whole check (default 470); every step runs under `timeout` with at
#           most what is left, so the bench gets whatever the steps before it did not use
#   PIP_EXTRA_INDEX_URL (with --download; pip reads it): https://download.pytorch.org/whl/cpu
#           fetches torch's CPU build (the peers run on the CPU) instead of PyPI's CUDA build
#
# What it needs, and what it cannot do. The wheels come to gigabytes: JAX's CUDA 12 PJRT plugin
# alone is 174 MB, the NVIDIA libraries it pulls (cuDNN, cuBLAS, ...) most of the rest. A device
# runner that carries at most 64 MiB of ignored files with the working tree cannot bring them:
# the check then needs a GPU machine that holds them already (a wheel cache or mounted folder as
# $WHEELS, or an environment with them installed as $VENV) and a Python 3.11. On a machine whose
# image has only another Python, or JAX's CUDA runtime at another version than poil's pinned JAX,
# it stops at its first step and says why; it never installs anything from a network.
set -euo pipefail
cd "$(dirname "$0")/.."

WHEELS=${WHEELS:-wheels}
OUT=${OUT:-gpu-check-out}
PYTHON=${PYTHON:-python3.11}
BUDGET=${BUDGET:-470}
EXTRAS=".[cuda12,test,bench]"

die() {
  echo "gpu_check: $*" >&2
  exit 2
}

if [[ ${1:-} == --download ]]; then
  # The GPU machine's platform, whatever this machine is: Linux x86_64, CPython 3.11. pip picks
  # binary wheels alone under --platform; poil itself is built there from the checkout, with
  # setuptools and wheel (its build requirements) from the same folder.
  mkdir -p "$WHEELS"
  "$PYTHON" -m pip download -d "$WHEELS" --only-binary=:all: --implementation cp \
    --python-version 3.11 --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 \
    --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
    "$EXTRAS" "setuptools>=68" wheel
  du -sh "$WHEELS"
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

has_gpu_env() {  # poil and JAX's CUDA 12 plugin importable in environment $1
  [[ -x $1/bin/python ]] && "$1/bin/python" -c 'import importlib.util as u, sys
sys.exit(not (u.find_spec("poil") and u.find_spec("jax_plugins.xla_cuda12")))' 2>/dev/null
}
if [[ -z ${VENV:-} ]]; then
  VENV=.venv-gpu
  if has_gpu_env .venv; then VENV=.venv; fi
fi
if has_gpu_env "$VENV"; then
  summary "install: none, $VENV already holds poil and the CUDA plugin"
else
  compgen -G "$WHEELS/jax_cuda12_plugin-*.whl" >/dev/null \
    || die "no CUDA plugin wheel in $WHEELS: fill it with scripts/gpu_check.sh --download on a" \
      "machine with PyPI and bring it here (or set VENV to an environment that has poil[cuda12])"
  command -v "$PYTHON" >/dev/null || die "no $PYTHON here: poil needs Python 3.11 (set PYTHON)"
  [[ -x $VENV/bin/python ]] || "$PYTHON" -m venv "$VENV"
  step install 240 "$VENV/bin/python" -m pip install --no-index --find-links "$WHEELS" \
    --disable-pip-version-check -q -e "$EXTRAS"
  ((${#failed[@]} == 0)) || die "the install failed (see $OUT/install.log)"
fi
PY=$VENV/bin/python

# Nothing else runs if JAX did not find the GPU: the GPU tests would all skip, and pass.
step backend 90 "$PY" -c 'import jax
print(jax.default_backend(), jax.devices())
raise SystemExit(jax.default_backend() != "gpu")'
((${#failed[@]} == 0)) || die "JAX does not run on the GPU here (see $OUT/backend.log)"

step gpu-tests 150 "$PY" -m pytest -m gpu -q -rs -p no:cacheprovider tests/end_to_end/test_gpu.py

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
  timeout "$t" "$PY" -m poil.cli bench --json --members 1 27 105 \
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

summary "total: $((SECONDS - start))s; failed: ${failed[*]:-none}"
((${#failed[@]} == 0))
