# PHARL artifact: the front door. `make paper` and `make test` are the only commands anyone needs;
# every target builds the environment from environment.lock first.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
POSE_VENV := .venv-pose
PROFILE ?= cpu
DATASETS ?= simfall
NOTEBOOKS := $(sort $(wildcard notebooks/[0-9][0-9]_*.ipynb))
export MUJOCO_GL := egl

.PHONY: help env pose-env test unit nbval smoke paper runs identical studies levers learning tuning lab sync lock pose-lock clean

help:  ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-9s %s\n", $$1, $$2}'
	@echo "  variables: PROFILE=smoke|cpu|paper (default cpu), DATASETS=simfall,le2i,urfd,caucafall,gmdcsa24"
	@echo "             dataset roots: PHARL_DATA_LE2I=... PHARL_DATA_URFD=... PHARL_DATA_CAUCAFALL=... PHARL_DATA_GMDCSA24=..."
	@echo "             make studies: STUDY=name (or several, or all) ARGS=\"--flag ...\" (docs/studies.md)"
	@echo "  notebooks: edit notebooks/NN_name.py (jupytext py:percent, paired with NN_name.ipynb), then make sync"

$(VENV)/.stamp: environment.lock
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --disable-pip-version-check -r environment.lock
	@# make pharl_lib importable from any working directory (notebook kernels run in notebooks/)
	$(PY) -c "import site, sys; open(site.getsitepackages()[0] + '/pharl.pth', 'w').write(sys.argv[1] + '\n')" "$(CURDIR)"
	touch $@

env: $(VENV)/.stamp  ## create .venv from environment.lock

# BlazePose (mediapipe) has its own environment: its opencv-contrib-python would overwrite the cv2 files of
# the main environment's opencv-python-headless. The pose stage runs it as a subprocess and calls this
# target on first use.
$(POSE_VENV)/.stamp: envs/pose.lock
	$(PYTHON) -m venv $(POSE_VENV)
	$(POSE_VENV)/bin/pip install --quiet --disable-pip-version-check -r envs/pose.lock
	touch $@

pose-env: $(POSE_VENV)/.stamp  ## create .venv-pose (BlazePose) from envs/pose.lock

test: unit nbval  ## unit tests, then every notebook under nbval in the smoke profile

unit: env
	$(PY) -m pytest tests

nbval: env
	PHARL_PROFILE=smoke PHARL_FIGURES=$(CURDIR)/artifacts/smoke-figures \
	  $(PY) -m pytest --nbval-lax --nbval-current-env --nbval-cell-timeout=1200 notebooks

smoke: env  ## run every notebook in the smoke profile (copies under artifacts/, notebooks/ untouched)
	@mkdir -p artifacts/smoke-notebooks
	@for nb in $(NOTEBOOKS); do \
	  echo "== $$nb (smoke)"; \
	  PHARL_PROFILE=smoke PHARL_FIGURES=$(CURDIR)/artifacts/smoke-figures \
	    $(PY) -m papermill --no-progress-bar $$nb artifacts/smoke-notebooks/$$(basename $$nb) -p datasets $(DATASETS) || exit 1; \
	done

# every training run the notebooks read, in two single-thread processes side by side (one per core); the
# notebooks then find them cached. Seed-major, so the first seeds of every method finish first.
RUN_METHODS ?= pharl,pharl-paper,vanilla,supervised,pharl-gt,random,vanilla-var,hnm,bt,simsiam,cd,mgc,pharl-binary,pharl-window,pharl-continuation,pharl-trajectory
RUN_SEEDS ?= 0,1,2
# Table 2's second schedule: each tuned method at its chosen cell of the tuning grid
# (figures/04_tuning_chosen.csv), for RUN_BEST_SEEDS (notebooks 04 and 07's best_seeds); the methods without a
# chosen cell, or whose cell is the shared schedule, and every method in a profile the grid did not run on,
# are skipped. Empty: none. One seed keeps make paper within its 90 minutes on two cores (docs/timings.md);
# RUN_BEST_SEEDS=0,1,2 with notebooks 04 and 07's best_seeds gives the at-best rows three (about 20 minutes more).
RUN_BEST_SEEDS ?= 0
RUN_PARTS ?= 2
# seconds per notebook cell in make paper (a cell that trains a missing run can be long)
CELL_TIMEOUT ?= 7200

runs: env  ## train and evaluate every method the notebooks compare (RUN_PARTS processes, one thread each)
	@mkdir -p artifacts/logs
	@echo "== data stages ($(PROFILE)): SimFall, motion, labels, clips, evaluation world ($$(date +%T))"
	PHARL_PROFILE=$(PROFILE) $(PY) -m pharl_lib data --profile $(PROFILE) --datasets $(DATASETS)
	@echo "== training runs ($(PROFILE)): $(RUN_METHODS) x seeds $(RUN_SEEDS), at their chosen cells x seeds $(RUN_BEST_SEEDS); progress in artifacts/logs/runs_*.log ($$(date +%T))"
	@pids=""; for k in $$(seq 0 $$(($(RUN_PARTS) - 1))); do \
	  { PHARL_PROFILE=$(PROFILE) $(PY) -m pharl_lib train --profile $(PROFILE) --datasets $(DATASETS) \
	      --method $(RUN_METHODS) --seed $(RUN_SEEDS) --part $$k/$(RUN_PARTS) --threads 1 && \
	    if [ -n "$(RUN_BEST_SEEDS)" ]; then PHARL_PROFILE=$(PROFILE) $(PY) -m pharl_lib train --profile $(PROFILE) \
	      --datasets $(DATASETS) --method $(RUN_METHODS) --seed $(RUN_BEST_SEEDS) --schedule best \
	      --part $$k/$(RUN_PARTS) --threads 1; fi; } > artifacts/logs/runs_$$k.log 2>&1 & pids="$$pids $$!"; \
	done; fail=0; for p in $$pids; do wait $$p || fail=1; done; \
	cat artifacts/logs/runs_*.log | tr '\r' '\n' | grep -E "world rho|error" ; exit $$fail

paper: sync runs  ## rebuild every table and figure: training runs first (make runs), then notebooks in order, in place, in PROFILE
	@for nb in $(NOTEBOOKS); do \
	  echo "== $$nb ($(PROFILE), $$(date +%T))"; \
	  PHARL_PROFILE=$(PROFILE) $(PY) -m papermill --log-output --execution-timeout $(CELL_TIMEOUT) \
	    $$nb $$nb -p profile $(PROFILE) -p datasets $(DATASETS) || exit 1; \
	done
	$(PY) tools/sync_notebooks.py
	$(PY) tools/render_results.py
	@if [ "$(PROFILE)" = cpu ]; then $(PY) tools/ship_checkpoint.py --profile cpu; fi
	@echo "== make paper done ($$(date +%T))"

# MODE=bytes (default): the same machine gives every table byte for byte. MODE=numeric: another machine's
# CPU kernels round the training runs differently; each cell within its column's tolerance in
# tools/table_tolerances.csv, the largest differences printed (exit 1 beyond, 2 for tables of other shapes).
MODE ?= bytes
identical: env  ## re-run every notebook into a scratch folder and compare its CSV tables with figures/ (MODE=bytes|numeric)
	@case "$(MODE)" in bytes|numeric) ;; *) echo "make identical: MODE must be bytes or numeric, got '$(MODE)'" >&2; exit 2;; esac
	@rm -rf artifacts/identical && mkdir -p artifacts/identical/notebooks artifacts/identical/figures
	@for nb in $(NOTEBOOKS); do \
	  echo "== $$nb ($(PROFILE), second run)"; \
	  PHARL_PROFILE=$(PROFILE) PHARL_FIGURES=$(CURDIR)/artifacts/identical/figures $(PY) -m papermill --no-progress-bar \
	    $$nb artifacts/identical/notebooks/$$(basename $$nb) -p profile $(PROFILE) -p datasets $(DATASETS) || exit 1; \
	done
	$(PY) tools/compare_tables.py $(if $(filter numeric,$(MODE)),--numeric) figures artifacts/identical/figures

# The tests marked `numerics` (float results that depend on the CPU's kernels) once more, on this machine run
# as the next CPU down: an AVX-512 one as an AVX2 one (oneDNN and ATen's vector code; MKL runs AVX2 on AMD
# already), any other as an SSE4.1 one (MKL on its compatible path too). So a bit-for-bit assertion that
# holds on one kernel path only fails here first (.ci/run, after make test).
NUMERICS_ENV ?= $(if $(shell grep -qsw avx512f /proc/cpuinfo && echo y),ONEDNN_MAX_CPU_ISA=AVX2 ATEN_CPU_CAPABILITY=avx2,ONEDNN_MAX_CPU_ISA=SSE41 MKL_CBWR=COMPATIBLE ATEN_CPU_CAPABILITY=default)
.PHONY: numerics
numerics: env  ## the numerics-marked unit tests again under other CPU kernels (NUMERICS_ENV)
	env $(NUMERICS_ENV) $(PY) -m pytest -m numerics tests

# the studies chose settings or write what no notebook writes (docs/studies.md); make paper runs none of them.
# Without STUDY this lists them; STUDY=name runs python -m pharl_lib.studies.name $(ARGS), several names or
# STUDY=all run in turn (all: hours), stopping at the first that fails.
STUDY ?=
ARGS ?=
studies: env  ## list the studies; STUDY=name [ARGS="..."] runs one, STUDY=all each in turn
	@if [ -z "$(STUDY)" ]; then $(PY) -m pharl_lib.studies; exit 0; fi; \
	known=" $$($(PY) -m pharl_lib.studies --names | tr '\n' ' ')"; \
	names="$(STUDY)"; if [ "$$names" = all ]; then names="$$known"; fi; \
	for s in $$names; do case "$$known" in *" $$s "*) ;; \
	  *) echo "make studies: no study '$$s' (make studies lists them)" >&2; exit 2;; esac; done; \
	for s in $$names; do \
	  echo "== python -m pharl_lib.studies.$$s $(ARGS) ($$(date +%T))"; \
	  $(PY) -m pharl_lib.studies.$$s $(ARGS) || exit 1; \
	done

levers: env  ## re-run the lever study that set the cpu profile (figures/03_lever_study.*; about ten training runs)
	$(PY) -m pharl_lib.studies.levers

learning: env  ## re-run the learning study that set the cpu profile's schedule (figures/03_learning_study.*; 105 rows)
	$(PY) -m pharl_lib.studies.learning

tuning: env  ## the tuning grid: every Table 2 method at lr x epochs x 2 seeds on the selection world (figures/04_tuning_*; 92 runs, RUN_PARTS processes)
	@mkdir -p artifacts/logs
	@pids=""; for k in $$(seq 0 $$(($(RUN_PARTS) - 1))); do \
	  $(PY) -m pharl_lib.studies.tuning --part $$k/$(RUN_PARTS) --threads 1 > artifacts/logs/tuning_$$k.log 2>&1 & pids="$$pids $$!"; \
	done; for p in $$pids; do wait $$p; done
	$(PY) -m pharl_lib.studies.tuning --collect

lab: env  ## open JupyterLab on the notebooks (jupytext saves each .ipynb and its .py pair together)
	$(VENV)/bin/jupyter lab notebooks

sync: env  ## sync each notebooks/NN_name.py with its .ipynb (jupytext; the newer file updates the other)
	$(PY) tools/sync_notebooks.py

lock:  ## re-pin environment.lock from the current .venv (torch without its +cpu tag)
	{ head -n 2 environment.lock; $(VENV)/bin/pip freeze --exclude-editable | sed 's/^torch==\(.*\)+cpu$$/torch==\1/'; } > environment.lock.new
	mv environment.lock.new environment.lock

pose-lock:  ## re-pin envs/pose.lock from the current .venv-pose
	{ head -n 3 envs/pose.lock; $(POSE_VENV)/bin/pip freeze --exclude-editable; } > envs/pose.lock.new
	mv envs/pose.lock.new envs/pose.lock

clean:  ## remove generated artifacts (keeps .venv, notebooks and figures)
	rm -rf artifacts
