# Two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
OUT    ?= out

.PHONY: demo offline-demo test lint unit integration bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	$(BIN)/swarm warmup  # the compiled kernels into the disk cache: a first start ticks at once
	touch $(STAMP)

# 10 simulated PX4s, one companion process each, over MAVLink and Zenoh; report in out/demo.
demo: $(STAMP)
	$(BIN)/swarm fleet --config config/fleet_demo.yaml --out $(OUT)/demo

# The control law alone in the offline swarm simulator (seconds).
offline-demo: $(STAMP)
	$(BIN)/swarm formation --config config/formation_demo.yaml --out $(OUT)/offline-demo

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

unit: $(STAMP)
	$(BIN)/pytest tests/unit -q

integration: $(STAMP)
	$(BIN)/pytest tests/integration -q

test: lint
	$(BIN)/pytest -q

bench: $(STAMP)
	$(BIN)/python -m swarm_tools.bench.law_speed
	$(BIN)/python -m swarm_tools.bench.sim_capacity
	$(BIN)/python -m swarm_tools.bench.companion_cpu
	$(BIN)/python -m swarm_tools.bench.latency --out $(OUT)/bench
	$(BIN)/python -m swarm_tools.bench.start_time --json $(OUT)/bench/start_time.json
	$(BIN)/python -m swarm_tools.bench.fleet_scale --out $(OUT)/bench/fleet_scale
	$(BIN)/python -m swarm_tools.bench.formation_quality --out $(OUT)/bench
	$(BIN)/python -m swarm_tools.bench.flood --out $(OUT)/bench

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .mypy_cache .ruff_cache
