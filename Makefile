# Two entry points: `make demo` (the main job) and `make test`.
# Both create .venv on first use and install the package into it.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

.PHONY: demo test bench clean
demo: $(STAMP)
	$(BIN)/exo-drake muscle-chain --out results/muscle_chain
	$(BIN)/exo-drake stiffness-calibration --out results/stiffness_calibration
	$(BIN)/exo-drake upper-limb --out results/upper_limb
	$(BIN)/exo-drake lower-limb --out results/lower_limb

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/exo-drake bench --out results/benchmarks

clean:
	rm -rf $(VENV) results
