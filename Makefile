# Targets for a fresh machine; `make test` is what CI runs (via .ci/run).
CARGO ?= cargo

.PHONY: build build-mpi test bench bench-mpi bench-busy roofline fmt lint experiments-quick lab clean

build:
	$(CARGO) build --release

test:
	$(CARGO) test --release

bench: build
	python3 experiments/bench.py --out notes/results/bench-latest.md

# 1 and 2 threads alone and beside a CPU-bound process (issue 15's busy neighbour).
bench-busy: build
	python3 experiments/busy.py --reps 3 --out notes/results/busy-latest.md

# Floors of this machine (copy bandwidth, collision latency) and each phase's distance from them.
roofline: build
	$(CARGO) build --release --examples
	python3 experiments/roofline.py --out notes/results/roofline-latest.md

build-mpi:
	$(CARGO) build --release --features mpi

# The MPI engine against the pinned engine at 2 threads (needs Open MPI; see README).
bench-mpi: build-mpi
	python3 experiments/bench_mpi.py --reps 5 --out notes/results/bench-mpi-latest.md

experiments-quick: build
	./target/release/collide sweep experiments/quick.toml --out notes/results/quick --plot
	./target/release/collide report notes/results/quick

# The full study on the machine at hand (thread counts to twice its hardware threads, compact
# and spread pinning, every strategy, the cell sizes) and its HTML report, under
# notes/results/<machine>/ (MACHINE=name to choose the folder; hours on a 2-core machine).
MACHINE ?= $(shell hostname)
lab: build
	./target/release/collide sweep experiments/scaling.toml --out notes/results/$(MACHINE)/scaling --plot
	./target/release/collide sweep experiments/strategies.toml --out notes/results/$(MACHINE)/strategies --plot
	./target/release/collide sweep experiments/cellsize.toml --out notes/results/$(MACHINE)/cellsize --plot
	./target/release/collide report notes/results/$(MACHINE)

fmt:
	$(CARGO) fmt --all

lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --all-targets -- -D warnings

clean:
	$(CARGO) clean
