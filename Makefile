# it2exp: two commands on a fresh machine: `make reproduce` and `make test` (each installs first).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
RUN := $(VENV)/bin/it2exp-run
STAMP := $(VENV)/.installed
TEST_STAMP := $(VENV)/.installed-test
# --no-compile: pip would byte-compile every file of every package (about 30 s of CPU here,
# most of a cold install); Python compiles what it imports, once, on first use. The venv's
# own pip (23.2 with Python 3.11) installs a pyproject project in editable mode as it is.
PIP_INSTALL = $(PY) -m pip install -q --no-compile
# That cache needs Python to be allowed to write it: with PYTHONDONTWRITEBYTECODE set (some
# sandboxes and CI images set it), every process would compile ~900 imported sources again,
# about 3.4 s of each it2exp-run's start here. Make's commands write it (into .venv and the
# tree's __pycache__/, which git ignores).
unexport PYTHONDONTWRITEBYTECODE

# `make reproduce`: the paper's three cases x {it2, type1} x {iait2f, baseline}, one fixed
# directory per cell, experiments/reproduce/<case>/<approximator>-<controller>/, so a rerun
# resumes (completed runs are kept) and the report step finds every cell. Each cell runs as
# REPRO_REPLICAS seeds with x(0) moved by 1e-12 (conf/perturbation/replicas.yaml); the report
# classifies a cell stable or erratic from their spread (reports/replicas.csv).
REPRO_DIR ?= experiments/reproduce
REPRO_OUT ?= reports
REPRO_REPLICAS ?= 32
# The cells run two at a time (joblib, one per core); REPRO_LAUNCHER=basic runs them in turn.
REPRO_LAUNCHER ?= joblib
REPRO_ARGS ?= hydra.launcher.n_jobs=2
# `make sweep`: an example multirun over two launchers' worth of jobs.
SWEEP_LAUNCHER ?= joblib
SWEEP_SEEDS ?= 4
SWEEP_ARGS ?=

.PHONY: install reproduce reproduce-check check-replicas test bench sweep clean

# `make install`: what `make reproduce` and the other runs need; `make test` adds the test
# extra (pytest, the peer libraries of the oracles, the SLURM launcher).
install: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PIP_INSTALL) -e .
	touch $(STAMP)

$(TEST_STAMP): $(STAMP)
	$(PIP_INSTALL) -e '.[test]'
	touch $(TEST_STAMP)

# Test files run in parallel (pytest-xdist; a file's tests stay on one worker, so its module
# fixtures are built once), the longest files first (tests/conftest.py: LONGEST_FIRST; without
# --no-loadscope-reorder xdist would reorder them), one worker per core.
PYTEST = $(PY) -m pytest -q -n auto --dist loadfile --no-loadscope-reorder

test: $(TEST_STAMP)
	$(PYTEST)

# `make test-fast`: the edit-test loop, everything but the tests marked slow (CLI runs in
# subprocesses, kills, sweeps); `make test` (CI) runs those too.
.PHONY: test-fast
test-fast: $(TEST_STAMP)
	$(PYTEST) -m "not slow"

# Before anything runs (Hydra would report a bad `seeds` only once the jobs start).
check-replicas:
	@case '$(REPRO_REPLICAS)' in ''|*[!0-9]*) bad=1;; *) [ '$(REPRO_REPLICAS)' -ge 1 ] || bad=1;; esac; \
	if [ -n "$$bad" ]; then echo "error: seeds: REPRO_REPLICAS must be an integer >= 1, got '$(REPRO_REPLICAS)'" >&2; exit 2; fi

reproduce: check-replicas $(STAMP)
	$(RUN) --multirun hydra/launcher=$(REPRO_LAUNCHER) \
	    experiment=case1,case2,case3 approximator=it2,type1 controller=iait2f,baseline \
	    seeds=$(REPRO_REPLICAS) perturbation=replicas hydra.sweep.dir=$(REPRO_DIR) \
	    'hydra.sweep.subdir=$${name}/$${approximator.kind}-$${controller.kind}' $(REPRO_ARGS)
	$(VENV)/bin/it2exp-report $(REPRO_DIR) --out $(REPRO_OUT)
	$(VENV)/bin/it2exp-report theory --paper-cases --out $(REPRO_OUT)/THEORY.md

# `make reproduce-check`: the CI check of IAE/IAU on this machine. Fresh replicas of the 12
# cells (seeds REPRO_CHECK_SEED0.., another 1e-12 draw of x(0) than the committed seeds
# 0..REPRO_REPLICAS-1) into REPRO_CHECK_DIR, checked against reports/replicas.csv and
# reports/claims.json (it2exp/report/guard.py); reports/ is not touched.
REPRO_CHECK_DIR ?= experiments/reproduce-check
REPRO_CHECK_SEED0 ?= 1000
reproduce-check: check-replicas $(STAMP)
	$(RUN) --multirun hydra/launcher=$(REPRO_LAUNCHER) \
	    experiment=case1,case2,case3 approximator=it2,type1 controller=iait2f,baseline \
	    'seeds=['"$$(seq -s, $(REPRO_CHECK_SEED0) $$(($(REPRO_CHECK_SEED0) + $(REPRO_REPLICAS) - 1)))"']' \
	    perturbation=replicas hydra.sweep.dir=$(REPRO_CHECK_DIR) \
	    'hydra.sweep.subdir=$${name}/$${approximator.kind}-$${controller.kind}' $(REPRO_ARGS)
	$(VENV)/bin/it2exp-report guard $(REPRO_CHECK_DIR) --committed $(REPRO_OUT)/replicas.csv \
	    --claims $(REPRO_OUT)/claims.json

bench: $(TEST_STAMP)
	$(PY) benchmarks/run_all.py

sweep: $(STAMP)
	$(RUN) --multirun hydra/launcher=$(SWEEP_LAUNCHER) name=example_sweep n_jobs=1 seeds=$(SWEEP_SEEDS) \
	    approximator=type1,it2 experiment=case1,case2,case3 $(SWEEP_ARGS)

clean:
	rm -rf $(VENV) *.egg-info

# ---- Beyond the paper (Monte Carlo, ablations, calibration); pages under reports/ --------
REPORT := $(VENV)/bin/it2exp-report
# `make montecarlo`: the 12 cells x MC_SEEDS seeds with every source of randomness on
# (conf/experiment/montecarlo.yaml), one fixed directory per cell under MC_DIR (a rerun
# resumes), timed and memory-sampled into MC_DIR/resources.json, then the page.
MC_DIR ?= experiments/montecarlo
MC_OUT ?= reports/montecarlo
MC_SEEDS ?= 200
MC_LAUNCHER ?= basic
MC_ARGS ?=

.PHONY: montecarlo
montecarlo: $(STAMP)
	$(PY) benchmarks/measure.py --log $(MC_DIR)/resources.json --count $(MC_DIR) -- \
	    $(RUN) --multirun hydra/launcher=$(MC_LAUNCHER) \
	    'experiment=[case1,montecarlo],[case2,montecarlo],[case3,montecarlo]' \
	    approximator=it2,type1 controller=iait2f,baseline seeds=$(MC_SEEDS) hydra.sweep.dir=$(MC_DIR) \
	    'hydra.sweep.subdir=$${name}/$${approximator.kind}-$${controller.kind}' $(MC_ARGS)
	$(REPORT) montecarlo $(MC_DIR) --out $(MC_OUT)

# `make comparators`: the extended Table 1 (issue 21): every controller (IAIT2F, the two
# readings of [24], PD, computed torque, Slotine-Li, sliding mode) x approximator where one applies x
# cases 1-3, MC_SEEDS seeds of the Monte Carlo randomness each, into CMP_DIR (a rerun
# resumes); then reports/comparators/. A cell's directory is named by the controller option
# chosen, so the two readings of [24] stay apart.
# The cells also run as REPRO_REPLICAS replicas (x(0) moved by 1e-12, as `make reproduce`)
# into CMP_REPLICAS, which classifies each stable or erratic. Each of the two multiruns (the
# fuzzy controllers, the classical ones) has its own sweep directory below CMP_DIR and
# CMP_REPLICAS: the runner refuses a second sweep of other overrides into one directory.
# $(call CMP_MC,<sweep>) and $(call CMP_REP,<sweep>) name that directory.
CMP_OUT ?= reports/comparators
CMP_DIR ?= experiments/comparators
CMP_REPLICAS ?= experiments/comparators-replicas
CMP_CELL = 'hydra.sweep.subdir=$${name}/$${approximator.kind}-$${hydra:runtime.choices.controller}'
CMP_MC = $(RUN) --multirun hydra/launcher=$(MC_LAUNCHER) \
	    'experiment=[case1,montecarlo],[case2,montecarlo],[case3,montecarlo]' seeds=$(MC_SEEDS) \
	    hydra.sweep.dir=$(CMP_DIR)/$(1) $(CMP_CELL)
CMP_REP = $(RUN) --multirun hydra/launcher=$(MC_LAUNCHER) experiment=case1,case2,case3 \
	    seeds=$(REPRO_REPLICAS) perturbation=replicas hydra.sweep.dir=$(CMP_REPLICAS)/$(1) $(CMP_CELL)

.PHONY: comparators
comparators: check-replicas $(STAMP)
	$(call CMP_MC,fuzzy) approximator=it2,type1 controller=iait2f,baseline,baseline_projected $(MC_ARGS)
	$(call CMP_MC,classical) controller=pd,computed_torque,slotine_li,sliding_mode $(MC_ARGS)
	$(call CMP_REP,fuzzy) approximator=it2,type1 controller=iait2f,baseline,baseline_projected $(MC_ARGS)
	$(call CMP_REP,classical) controller=pd,computed_torque,slotine_li,sliding_mode $(MC_ARGS)
	$(REPORT) comparators $(CMP_DIR) --replicas $(CMP_REPLICAS) --out $(CMP_OUT)

# `make ablations`: every ablation sweep (conf/experiment/ablation_<name>.yaml, one Hydra
# multirun each, into ABL_ROOT/<name>/; reruns resume) and its page reports/ablations/<name>.md,
# then the index reports/ablations/README.md. `make ablation-<name>` does one of them.
ABLATIONS := $(patsubst conf/experiment/ablation_%.yaml,%,$(wildcard conf/experiment/ablation_*.yaml))
ABL_ROOT ?= experiments/ablations
ABL_OUT ?= reports/ablations
# ABL_LAUNCHER=joblib ABL_ARGS='hydra.launcher.n_jobs=2 n_jobs=1' runs two jobs at a time.
ABL_LAUNCHER ?= basic
ABL_ARGS ?=

.PHONY: ablations $(addprefix ablation-,$(ABLATIONS))
ablations: $(addprefix ablation-,$(ABLATIONS))
	$(REPORT) ablation --all --no-figures --root $(ABL_ROOT) --out $(ABL_OUT)

$(addprefix ablation-,$(ABLATIONS)): ablation-%: $(STAMP)
	$(RUN) --multirun hydra/launcher=$(ABL_LAUNCHER) experiment=ablation_$* hydra.sweep.dir=$(ABL_ROOT)/$* $(ABL_ARGS)
	$(REPORT) ablation $* --dir $(ABL_ROOT)/$* --out $(ABL_OUT)

# `make calibration`: the forensic grid of the paper's unstated settings and discrete readings
# for the paper's pair on cases 1-3, each run once to CAL_HORIZON: centre spread x sigma
# convention (x delta on the IT2 side), crossed with the drift sign (errata 3), the
# adaptation sign (2), x_hat(0) (printed, or = x(0)) and, on the type-1 side, the baseline
# reading (9 / 9b); K_C as printed (1) once at the defaults. The metric readings, the window
# (start, end) and shorter horizons come from the traces (record_every=1), no extra run.
# benchmarks/calibration_sweep.py runs the jobs as it2exp-run -m would, composing each
# choice of groups once (Hydra's two compositions per job would cost 5x the simulations);
# it is timed into CAL_DIR/resources.json (the page shows it); a rerun resumes.
CAL_DIR ?= experiments/calibration
CAL_OUT ?= reports/calibration.md
CAL_EXPERIMENTS ?= conf/experiment
CAL_HORIZON ?= 30
CAL_ARGS ?=
CAL_CENTRES := '[-0.3,-0.2,-0.1,0,0.1,0.2,0.3]','[-0.75,-0.5,-0.25,0,0.25,0.5,0.75]','[-1.5,-1,-0.5,0,0.5,1,1.5]','[-2.25,-1.5,-0.75,0,0.75,1.5,2.25]','[-3,-2,-1,0,1,2,3]','[-4.5,-3,-1.5,0,1.5,3,4.5]','[-6,-4,-2,0,2,4,6]','[-9,-6,-3,0,3,6,9]'
CAL_DELTAS ?= 0.25,0.5,1.0
CAL_READINGS := errata.drift_sign=eq64,eq65 errata.adapt_sign=derived,printed 'plant.xhat0=[1,0,0.5,0],[1,1,0.5,0]'
CAL_SWEEP = $(PY) benchmarks/calibration_sweep.py $(CAL_DIR) experiment=case1,case2,case3 sim.horizon=$(CAL_HORIZON)

.PHONY: calibration calibration-sweep
calibration: $(STAMP)
	$(PY) benchmarks/measure.py --log $(CAL_DIR)/resources.json --count $(CAL_DIR) -- $(MAKE) --no-print-directory calibration-sweep
	$(REPORT) calibration $(CAL_DIR) --out $(CAL_OUT) --experiments $(CAL_EXPERIMENTS)

calibration-sweep: $(STAMP)
	$(CAL_SWEEP) approximator=type1 controller=baseline,baseline_projected approximator.centres=$(CAL_CENTRES) \
	    approximator.sigma_is=std,variance $(CAL_READINGS) $(CAL_ARGS)
	$(CAL_SWEEP) approximator=it2 controller=iait2f approximator.centres=$(CAL_CENTRES) \
	    approximator.sigma_is=std,variance approximator.delta=$(CAL_DELTAS) $(CAL_READINGS) $(CAL_ARGS)
	$(CAL_SWEEP) approximator=type1 controller=baseline errata.kc=printed $(CAL_ARGS)
	$(CAL_SWEEP) approximator=it2 controller=iait2f errata.kc=printed $(CAL_ARGS)
