#!/usr/bin/env bash
# The wheel, installed (not editable) into a fresh venv, used from an empty folder: the README's
# API example, Drake's RK3 as mirrored by exo_drake.rk3, one short run of each shipped loop
# (exo-drake lower-limb --cycles 1 among them), a rerun from scenario.yaml and a 2-run Monte
# Carlo study.
#
# Usage: wheel_check.sh PYTHON
#   PYTHON is a version (3.10, 3.12, ...) or an interpreter (python3, /path/to/python).
#   A version is looked for, in order, in $EXO_DRAKE_PYTHON_3_12 (for 3.12; likewise for the
#   others), pyenv's interpreters ($(pyenv root)/versions/3.12.*, newest first), python3.12 on
#   PATH, /usr/local/bin and /usr/bin; each candidate must run and report that version (a pyenv
#   shim that is not activated does not). None found: the check fails, naming the version.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
start=$SECONDS
if [ $# -ne 1 ]; then
  echo "usage: $0 PYTHON   (a version such as 3.12, or an interpreter such as python3)" >&2
  exit 2
fi
want=$1
is_version() {  # runs "$1" and checks it is Python $2 (major.minor)
  "$1" -c "import sys; sys.exit('%d.%d' % sys.version_info[:2] != '$2')" >/dev/null 2>&1
}
find_python() {  # the interpreter of version $1, or nothing
  local v=$1 c var="EXO_DRAKE_PYTHON_${1//./_}"
  local root
  root=$(pyenv root 2>/dev/null || echo "$HOME/.pyenv")
  for c in "${!var:-}" \
           $(ls -d "$root"/versions/"$v".*/bin/python"$v" 2>/dev/null | sort -rV) \
           "$(command -v "python$v" || true)" "/usr/local/bin/python$v" "/usr/bin/python$v"; do
    if [ -n "$c" ] && is_version "$c" "$v"; then echo "$c"; return 0; fi
  done
  return 1
}
if [[ $want =~ ^3\.[0-9]+$ ]]; then
  py=$(find_python "$want") || {
    var="EXO_DRAKE_PYTHON_${want//./_}"
    echo "wheel check: FAILED: no Python $want found (looked at \$$var, pyenv's versions/$want.*," \
         "python$want on PATH, /usr/local/bin, /usr/bin); install it or set $var" >&2
    exit 1
  }
else
  py=$(command -v "$want" || true)
  if [ -z "$py" ] || ! "$py" -c '' 2>/dev/null; then
    echo "wheel check: FAILED: interpreter $want not found or does not run" >&2
    exit 1
  fi
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$py" -m venv "$work/venv"
"$work/venv/bin/python" -m pip install --quiet --upgrade pip
"$work/venv/bin/python" -m pip install --quiet "$repo[test]"
bin="$work/venv/bin"
versions=$("$bin/python" -c 'import sys, importlib.metadata as m
print("Python", sys.version.split()[0], "Drake", m.version("drake"))')
echo "wheel check: $versions ($py)"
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
echo "wheel check: ok: $versions, $((SECONDS - start)) s"
