# Two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
WARM   := $(VENV)/.warm-stamp
OUT    ?= out

.PHONY: demo offline-demo test lint unit integration bench clean browser

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

# The compiled kernels into the disk cache, so a first start ticks at once; again whenever the
# kernels' sources change (a cache is keyed by them: else every companion compiles at start).
$(WARM): $(STAMP) $(wildcard companion/law/*.py)
	$(BIN)/swarm warmup
	touch $(WARM)

# 10 simulated PX4s, one companion process each, over MAVLink and Zenoh; report in out/demo.
demo: $(WARM)
	$(BIN)/swarm fleet --config config/fleet_demo.yaml --out $(OUT)/demo

# The control law alone in the offline swarm simulator (seconds).
offline-demo: $(WARM)
	$(BIN)/swarm formation --config config/formation_demo.yaml --out $(OUT)/offline-demo

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

unit: $(WARM)
	$(BIN)/pytest tests/unit -q

integration: $(WARM)
	$(BIN)/pytest tests/integration -q

test: lint $(WARM)
	$(BIN)/pytest -q --durations=30

bench: $(WARM)
	$(BIN)/python -m swarm_tools.bench.law_speed
	$(BIN)/python -m swarm_tools.bench.sim_capacity --sizes 50,100,200,244 --workers 1,2
	$(BIN)/python -m swarm_tools.bench.sim_step_cpu --kernel
	$(BIN)/python -m swarm_tools.bench.companion_cpu
	$(BIN)/python -m swarm_tools.bench.latency --out $(OUT)/bench --position-hz 50 20
	$(BIN)/python -m swarm_tools.bench.zenoh_threads --pattern spread burst --json $(OUT)/bench/zenoh_threads.json
	$(BIN)/python -m swarm_tools.bench.zenoh_fanout --sizes 10 20 40 --json $(OUT)/bench/zenoh_fanout.json
	$(BIN)/python -m swarm_tools.bench.fleet_scale --sizes 10 25 50 100 244 --packed 0 50 --out $(OUT)/bench/fleet_scale
	$(BIN)/python -m swarm_tools.bench.start_time --json $(OUT)/bench/start_time.json
	$(BIN)/python -m swarm_tools.bench.formation_quality --out $(OUT)/bench
	$(BIN)/python -m swarm_tools.bench.leader --out $(OUT)/bench
	$(BIN)/python -m swarm_tools.bench.flood --out $(OUT)/bench
	$(BIN)/python -m swarm_tools.bench.obstacles --out $(OUT)/bench
	$(BIN)/python -m swarm_tools.bench.obstacles --variant sensed --out $(OUT)/bench
	$(BIN)/python -m swarm_tools.bench.partial_hearing --out $(OUT)/bench
	$(BIN)/python -m swarm_tools.bench.netbed --out $(OUT)/bench/netbed  # root: namespaces
	$(BIN)/python -m swarm_tools.bench.relay_cpu --out $(OUT)/bench/relay_cpu  # root: namespaces
	$(BIN)/python -m swarm_tools.bench.router_split --out $(OUT)/bench/router_split  # root: namespaces
	$(BIN)/python -m swarm_tools.bench.zenoh_heal --out $(OUT)/bench  # root: namespaces
	$(BIN)/python -m swarm_tools.bench.realism_flights --out $(OUT)/bench/realism
	$(BIN)/python -m swarm_tools.bench.fuzz_live --out $(OUT)/bench
	$(BIN)/python -m pip install --quiet -e '.[fuzz]'
	$(BIN)/python -m swarm_tools.bench.fuzz_coverage --out $(OUT)/bench
	$(BIN)/python -m swarm_tools.bench.memory sim
	$(BIN)/python -m swarm_tools.bench.memory companion
	$(BIN)/python -m swarm_tools.bench.soak --minutes 30 --out $(OUT)/bench
	$(BIN)/python -m swarm_tools.bench.soak --bed --minutes 30 --out $(OUT)/bench/soak_bed  # root: namespaces

# Headless Chromium for the web monitor's browser test (Debian's package; skipped without it).
browser:
	@command -v chromium >/dev/null || command -v chromium-browser >/dev/null || \
	  { [ "$$(id -u)" = 0 ] && apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
	    apt-get install -y -qq --no-install-recommends chromium; } || \
	  echo "make browser: cannot install chromium (not root?): the browser test will skip"

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .mypy_cache .ruff_cache
