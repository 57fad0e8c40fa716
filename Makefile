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
	$(BIN)/python diagrams/muscle_chain.py --out results/muscle_chain
	$(BIN)/python diagrams/stiffness_calibration.py --out results/stiffness_calibration
	$(BIN)/python diagrams/upper_limb.py --out results/upper_limb
	$(BIN)/python diagrams/lower_limb.py --out results/lower_limb

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py --out results/benchmarks

clean:
	rm -rf $(VENV) results
