# Two entry points: `make demo` (the main job) and `make test`.
# Both create .venv on first use and install the package into it.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
EXTRAS ?= test

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[$(EXTRAS)]"
	touch $(STAMP)

.PHONY: demo test bench docs clean
demo: $(STAMP)
	$(BIN)/exo-drake muscle-chain --out results/muscle_chain --overwrite
	$(BIN)/exo-drake stiffness-calibration --out results/stiffness_calibration --overwrite
	$(BIN)/exo-drake upper-limb --out results/upper_limb --overwrite
	$(BIN)/exo-drake lower-limb --out results/lower_limb --overwrite
	$(BIN)/exo-drake results --from results --out results/results.md

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/exo-drake bench --out results/benchmarks

docs: $(STAMP)
	$(BIN)/python -m pdoc -o docs/api exo_drake

clean:
	rm -rf $(VENV) results
