#!/usr/bin/env bash
# The long checks that the default test suite leaves out: the slow tests
# (cross-model against the FE, convergence studies, coverage studies, the
# large hypothesis runs) and the benchmarks whose figures docs/performance.md
# quotes. Run from a checkout with the project installed (pip install ".[test]"):
#
#     bash benchmarks/nightly.sh            # slow tests + benchmarks
#     bash benchmarks/nightly.sh --tests    # slow tests only
#
# Takes about 1-2 hours on 2 cores. Results of the benchmarks go to
# ${NIGHTLY_OUT:-nightly-out}/ (one log per script); the exit status is that
# of the slow test run, or of the first benchmark that failed.
set -uo pipefail
cd "$(dirname "$0")/.."
out="${NIGHTLY_OUT:-nightly-out}"
mkdir -p "$out"
export MPLBACKEND=Agg
status=0
echo "== slow tests ($(date -u +%FT%TZ))"
python -m pytest -q -m slow 2>&1 | tee "$out/slow-tests.log"
status=${PIPESTATUS[0]}
if [ "${1:-}" != "--tests" ]; then
  for script in benchmarks/bench_*.py benchmarks/cross_model.py; do
    [ -f "$script" ] || continue
    name=$(basename "$script" .py)
    echo "== $script ($(date -u +%FT%TZ))"
    if ! python "$script" > "$out/$name.log" 2>&1; then
      echo "   FAILED: see $out/$name.log"
      [ "$status" -eq 0 ] && status=1
    fi
  done
fi
echo "== done ($(date -u +%FT%TZ)), status $status"
exit "$status"
