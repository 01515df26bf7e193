# arcflight: `make sitl` flies the default experiment, `make test` runs the tests.
# Both create .venv and install the project into it when it is missing.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
TEST_JOBS ?= 2
SCENARIO ?= circle
VEHICLE  ?= hquad
SEED     ?= 1
DURATION ?=
OUT      ?=
GUI      ?= 0
RADIO_LOSS ?=
FAULT    ?=

.PHONY: sitl test fuzz bench experiments rig-experiments venv clean deploy hil

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

venv: $(STAMP)

sitl: $(STAMP)
	$(PY) -m ground sitl --vehicle $(if $(filter rig-%,$(SCENARIO)),quad,$(VEHICLE)) --scenario $(SCENARIO) --seed $(SEED) \
	  $(if $(DURATION),--duration $(DURATION)) $(if $(OUT),--out $(OUT)) \
	  $(if $(filter 1,$(GUI)),--gui) $(if $(RADIO_LOSS),--radio-loss $(RADIO_LOSS)) \
	  $(foreach f,$(FAULT),--fault $(f))

test: $(STAMP)
	@# the vector-thrust allocation's compiled kernels into numba's cache (once per source change of
	@# firmware/allocation: ~40 s of CPU cold), compiled beside the first test files -- the files that
	@# call them (tests/test_vt_*) come last in the collection order, minutes later -- so that no test
	@# waits on it inside its timeout; a failed compilation fails the target.
	@# Two workers, a test file each (its module fixtures and order kept): on 2 cores the suite is
	@# mostly waiting (processes starting, lockstep hand-offs), and one worker used about one core;
	@# then the wall-clock tests alone (tests/conftest.py REALTIME_FILES)
	@# The H-quad allocation's kernels first (~10-20 s cold, ~1 s cached): every H-quad firmware the tests
	@# start builds its Allocator, which compiles them when the cache is cold (a heartbeat awaited 20 s)
	@$(PY) -m firmware.allocation --vehicle params/vehicles/hquad.yaml < /dev/null > /dev/null \
	  || { echo "make test: the H-quad allocation's kernels did not compile" >&2; exit 1; }
	@$(PY) -m firmware.allocation --vehicle params/vehicles/vt3.yaml --describe > /dev/null & compile=$$!; \
	  $(PY) -m pytest -q -n $(TEST_JOBS) --dist loadfile -m "not realtime"; status=$$?; \
	  wait $$compile || { echo "make test: the vector-thrust allocation's kernels did not compile" >&2; exit 1; }; \
	  exit $$status
	$(PY) -m pytest -q -m realtime

# every parser of outside bytes fuzzed: FUZZ_N inputs each (default 10^5), seeded by FUZZ_SEED (docs/fuzzing.md)
FUZZ_N    ?= 100000
FUZZ_SEED ?= 0
fuzz: $(STAMP)
	$(PY) -m tests.fuzz -n $(FUZZ_N) --seed $(FUZZ_SEED) $(FUZZ_TARGETS)

bench: $(STAMP)
	$(PY) -m tools.bench

# the full-length chapter-4 and chapter-5 experiments, each with its summary (run folders under runs/)
experiments: $(STAMP)
	@for s in circle tunnel pickup drill-guided contact-force drill screw drill-vision; do \
	  echo "== $$s"; $(PY) -m ground sitl --scenario $$s --seed $(SEED) || exit 1; done
	@echo "== chapter 5 by hand: a hole on mark_2 through the endpoint, in real time (needs a machine that keeps up)"
	$(PY) -m pytest -q tests/experiments/chapter5_by_hand.py
	@echo "== vt3 by MAVSDK and a GCS, the ground killed in flight, a kill: in real time (needs a machine that keeps up)"
	$(PY) -m pytest -q tests/experiments/vt3_operators_by_hand.py
	@echo "== vt3 and vt6 spirals (seed 2.5)"
	$(PY) -m ground sitl --vehicle vt3 --scenario spiral --seed $(SEED)
	$(PY) -m ground sitl --vehicle vt6 --scenario spiral --seed $(SEED)
	@echo "== drill-vision, one flight with its figures checked, one with the vision process killed in the approach; HIL bench (serial adapters) and direct (SITL's own ptys)"
	$(PY) -m pytest -q tests/experiments/drill_vision_one_flight.py tests/experiments/drill_vision_vision_killed.py \
	  tests/experiments/hil_bench.py tests/experiments/hil_direct.py
	@echo "== chapter 5's screw and contact force in the stack; kill -9 of the firmware in the real-time stack"
	$(PY) -m pytest -q tests/experiments/chapter5_screw_and_force.py tests/experiments/firmware_kill9_realtime.py
	@echo "== the fault-injection matrix (docs/faults.md): runs/faults/results.md"
	$(PY) -m ground.fault_matrix --seed $(SEED) --out runs/faults

# the firmware onto a companion computer over SSH (docs/deploy.md); HOST=user@host is required
TARGET_DIR ?= /opt/arcflight
deploy: $(STAMP)
	@test -n "$(HOST)" || { echo "usage: make deploy HOST=user@host [PORT=] [SSH_KEY=] [TARGET_DIR=] [VEHICLE=]"; exit 2; }
	$(PY) -m tools.deploy $(HOST) --target-dir $(TARGET_DIR) --vehicle $(VEHICLE) \
	  $(if $(PORT),--port $(PORT)) $(if $(SSH_KEY),--ssh-key $(SSH_KEY)) $(DEPLOY_ARGS)

# the firmware on the monotonic clock in real time against SITL in real-time mode (tools/hil.py)
hil: $(STAMP)
	$(PY) -m tools.hil $(if $(DURATION),--duration $(DURATION))

# seed 3.4's robot-arm rig experiments at full length: in one process (tools/rig_experiments.py, with
# (A) beside (B); run folders under runs/rig/), then each through the launcher as separate programs
# (the quad's firmware on the radio, python -m ground.rig; make sitl SCENARIO=rig-...)
RIG_SCENARIOS := rig-damping rig-compensation rig-teleop rig-motor-failure rig-hover rig-step
rig-experiments: $(STAMP)
	$(PY) -m tools.rig_experiments --seed $(SEED) $(if $(OUT),--out $(OUT))
	@for s in $(RIG_SCENARIOS); do \
	  echo "== $$s (launcher)"; $(PY) -m ground sitl --vehicle quad --scenario $$s --seed $(SEED) || exit 1; done

clean:
	rm -rf $(VENV) runs .pytest_cache
