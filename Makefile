# ODIN: derive -> generated -> runtime. See README.md.
PYTHON ?= python

.PHONY: derive sim test check-generated figures tune bench fmu robustness mutate embedded

## derive: regenerate generated/ from the SymPy derivation (byte-for-byte reproducible)
derive:
	PYTHONHASHSEED=0 $(PYTHON) -m derive generated

## sim: the Section 6 experiment (output feedback, paper's gains) into out/sim
sim:
	$(PYTHON) -m odin sim --out out/sim

## test: every test, the symbolic and slow ones included
test:
	$(PYTHON) -m pytest

## check-generated: fail with a diff when generated/ is not what `make derive` writes
check-generated:
	$(PYTHON) -m pytest -q tests/test_generated.py

## figures: the README's figures (Fig. 2 under both presets and both observer initializations,
## the Monte Carlo map)
figures:
	$(PYTHON) -m odin sim --out out/paper && cp out/paper/fig2.png docs/figures/fig2_paper.png
	$(PYTHON) -m odin sim --preset fast --out out/fast && cp out/fast/fig2.png docs/figures/fig2_fast.png
	$(PYTHON) -m odin sim --observer-init zero --out out/paper_zero && cp out/paper_zero/fig2.png docs/figures/fig2_paper_zero.png
	$(PYTHON) -m odin montecarlo -n 1000 --seed 0 --no-progress --out out/montecarlo-figure && cp out/montecarlo-figure/montecarlo.png docs/figures/montecarlo.png

## robustness: the robustness maps of docs/robustness.md (tables in out/robustness, figures
## docs/figures/robustness_*.png) and the wall-time cost of each departure
robustness:
	$(PYTHON) -m odin.commands.robustness --out out/robustness
	$(PYTHON) -m odin.commands.robustness --cost --out out/robustness

## tune: regenerate scenarios/tuned.toml (IPOPT through CVODES); the result also in out/gains-tune
tune:
	$(PYTHON) -m odin gains tune --save scenarios/tuned.toml

## bench: speed table (controller call, 60-s simulation vs SciPy, Monte Carlo, derive);
## needs the bench extra: pip install -e '.[bench]' (bench/run.py checks and says so); then the
## design page's latency in the browser (extra app and chromium, else it says it skipped)
bench:
	$(PYTHON) bench/run.py
	$(PYTHON) bench/app_latency.py

## fmu: the controller and plant FMI 2.0 co-simulation FMUs into out/fmu (needs the fmi extra)
fmu:
	$(PYTHON) -m odin fmu --out out/fmu

## mutate: apply each mutation of tools/mutations.toml in a throwaway copy, run the suite on it,
## print the killed/survived table and the score (slow: up to 90 min; see python tools/mutate.py --help;
## add a mutation there, pass options as MUTATE_ARGS="-j 2 --only ID --tests tests/test_cost.py")
mutate:
	$(PYTHON) tools/mutate.py $(MUTATE_ARGS)

## embedded: the controller step and the mission guidance step (odin/csrc/guidance.c)
## cross-compiled for Cortex-M4F (float, mps2-an386) and Cortex-M7 (double and float,
## mps2-an500), run under QEMU with semihosting: accuracy against the host, size, stack,
## instructions per step (docs/embedded.md; needs gcc-arm-none-eabi, libnewlib-arm-none-eabi,
## qemu-system-arm)
embedded:
	$(PYTHON) embedded/run.py --check
