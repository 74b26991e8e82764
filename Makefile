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

.PHONY: system venv build run test test-rust test-python lint fmt bench-speed bench-wrapper bench-learning clean

# The system packages the set-up and the tests need (Debian 12 names), installed only where
# one is missing: python3.11-venv (`python3 -m venv` on a system Python), libgl1 and
# libglib2.0-0 (robosuite imports OpenCV, which loads them), chromium and chromium-driver
# (the report test opens report.html in a real headless browser), libosmesa6 where neither
# EGL nor OSMesa is there (MuJoCo renders the videos of tests/test_video.py offscreen).
LDCONFIG := $(shell command -v ldconfig || echo /sbin/ldconfig)
SYSTEM_CHECKS := $(PYTHON) -c "import ensurepip" 2>/dev/null \
	&& $(LDCONFIG) -p | grep -q 'libGL.so.1 ' && $(LDCONFIG) -p | grep -q 'libglib-2.0.so.0 ' \
	&& command -v chromium >/dev/null && command -v chromedriver >/dev/null \
	&& $(LDCONFIG) -p | grep -qE 'libEGL.so.1 |libOSMesa.so'
system:
	@$(SYSTEM_CHECKS) || { \
		SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
		$$SUDO apt-get update -qq && \
		DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq \
			python3.11-venv libgl1 libglib2.0-0 chromium chromium-driver libosmesa6; }

$(VENV)/.base: constraints.txt pyproject.toml | system
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) maturin numpy pytest ruff gymnasium metaworld mujoco scipy matplotlib tqdm rich \
		tensorboard torch stable-baselines3 rsl-rl-lib rliable pandas ray selenium robosuite h5py \
		imageio imageio-ffmpeg pillow
	touch $@

venv: $(VENV)/.base

build: venv
	VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin develop --release -q

run: build
	$(VENV)/bin/waypoint-rl train

test-rust:
	cargo test --all-targets

test-python: build system
	$(PY) -m pytest -q

test: test-rust test-python

lint: venv
	command -v rustup >/dev/null && rustup component add clippy rustfmt 2>/dev/null || true
	cargo fmt --all -- --check
	cargo clippy --all-targets -- -D warnings
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

fmt: venv
	cargo fmt --all
	$(VENV)/bin/ruff format .

# The results are written beside their committed files and moved over them at the end, so the
# tree the benchmark records as its provenance is the clean one it ran from.
bench-speed: build
	mkdir -p benchmarks/results
	$(PY) benchmarks/agent_speed.py --sizes 30,300,1000,10000 --threads 1,2 \
		--json benchmarks/results/agent_speed.json.new | tee benchmarks/results/agent_speed.txt.new
	mv benchmarks/results/agent_speed.json.new benchmarks/results/agent_speed.json
	mv benchmarks/results/agent_speed.txt.new benchmarks/results/agent_speed.txt

bench-wrapper: build
	mkdir -p benchmarks/results
	$(PY) -W ignore benchmarks/wrapper_overhead.py \
		--json benchmarks/results/wrapper_overhead.json.new \
		| tee benchmarks/results/wrapper_overhead.txt.new
	mv benchmarks/results/wrapper_overhead.json.new benchmarks/results/wrapper_overhead.json
	mv benchmarks/results/wrapper_overhead.txt.new benchmarks/results/wrapper_overhead.txt

bench-learning: build
	mkdir -p benchmarks/results
	$(PY) -W ignore benchmarks/learning.py --variants preset,paper --seeds 0,1,2 --episodes 200 \
		--workers 2 --out benchmarks/results/learning

clean:
	rm -rf $(VENV) target
