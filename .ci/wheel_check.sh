#!/usr/bin/env bash
# The wheel, installed (not editable) into a fresh venv of the Python given as $1, used from an
# empty folder: the README's API example, Drake's RK3 as mirrored by exo_drake.rk3, one short run
# of each shipped loop (exo-drake lower-limb --cycles 1 among them), a rerun from scenario.yaml
# and a 2-run Monte Carlo study. With no argument: the newest Python >= 3.12 on the machine
# (pyenv's, or python3.13/python3.12 on PATH; EXO_DRAKE_SECOND_PYTHON overrides), which gets
# the newer Drake wheel.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
find_python() {
  local c
  for c in "${EXO_DRAKE_SECOND_PYTHON:-}" \
           $(ls -d "$(pyenv root 2>/dev/null || echo /root/.pyenv)"/versions/3.1[23]*/bin/python3 \
              2>/dev/null | sort -rV) \
           "$(command -v python3.13 || true)" "$(command -v python3.12 || true)"; do
    if [ -n "$c" ] && "$c" -c 'import sys; sys.exit(sys.version_info[:2] < (3, 12))' 2>/dev/null
    then echo "$c"; return 0; fi
  done
  return 1
}
if [ $# -ge 1 ]; then
  py=$1
else
  py=$(find_python) || { echo "wheel check: no Python >= 3.12 found (set EXO_DRAKE_SECOND_PYTHON)"; exit 1; }
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$py" -m venv "$work/venv"
"$work/venv/bin/python" -m pip install --quiet --upgrade pip
"$work/venv/bin/python" -m pip install --quiet "$repo[test]"
bin="$work/venv/bin"
echo "wheel check: $("$bin/python" -c 'import sys, importlib.metadata as m; print(sys.version.split()[0], "drake", m.version("drake"))')"
mkdir "$work/empty"
cd "$work/empty"
export NUMBA_CACHE_DIR="$work/numba"
sed -n '/^## The API in ten lines/,/^```$/p' "$repo/README.md" | sed '1,/^```python$/d;/^```$/d' \
  > "$work/api_example.py"
"$bin/python" "$work/api_example.py"
"$bin/python" -m pytest -q -p no:cacheprovider --rootdir="$repo" "$repo/tests/test_rk3.py"
"$bin/exo-drake" upper-limb --out "$work/upper" --duration 0.3 --no-html
"$bin/exo-drake" upper-limb --out "$work/upper_again" --config "$work/upper/scenario.yaml" --no-html
"$bin/exo-drake" lower-limb --out "$work/lower" --cycles 1 --no-html
printf 'duration_s: 0.3\n' > "$work/short.yaml"
printf 'parameters:\n  controller.gamma: !Uniform {min: 0.0005, max: 0.002}\n' > "$work/spec.yaml"
"$bin/exo-drake" monte-carlo --scenario upper_limb --runs 2 --workers 2 --config "$work/spec.yaml" \
  --out "$work/study" --scenario-config "$work/short.yaml" --no-progress
test -s "$work/study/runs.csv" && test -s "$work/upper/timeseries.sto"
echo "wheel check: ok ($("$bin/python" -c 'import sys; print(sys.version.split()[0])'))"
