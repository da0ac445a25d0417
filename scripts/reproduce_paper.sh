#!/usr/bin/env bash
# Every experiment of the paper at the scale results/ holds, in the order that answers the main
# question (POIL against BC) first. Resumable: rerun it after any stop and it continues.
#
#   scripts/reproduce_paper.sh            # EXPERTS, WORK and DATA_ROOT may be set
#
# One Ray task per group, each a fresh process pinned to one free core with one XLA thread (the
# fastest arrangement for groups of a few members on a small machine: README, "Reproduce");
# Figure 2's three groups of 105 members each use the whole machine in turn instead (the local
# executor splits a group's members across the cores). Estimated compute on the project's
# 2-core machine, from measured per-update times: Table 1 about 41 core-hours (its tanh-head
# twin 10 more), Table 3 about 24, Table 2 (reduced) 5, Table 4 (reduced) 2, Figure 2 (reduced) 7.
set -euo pipefail
cd "$(dirname "$0")/.."
EXPERTS=${EXPERTS:-../shared/experts}
WORK=${WORK:-runs/reproduce}
common=(--experts "$EXPERTS" --work "$WORK" --results results --executor ray --task-cpus 1
        --no-progress)
if [ -n "${DATA_ROOT:-}" ]; then common+=(--data-root "$DATA_ROOT"); fi
poil=(poil)
if [ -x .venv/bin/poil ]; then poil=(.venv/bin/poil); fi

"${poil[@]}" reproduce table1 --scale full --methods BC "POIL λ=1" MCNN "${common[@]}"
"${poil[@]}" reproduce table1_heads --scale full "${common[@]}"  # adds the tanh-head groups
"${poil[@]}" reproduce table1 --scale full "${common[@]}"
"${poil[@]}" reproduce table3 --scale full "${common[@]}"
"${poil[@]}" reproduce table2 --scale reduced "${common[@]}"
"${poil[@]}" reproduce table4 --scale reduced "${common[@]}"
local=(--experts "$EXPERTS" --work "$WORK" --results results --no-progress)
if [ -n "${DATA_ROOT:-}" ]; then local+=(--data-root "$DATA_ROOT"); fi
"${poil[@]}" reproduce fig2 --scale reduced "${local[@]}"
