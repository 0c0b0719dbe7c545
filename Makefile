# robovac: `make demo` runs a whole mission in the default world; `make test` runs the
# suite. Both create the venv on first use; nothing else needs installing by hand.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
PACKAGES := src/robovac_sim src/robovac_localization src/robovac_mapping src/robovac_planning src/robovac_bringup
OUT    ?= out/demo
SEED   ?= 0
WORLD  ?= src/robovac_bringup/robovac_bringup/worlds/living_room.yaml
# Tests get their own ROS domain unless one is given, so parallel runs never cross.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: venv demo test test-fast colcon clean

$(VENV)/.installed: requirements.txt requirements-ros.txt requirements-dev.txt $(foreach p,$(PACKAGES),$(p)/setup.py)
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt -r requirements-ros.txt -r requirements-dev.txt
	$(PY) -m pip install --quiet --no-deps $(foreach p,$(PACKAGES),-e $(p))
	touch $@

venv: $(VENV)/.installed

demo: venv
	rm -rf $(OUT)
	$(VENV)/bin/robovac-bringup --world $(WORLD) --seed $(SEED) --out $(OUT) --clock lockstep --max-sim-time 900
	@echo "results in $(OUT): metrics.json, ground_truth.csv, bag/, logs/"

test: venv
	$(PY) -m pytest tests

test-fast: venv
	$(PY) -m pytest tests -m "not system"

clean:
	rm -rf $(VENV) out build install log

# Localization benchmark: every estimator replayed on recorded lockstep runs (3 worlds x
# 3 seeds x straight/turns/loop, ~25-30 min on 2 cores); ARGS=--quick for one short world.
.PHONY: bench-localization
bench-localization: venv
	$(PY) benchmarks/localization.py $(ARGS)

# Mapping benchmark: raw eq 3.47 vs the improved sonar model, replayed on UKF poses from
# lawn-mower runs (4 worlds x 3 seeds, ~11 min on 2 cores), plus the per-reading update
# cost at 2 and 5 cm cells in a 20 and a 200 m^2 room; ARGS=--quick for one short world.
.PHONY: bench-mapping
bench-mapping: venv
	$(PY) benchmarks/mapping.py $(ARGS)

# Motion benchmark: go-to-goal runs of the whole stack (planner, controller, UKF, live
# map; lockstep, process per node) over 35 start/goal pairs in five worlds, judged
# against ground truth; ARGS=--quick for three goals in one world.
.PHONY: bench-motion
bench-motion: venv
	$(PY) benchmarks/motion.py $(ARGS)

# Cost benchmark: the controller's cycle, the planner's no_path answer and the
# evaluator's sweep, each next to a baseline measured in the same run (~1 min).
.PHONY: bench-costs
bench-costs: venv
	$(PY) benchmarks/cycle_costs.py $(ARGS)
