# Targets for a fresh machine; `make test` is what CI runs (via .ci/run).
CARGO ?= cargo

.PHONY: build build-mpi test bench bench-mpi fmt lint experiments-quick clean

build:
	$(CARGO) build --release

test:
	$(CARGO) test --release

bench: build
	python3 experiments/bench.py --out notes/results/bench-latest.md

build-mpi:
	$(CARGO) build --release --features mpi

# The MPI engine against the pinned engine at 2 threads (needs Open MPI; see README).
bench-mpi: build-mpi
	python3 experiments/bench_mpi.py --reps 5 --out notes/results/bench-mpi-latest.md

experiments-quick: build
	./target/release/collide sweep experiments/quick.toml --out notes/results/quick --plot

fmt:
	$(CARGO) fmt --all

lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --all-targets -- -D warnings

clean:
	$(CARGO) clean
