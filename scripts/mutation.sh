#!/usr/bin/env bash
# Mutation testing (mutmut) of chosen modules, on demand - never part of `make test`.
#
#   scripts/mutation.sh [options] MODULE...
#
# MODULE: a module file or a package folder, as a path from the repository root:
#   rehab_gym/effort/  rehab_gym/adaptation.py  rehab_gym/task/  rehab_gym/envs/
#   rehab_gym/oracle.py  agents/  (agents/ is installed as rehab_gym.agents; handled here)
#
# Options:
#   --tests "ARGS"       pytest arguments selecting the tests that may kill the mutants
#                        (default: the fast suite, `tests -m "not slow"`). mutmut runs the
#                        selection once to record which tests call which function, then runs
#                        each mutant against only those tests.
#   --jobs N             mutants tested at once (default 1; the machine has 2 shared cores)
#   --isolation MODE     fork (default) | forkserver (for suites that load torch, e.g. agents/)
#   --fresh              forget earlier results (they are kept and reused otherwise)
#   --no-run             set up and print the summary of the last run only
#   --only "NAMES"       test only these mutants (names as `mutmut results` prints them)
#   --timeout-multiplier M
#                        a mutant's CPU-time limit is (its tests' measured time + 1 s) x M x 2
#                        (default: mutmut's 15; a hanging mutant then holds a worker that long)
#   --wall-limit S       every test's wall-clock limit in seconds (default 120): a mutant whose
#                        test outlives it ends its run, stack on stderr (tests/conftest.py), and
#                        counts as killed. A mutant that makes a thread wait forever sleeps
#                        without using CPU, so mutmut's own limit (on CPU time) never ends it
#
# It works on a copy of the tree in $MUTATION_DIR (default build/mutation/, ignored by git),
# so the working tree is never mutated and edits made meanwhile do not disturb a run. The
# copy is refreshed from the working tree at each start. Results: $MUTATION_DIR/summary.txt
# (score per module, the surviving mutants); `cd $MUTATION_DIR && mutmut show NAME` shows one.
# Runs under `nice -n 15`.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
venv_bin="${VENV_BIN:-$root/.venv/bin}"
work="${MUTATION_DIR:-$root/build/mutation}"
tests='tests -m "not slow"'
jobs=1
isolation=fork
fresh=0
run=1
only=""
timeout_multiplier=""
wall_limit=120
modules=()
while (($#)); do
    case "$1" in
        --tests) tests="$2"; shift 2 ;;
        --jobs) jobs="$2"; shift 2 ;;
        --isolation) isolation="$2"; shift 2 ;;
        --fresh) fresh=1; shift ;;
        --no-run) run=0; shift ;;
        --only) only="$2"; shift 2 ;;
        --timeout-multiplier) timeout_multiplier="$2"; shift 2 ;;
        --wall-limit) wall_limit="$2"; shift 2 ;;
        -h|--help) sed -n '2,32p' "$0"; exit 0 ;;
        -*) echo "unknown option $1" >&2; exit 2 ;;
        *) modules+=("$1"); shift ;;
    esac
done
if ((${#modules[@]} == 0)); then
    echo "usage: scripts/mutation.sh [options] MODULE... (see --help)" >&2
    exit 2
fi
if [[ ! -x "$venv_bin/mutmut" ]]; then
    echo "mutmut is not installed: $venv_bin/python -m pip install 'mutmut==3.10.0'" >&2
    exit 2
fi

# Which files to mutate, as paths in the copy (agents/ -> rehab_gym/agents/).
globs=()
for m in "${modules[@]}"; do
    m="${m#./}"
    [[ -e "$root/$m" ]] || { echo "no such module: $m" >&2; exit 2; }
    case "$m" in agents|agents/*) m="rehab_gym/$m" ;; esac
    if [[ "$m" == *.py ]]; then globs+=("$m"); else globs+=("${m%/}/*"); fi
done

mkdir -p "$work"
# mutmut keeps the mutated copies of earlier runs and does not regenerate them when the set
# of modules changes: start afresh then (or when asked).
if ((fresh)) || [[ "$(cat "$work/modules.txt" 2>/dev/null)" != "${globs[*]}" ]]; then
    rm -rf "$work/mutants"
fi
echo "${globs[*]}" >"$work/modules.txt"
# Refresh the copy (sources, tests, data files the tests read); keep mutants/ (the results).
for d in rehab_gym tests configs models notebooks; do
    rm -rf "${work:?}/$d"
    [[ -e "$root/$d" ]] && cp -a "$root/$d" "$work/$d"
done
rm -rf "$work/rehab_gym/agents"
cp -a "$root/agents" "$work/rehab_gym/agents"
cp -a "$root/pyproject.toml" "$work/pyproject.toml"
find "$work" -path "$work/mutants" -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +

{
    echo "# written by scripts/mutation.sh for: ${modules[*]}"
    echo "[mutmut]"
    echo "source_paths = rehab_gym"
    echo "only_mutate ="
    printf '    %s\n' "${globs[@]}"
    echo "also_copy ="
    printf '    %s\n' configs models notebooks
    echo "pytest_add_cli_args_test_selection ="
    # one pytest argument a line; shell-style quoting in --tests is honoured
    eval "set -- $tests"
    printf '    %s\n' "$@"
    echo "pytest_add_cli_args = -p no:cacheprovider"
    echo "process_isolation = $isolation"
    echo "use_git_change_detection = false"
    if [[ -n "$timeout_multiplier" ]]; then echo "timeout_multiplier = $timeout_multiplier"; fi
} >"$work/setup.cfg"

cd "$work"
if ((run)); then
    # shellcheck disable=SC2086  # $only: a list of names
    MUJOCO_GL="${MUJOCO_GL:-egl}" REHAB_GYM_TEST_WALL_LIMIT_S="$wall_limit" nice -n 15 "$venv_bin/mutmut" run --max-children "$jobs" $only \
        >"$work/run.log" 2>&1 || { tr '\r' '\n' <"$work/run.log" | tail -40; exit 1; }
fi
"$venv_bin/mutmut" results --all true >"$work/results.txt" 2>/dev/null
"$venv_bin/python" - "$work/results.txt" "${modules[@]}" >"$work/summary.txt" <<'PY'
"""Score per module from `mutmut results --all true` (lines `NAME: STATUS`).

Detected = killed, timeout (the mutant made the tests hang: caught) or caught by type check.
Every other status (survived, no tests, suspicious, ...) counts against the score.
"""

import re
import sys
from collections import Counter, defaultdict

DETECTED = ("killed", "timeout", "caught by type check")
path, modules = sys.argv[1], sys.argv[2:]
counts: dict[str, Counter] = defaultdict(Counter)
survivors: list[str] = []
for line in open(path, encoding="utf-8"):
    if ":" not in line:
        continue
    name, status = (s.strip() for s in line.rsplit(":", 1))
    # rehab_gym.effort.fitting.x_fit__mutmut_3 or rehab_gym.rls.xǁClassǁmethod__mutmut_3
    module = re.split(r"\.x(?:_|ǁ)", name, maxsplit=1)[0]
    counts[module][status] += 1
    if status not in DETECTED:
        survivors.append(f"{status:>12}  {name}")
print(f"mutmut over: {' '.join(modules)}")
print(f"{'module':45} {'detected':>8} {'total':>6} {'score':>7}   by status")
tk = tt = 0
for module in sorted(counts):
    c = counts[module]
    total, detected = sum(c.values()), sum(c[s] for s in DETECTED)
    tk, tt = tk + detected, tt + total
    by_status = ", ".join(f"{s} {n}" for s, n in sorted(c.items()))
    print(f"{module:45} {detected:8d} {total:6d} {detected / total:7.1%}   {by_status}")
if tt:
    print(f"{'all':45} {tk:8d} {tt:6d} {tk / tt:7.1%}")
print(f"\nnot killed ({len(survivors)}):")
print("\n".join(survivors))
PY
cat "$work/summary.txt"
