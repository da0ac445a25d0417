#!/usr/bin/env bash
# Every experiment of the paper at the scale results/ holds: Table 1's BC, POIL and MCNN first
# (the main question), then the reduced experiments (cheap, every table filled), then the
# expensive rest. Resumable: rerun it after any stop and it continues.
#
#   scripts/reproduce_paper.sh            # EXPERTS (else POIL_EXPERTS), WORK, DATA_ROOT, LANES, DEADLINE, RESUMABLE, POIL may be set
#   scripts/reproduce_paper.sh --status   # where each experiment stands (one `poil status`), any time
#
# DEADLINE (any time `date -d` reads: "02:40", "now + 150 minutes"): the end of this sitting;
# a group that the measured rates say would not finish by then is left to the next sitting
# (`poil reproduce --deadline`), so a machine whose run directories do not outlive it spends
# its last hour on groups that finish. RESUMABLE=1 (with DEADLINE; the run directories outlive
# the sitting): those groups start anyway once every group that fits has run, and resume in the
# next sitting (`poil reproduce --resumable`).
#
# LANES unset or 0: one Ray task per group, each a fresh process pinned to one free core with
# one XLA thread (the fastest arrangement for groups of a few members on a small machine:
# README, "Reproduce"). LANES=N: N local processes instead, lane i pinned to core i (holding
# poil's lock on that core, so Ray-pinned tasks keep off it) with one XLA thread, all working
# through the same queue: a group one lane trains, the others skip (`poil reproduce` leaves a
# locked run directory to its owner). Both give the same numbers (same thread layout).
# Compute on the project's 2-core machine, from measured group times (one core, 3 seeds,
# 100k steps: BC and MCNN 16-17 min, POIL's 6 members 37, IQ-Learn 103, O-DICE 125): Table 1
# about 45 core-hours (its tanh-head twin 8 more), Table 3 about 24, Table 2 (reduced) 4.5,
# Table 4 (reduced) 2.6, Figure 2 (reduced) 3.3 (the last three measured: results/*/reduced).
set -euo pipefail
cd "$(dirname "$0")/.."
EXPERTS=${EXPERTS:-${POIL_EXPERTS:-}}  # the experts folder: docs/experts.md
WORK=${WORK:-runs/reproduce}
LANES=${LANES:-0}
if [ -n "${DEADLINE:-}" ]; then  # absolute once, so every later command has the same one
  DEADLINE=$(date -d "$DEADLINE" +%Y-%m-%dT%H:%M:%S)
  export DEADLINE
fi
# POIL: the poil command to run (default .venv's, else the one on PATH).
poil=(poil)
if [ -x .venv/bin/poil ]; then poil=(.venv/bin/poil); fi
if [ -n "${POIL:-}" ]; then poil=("$POIL"); fi

queue() {  # the experiments in order; "$@": the executor's options
  local common=(--work "$WORK" --results results --no-progress "$@")
  if [ -n "$EXPERTS" ]; then common+=(--experts "$EXPERTS"); fi
  if [ -n "${DATA_ROOT:-}" ]; then common+=(--data-root "$DATA_ROOT"); fi
  if [ -n "${DEADLINE:-}" ] && [ "${1:-}" != --executor ]; then
    common+=(--deadline "$DEADLINE")
    if [ -n "${RESUMABLE:-}" ]; then common+=(--resumable); fi
  fi
  # The readings study first (issue "Fidelity"): R0 and H1 on MuJoCo, then every reading in
  # the experiment's order (Adroit's data is collected when its first group comes)
  "${poil[@]}" reproduce readings --scale reduced --tasks halfcheetah hopper walker2d \
    --methods "BC · R0" "BC · H1" "POIL λ=1 · R0" "POIL λ=1 · H1" "POIL λ=0 · R0" \
    "POIL λ=0 · H1" "${common[@]}"
  "${poil[@]}" reproduce readings --scale reduced "${common[@]}"
  # Whether Table 3's mean negative carries a gradient (reduced: 6 groups of its own, the rest
  # the screen's)
  "${poil[@]}" reproduce table3_negative --scale reduced "${common[@]}"
  # Then the chosen reading (CHOSEN_READING in experiments.py) at full scale: Table 1 and
  # Table 3, Table 2, then Table 4 and Figure 2 under the reading
  "${poil[@]}" reproduce table1_reading --scale full "${common[@]}"
  "${poil[@]}" reproduce table3_reading --scale full "${common[@]}"
  "${poil[@]}" reproduce table2 --scale full "${common[@]}"
  # Why POIL beats BC under H1: its weighting or its negative (9 new groups, 2.3 core-hours)
  "${poil[@]}" reproduce table1_mechanism --scale full "${common[@]}"
  "${poil[@]}" reproduce table4_reading --scale full "${common[@]}"
  "${poil[@]}" reproduce fig2_reading --scale full "${common[@]}"
  "${poil[@]}" reproduce table1 --scale full --methods BC "POIL λ=1" MCNN "${common[@]}"
  "${poil[@]}" reproduce table2 --scale reduced "${common[@]}"
  "${poil[@]}" reproduce table4 --scale reduced "${common[@]}"
  "${poil[@]}" reproduce fig2 --scale reduced "${common[@]}"
  local g=" · gauss"  # Table 3's paper columns (the Gaussian head) before its beyond-paper ones
  "${poil[@]}" reproduce table3 --scale full --methods "BC$g" "POIL$g" "POIL w/o sigmoid$g" \
    "POIL w/o stochastic$g" "POIL w/o both$g" "${common[@]}"
  # BC and POIL on the tanh head too (the head decides the BC-versus-POIL gap), before the
  # baselines that cost most
  "${poil[@]}" reproduce table1_heads --scale full "${common[@]}"
  "${poil[@]}" reproduce table1 --scale full "${common[@]}"  # IQ-Learn and O-DICE: 3/4 of it
  # The rest of the beyond-paper settings, at the reduced scale first: the preference losses
  # (the report's "which loss from few demonstrations") before Table 3's last tanh columns
  "${poil[@]}" reproduce table1_prefs --scale reduced "${common[@]}"
  "${poil[@]}" reproduce table1_prefs_reading --scale reduced "${common[@]}"
  "${poil[@]}" reproduce table3 --scale full "${common[@]}"
  "${poil[@]}" reproduce table1_tqc --scale reduced "${common[@]}"
  "${poil[@]}" reproduce table3_negative --scale full "${common[@]}"
  "${poil[@]}" reproduce table3_reading_h1 --scale full "${common[@]}"  # Table 3 under H1
  # Whether the policy network's initialisation (flax's or PyTorch's) moves Table 1's verdict
  "${poil[@]}" reproduce table1_init --scale reduced "${common[@]}"
}

status_of() {  # stands in for poil under --status: notes "reproduce EXP --scale S ..." once
  local experiment=$2 scale=smoke
  shift 2
  while [ $# -gt 0 ]; do
    if [ "$1" = --scale ]; then scale=$2; fi
    shift
  done
  if [ -z "${seen[$experiment:$scale]:-}" ]; then
    seen[$experiment:$scale]=1
    pairs+=("$experiment:$scale")
  fi
}

# In braces, ending in exit: bash parses the whole block before running it, so an edit to this
# file while a queue runs cannot make that queue read a shifted tail.
{
if [ "${1:-}" = "--status" ]; then  # reads the stores and run directories only, trains nothing
  declare -A seen=()
  pairs=()
  real=("${poil[@]}")
  poil=(status_of)
  queue
  "${real[@]}" status "${pairs[@]}" --brief --work "$WORK" --results results
elif [ "${1:-}" = "--lane" ]; then  # internal: one lane, already pinned by its parent
  export POIL_CPU_DEVICES=1 XLA_FLAGS="${XLA_FLAGS:+$XLA_FLAGS }--xla_cpu_multi_thread_eigen=false"
  queue
elif [ "$LANES" -gt 0 ]; then
  tmp=${TMPDIR:-/tmp}
  for ((i = 0; i < LANES; i++)); do
    flock -n "$tmp/poil-core-$i.lock" taskset -c "$i" "$0" --lane &
  done
  wait
else
  queue --executor ray --task-cpus 1
fi
exit
}
