# ODIN: derive -> generated -> runtime. See README.md.
PYTHON ?= python

.PHONY: derive sim test check-generated figures tune bench mutate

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

## figures: the README's figures (Fig. 2 under both presets and both observer initializations)
figures:
	$(PYTHON) -m odin.sim --out out/paper && cp out/paper/fig2.png docs/figures/fig2_paper.png
	$(PYTHON) -m odin.sim --preset fast --out out/fast && cp out/fast/fig2.png docs/figures/fig2_fast.png
	$(PYTHON) -m odin.sim --observer-init zero --out out/paper_zero && cp out/paper_zero/fig2.png docs/figures/fig2_paper_zero.png

## tune: regenerate scenarios/tuned.toml (IPOPT through CVODES)
tune:
	$(PYTHON) -m odin.gains tune --out scenarios/tuned.toml

## bench: speed table (controller call, 60-s simulation vs SciPy, Monte Carlo, derive)
bench:
	$(PYTHON) bench/run.py

## mutate: apply each mutation of tools/mutations.toml in a throwaway copy, run the suite on it,
## print the killed/survived table and the score (slow: up to 90 min; see python tools/mutate.py --help;
## add a mutation there, pass options as MUTATE_ARGS="-j 2 --only ID --tests tests/test_cost.py")
mutate:
	$(PYTHON) tools/mutate.py $(MUTATE_ARGS)
