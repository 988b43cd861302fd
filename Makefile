# snowkey: the two commands a newcomer runs are `make demo` and `make test`.
# Each does its own set-up first (Debian packages, a Python venv in .venv, ONNX Runtime).
# Everything (demo, tests, clippy, benches) builds in ONE cargo profile, release, into
# target/release: dependencies and HDF5 2.2.0's C sources are compiled once (docs/building.md).

SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
APT_PACKAGES := libhdf5-dev pkg-config time
# ONNX Runtime comes from PyPI's wheel; snowkey loads it dynamically (ort load-dynamic).
ORT_LIB = $(shell ls $(VENV)/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so.* 2>/dev/null | head -n 1)
export ORT_DYLIB_PATH ?= $(ORT_LIB)
export SNOWKEY_PYTHON := $(abspath $(PY))
# cmake >= 3.26 for the HDF5 2.2.0 source build (the default `static` feature) comes from the venv.
export PATH := $(abspath $(VENV))/bin:$(PATH)
DEMO_OUT ?= demo-out
# The shared fixtures (data written by other tools) sit next to the repository.
SNOWKEY_FIXTURES ?= $(firstword $(foreach d,$(CURDIR)/../shared/fixtures $(CURDIR)/../../shared/fixtures /work/shared/fixtures,$(if $(wildcard $(d)/README.md),$(abspath $(d)))))
export SNOWKEY_FIXTURES

.PHONY: setup apt venv build demo test test-slow test-nodefault test-cluster test-rust test-python test-python-pkg python lint bench bench-smoke fuzz clean models

setup: apt venv

apt:
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "== installing Debian packages:$$missing (apt, ~1 min)"; \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; else SUDO=sudo; fi; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

venv: $(VENV)/.done

# --no-compile: Python byte-compiles a module when it is first imported instead of pip
# compiling all ~5 000 files of scipy, scikit-image, onnx, ... up front (11 s -> 4.5 s).
$(VENV)/.done: py/requirements.txt
	@echo "== creating the Python venv in $(VENV): h5py, onnxruntime, cmake, ... (pip, ~1-2 min)"
	python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q --no-compile -r py/requirements.txt
	touch $@

build: setup
	@[ -x target/release/snowkey ] || echo "== first build of snowkey (release): ~300 crates and HDF5 2.2.0 from source (2.5 min on a fast idle 2-core machine, 6-8 min on a slow one, HDF5's cmake build about half of it; longer on a loaded machine)"
	cargo build --release --bin snowkey

demo: build
	ORT_DYLIB_PATH="$(ORT_LIB)" scripts/demo.sh $(DEMO_OUT)

# --release: clippy's build scripts (HDF5's cmake build) are the release build's.
lint: setup
	cargo fmt --check
	cargo clippy --release --all-targets -- -D warnings

# Test and bench models written by py/make_tiny_dpt.py (models/*.onnx are git-ignored).
models: models/tiny_dpt.onnx

models/tiny_dpt.onnx: py/make_tiny_dpt.py | venv
	$(PY) py/make_tiny_dpt.py --out $@ --ref

models/vit_dpt_like.onnx: py/make_tiny_dpt.py | venv
	$(PY) py/make_tiny_dpt.py --kind vit --out $@

# The same graph with one transformer block instead of 12, for bench-smoke.
models/vit_dpt_smoke.onnx: py/make_tiny_dpt.py | venv
	$(PY) py/make_tiny_dpt.py --kind vit --blocks 1 --out $@

test-rust: setup models
	ORT_DYLIB_PATH="$(ORT_LIB)" cargo test --release

test-python: build models
	ORT_DYLIB_PATH="$(ORT_LIB)" SNOWKEY_BIN=$(abspath target/release/snowkey) $(PY) -m pytest -q py/tests

test: lint test-rust test-python test-python-pkg

# Slow cases kept out of `make test` (#[ignore]): SIGKILL at random moments of generate,
# then --resume, in both layouts; kill -9 during scene preparation and shards racing on one
# cache (minutes). Not the plot regenerators of simulate_plot.rs.
SLOW_TESTS := pipeline_generate pipeline_dsec_layout cluster_kill
test-slow: build models
	ORT_DYLIB_PATH="$(ORT_LIB)" cargo test --release --test it -- --ignored $(addsuffix ::,$(SLOW_TESTS))

# The `--no-default-features` build (Debian's libhdf5 1.10.8 instead of HDF5 2.2 from source;
# docs/building.md) in its own target dir, and the HDF5 tests on it (finding 11's SIGFPE guard
# included). A second build: not part of `make test`.
test-nodefault: apt
	cargo test --release -p snowkey --no-default-features --target-dir target/nodefault \
	  --test it -- dsec_errors:: dsec_io:: dsec_inspect:: dsec_ms_to_idx::

# A one-node SLURM cluster on this machine runs scripts/slurm_generate.sbatch (the job
# script of docs/cluster.md) as a job array; merged shards == a single run (docs/cluster.md).
test-cluster: build
	scripts/test_cluster.sh

# The Python package (docs/python.md): an abi3 wheel built by maturin from python/ (the
# release profile, reusing the library `cargo build --release` compiled), installed into .venv.
WHEEL_DIR := target/wheels
python: setup
	$(VENV)/bin/maturin build --release --out $(WHEEL_DIR)
	$(PIP) install -q --force-reinstall --no-deps $$(ls -t $(WHEEL_DIR)/snowkey-*.whl | head -n 1)

test-python-pkg: python build
	SNOWKEY_BIN=$(abspath target/release/snowkey) $(PY) -m pytest -q python/tests

# Reports (HTML with plots, JSON estimates) land in target/criterion.
# The benches are the snowkey-benches crate (benches/Cargo.toml); `build` brings the CLI binary
# the file-to-file benches run.
bench: build models/vit_dpt_like.onnx
	ORT_DYLIB_PATH="$(ORT_LIB)" cargo bench --bench '*'

# Every bench once, briefly, through criterion's analysis, plots and reports (CI runs it;
# `cargo bench -- --test` would skip the reports), with every bench's inputs scaled down
# (SNOWKEY_BENCH_SCALE, benches/common/report.rs) and the reports in their own folder
# (CRITERION_HOME), so that a smoke run never becomes the baseline `make bench` compares to.
# 1000 bootstrap resamples instead of 100 000: the same analysis and plots (the plots' KDEs
# of 100 000 resamples took ~4 s of every bench's ~5 s).
bench-smoke: build models/vit_dpt_smoke.onnx
	ORT_DYLIB_PATH="$(ORT_LIB)" SNOWKEY_BENCH_SCALE=0.05 CRITERION_HOME=$(abspath target/criterion-smoke) \
	  cargo bench --bench '*' -- --warm-up-time 0.05 --measurement-time 0.1 --sample-size 10 \
	  --nresamples 1000

clean:
	cargo clean
	rm -rf $(VENV) $(DEMO_OUT)

# DSEC I/O: peak RSS of a 1e8-event file read in 50 ms windows (several minutes), and the
# criterion reads/writes next to the Python slicer on the same file (docs/performance.md).
.PHONY: rss bench-dsec
rss: setup
	scripts/dsec_rss.sh

bench-dsec: setup
	cargo bench --bench dsec_io -- --warm-up-time 1 --measurement-time 3
	$(PY) scripts/dsec_py_bench.py target/dsec_bench/synth_1e7.h5 --window-ms 50
	$(PY) scripts/dsec_py_bench.py target/dsec_bench/synth_1e7.h5 --window-ms 1000

# Fuzz every decoder for FUZZ_SECONDS each, one at a time (hdf5 without leak detection, per
# input and at exit: libhdf5 itself leaks on some corrupt files; and with impossible allocation sizes failing
# as they do in production, since libhdf5 then reports an error) (nightly + cargo-fuzz; the fuzz/
# crate is not part of the main build). Seeds come from the fixtures and synthetic streams.
FUZZ_SECONDS ?= 60
FUZZ_TARGETS := evt3 evt2 dat csv npy detect blosc hdf5
fuzz:
	@command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz
	scripts/fuzz_seeds.sh
	for t in $(FUZZ_TARGETS); do \
	  extra=; asan=; [ $$t = hdf5 ] && extra=-detect_leaks=0 && asan=allocator_may_return_null=1:detect_leaks=0; \
	  ASAN_OPTIONS=$$asan cargo +nightly fuzz run $$t fuzz/corpus/$$t -- -max_total_time=$(FUZZ_SECONDS) -rss_limit_mb=2048 -max_len=65536 $$extra || exit 1; \
	done
