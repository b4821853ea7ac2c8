# ODIN: derive -> generated -> runtime. See README.md.
PYTHON ?= python

.PHONY: derive sim test check-generated fig

## derive: regenerate generated/ from the SymPy derivation (byte-for-byte reproducible)
derive:
	PYTHONHASHSEED=0 $(PYTHON) -m derive generated

## sim: the Section 6 experiment (output feedback, paper's gains) into out/sim
sim:
	$(PYTHON) -m odin.sim --out out/sim

## test: every test, the symbolic and slow ones included
test:
	$(PYTHON) -m pytest

## check-generated: fail with a diff when generated/ is not what `make derive` writes
check-generated:
	$(PYTHON) -m pytest -q tests/test_generated.py
