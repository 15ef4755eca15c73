#!/usr/bin/env bash
# The project's regression sweep: every solver's declared runs on the tiny instances in results/baseline/instances,
# fixed seeds, small budgets; then `lavp-bench check` against results/baseline/runs.csv.
#
#   results/baseline/sweep.sh            # run the sweep into out/regression.db and check it (CI)
#   results/baseline/sweep.sh update     # run it and rewrite runs.csv (after a deliberate change)
#
# Exit code: that of `lavp-bench check` (0 same output, 1 regression or any change, 2 cannot compare),
# or of `lavp-bench run` when a solver cannot even be loaded. The check is --strict: a change that
# alters any solver's output fails until the baseline is updated on purpose. Budgets are counts
# (walks, ants, episodes) or searches that stop on their own (OR-Tools greedy descent, CP-SAT
# proving optimality, OMPL's rrtconnect at its first solution), with time limits only as generous
# caps, so every run is reproducible by seed on a machine of any speed.
set -euo pipefail
cd "$(dirname "$0")/../.."
BIN=${BIN:-.venv/bin}
OUT=${REGRESSION_OUT:-out/regression}
mode=${1:-check}

# Every registered solver's declared regression runs (Solver.regression_specs), so a plug-in that
# declares some is swept too; solvers that declare none are named.
specs=$("$BIN/python" -c 'from lavp_bench.model.solver import regression_specs as r; print(*r(), sep="\n")')
mapfile -t SOLVERS <<< "$specs"
"$BIN/python" -c 'from lavp_bench.model.solver import get_solver_class as g, solver_names as n
print("not in the regression sweep (no Solver.regression_specs):", *[s for s in n() if not g(s).regression_specs] or ["none"])'
# Tolerances are the solvers' own (Solver.regression_tolerance; see README.md here).
TOLERANCE=()

mkdir -p "$OUT"
rm -f "$OUT/runs.db" "$OUT/runs.db-wal" "$OUT/runs.db-shm"
args=()
for s in "${SOLVERS[@]}"; do args+=(--solver "$s"); done
start=$SECONDS
"$BIN/lavp-bench" run results/baseline/instances "${args[@]}" --seeds 2 --workers 2 --time-limit 120 \
  --db "$OUT/runs.db" --no-progress
echo "regression sweep: $((SECONDS - start)) s"

tol=()
for t in "${TOLERANCE[@]}"; do tol+=(--tolerance "$t"); done
case "$mode" in
  check)
    exec "$BIN/lavp-bench" check "$OUT/runs.db" --baseline results/baseline/runs.csv --strict "${tol[@]}" \
      --markdown "$OUT/check.md" ;;
  update)
    exec "$BIN/lavp-bench" check "$OUT/runs.db" --baseline results/baseline/runs.csv --update-baseline "${tol[@]}" ;;
  *)
    echo "usage: $0 [check|update]" >&2; exit 2 ;;
esac
