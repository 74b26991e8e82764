# One-command set-up on a fresh machine (Rust, Python 3.11 and pip are all it needs):
#   make run    build everything into .venv and run the main job on its embedded default
#   make test   build everything into .venv and run every test (Rust and Python)
# Versions are pinned by constraints.txt.

PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip install --disable-pip-version-check -q -c constraints.txt
# The engine trains members in parallel with rayon; cap it like the rest of the machine.
export RAYON_NUM_THREADS ?= 2

.PHONY: venv build run test test-rust test-python lint fmt bench-speed bench-wrapper bench-learning clean

$(VENV)/.base: constraints.txt pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) maturin numpy pytest ruff gymnasium metaworld mujoco scipy matplotlib tqdm rich \
		tensorboard torch stable-baselines3 rsl-rl-lib rliable pandas ray selenium robosuite h5py
	touch $@

# The report test opens report.html in a real headless Chromium (Debian's packages).
$(VENV)/.browser:
	command -v chromium >/dev/null && command -v chromedriver >/dev/null || { \
		SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
		$$SUDO apt-get update -qq && \
		DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq chromium chromium-driver; }
	mkdir -p $(VENV) && touch $@

venv: $(VENV)/.base

build: venv
	VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin develop --release -q

run: build
	$(VENV)/bin/waypoint-rl train

test-rust:
	cargo test --all-targets

test-python: build $(VENV)/.browser
	$(PY) -m pytest -q

test: test-rust test-python

lint: venv
	cargo fmt --all -- --check
	cargo clippy --all-targets -- -D warnings
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

fmt: venv
	cargo fmt --all
	$(VENV)/bin/ruff format .

bench-speed: build
	mkdir -p benchmarks/results
	$(PY) benchmarks/agent_speed.py --sizes 30,300,1000 --json benchmarks/results/agent_speed.json \
		| tee benchmarks/results/agent_speed.txt

bench-wrapper: build
	mkdir -p benchmarks/results
	$(PY) -W ignore benchmarks/wrapper_overhead.py --json benchmarks/results/wrapper_overhead.json \
		| tee benchmarks/results/wrapper_overhead.txt

bench-learning: build
	mkdir -p benchmarks/results
	$(PY) -W ignore benchmarks/learning.py --variants preset,paper --seeds 0,1,2 --episodes 200 \
		--workers 2 --out benchmarks/results/learning

clean:
	rm -rf $(VENV) target
