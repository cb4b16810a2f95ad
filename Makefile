# Targets for a fresh machine; `make test` is what CI runs (via .ci/run).
CARGO ?= cargo

.PHONY: build build-mpi test bench bench-mpi bench-mpi-memory bench-busy busy-diagnose bench-exact bench-python python eos trade redraw roofline fmt lint ci options-doc experiments-quick lab parts-model bench-shares budget-fit bench-budget clean

build:
	$(CARGO) build --release

test:
	$(CARGO) test --release

bench: build
	python3 experiments/bench.py --out notes/results/bench-latest.md

# The busy-neighbour bench: the pinned engine at T = 1..4x cores beside a CPU-bound process,
# against rayon at the same T and against itself alone (notes/results/busy/bench.md).
bench-busy: build
	python3 experiments/busy.py --reps 3 --out notes/results/busy/bench.md

# Where a team's time goes beside 0, 1 and 2 busy processes, T = 1..8, fixed and adaptive team:
# working, waiting for other workers, runnable without a CPU (notes/results/busy/diagnose.md).
busy-diagnose: build
	python3 experiments/busy.py diagnose --out notes/results/busy/diagnose.md

# The exact engine: collisions per second on one core (gas-100k-0.5, gas-10k-0.3), events of
# each kind, peak RSS (notes/results/exact/bench.md), across collision rates (regimes.md), and
# on the team at T = 1 and 2 (team.md).
bench-exact: build
	python3 experiments/exact.py bench --reps 5
	python3 experiments/exact.py regimes --reps 5
	python3 experiments/exact.py team --reps 5
	python3 experiments/exact.py start --reps 7

# The Python module (python/), installed into this Python from the checkout's target folder.
python: build
	python3 -m pip install -q --root-user-action=ignore ./python

# What the Python path costs against `collide run` on rush-100k-0.9 at T = 2, medians of
# interleaved runs (notes/results/python/overhead.md).
bench-python: python
	mkdir -p notes/results/python
	python3 experiments/python_overhead.py --reps 9 > notes/results/python/overhead.md
	cat notes/results/python/overhead.md

# Every committed chart redrawn from the data beside it, with today's chart code (seconds).
redraw: build
	experiments/redraw.sh

# The exact engine against the literature: Z at packing fractions 0.3 and 0.5 extrapolated in N
# (Kolafa-Rottner), approach speeds, and the kurtosis relaxation (notes/results/exact/).
eos: build
	python3 experiments/exact.py eos
	python3 experiments/exact.py kurtosis

# The speed/accuracy trade of every time-stepped setting against the exact engine, with its
# Pareto charts and report page (notes/results/trade/; about 4 minutes on 2 cores).
trade: build
	python3 experiments/trade.py --reps 3
	./target/release/collide report notes/results/trade

# The error budget's model (core/data/error_model.json) refitted on the trade studies; the
# build embeds it (run `make trade` first for fresh ones).
budget-fit:
	python3 experiments/budget_fit.py

# `--max-error` on held-out gases against the exact engine and a brute-force grid of
# settings (notes/results/budget/; about 15 minutes on 2 cores).
bench-budget: build
	python3 experiments/budget.py

# Floors of this machine (copy bandwidth, collision latency) and each phase's distance from them.
roofline: build
	$(CARGO) build --release --examples
	python3 experiments/roofline.py --out notes/results/roofline-latest.md

build-mpi:
	$(CARGO) build --release --features mpi

# The MPI engine against the pinned engine at 2 threads (needs Open MPI; see README).
bench-mpi: build-mpi
	python3 experiments/bench_mpi.py --reps 5 --out notes/results/bench-mpi-latest.md

# Peak memory per rank and input/output times at P = 1, 2, 4 x 1 thread against one pinned
# process, on the 10-million-disc presets (minutes; needs about 10 GB of memory today).
bench-mpi-memory: build-mpi
	python3 experiments/bench_mpi_memory.py --reps 3 --out notes/results/mpi-memory/bench.md

experiments-quick: build
	./target/release/collide sweep experiments/quick.toml --out notes/results/quick --plot
	./target/release/collide report notes/results/quick

# The full study on the machine at hand (thread counts to twice its hardware threads, compact
# and spread pinning, every strategy, the cell sizes) and its HTML report, under
# notes/results/<machine>/ (MACHINE=name to choose the folder; hours on a 2-core machine).
MACHINE ?= $(shell hostname)
lab: build
	mkdir -p notes/results/$(MACHINE)
	./target/release/collide sweep experiments/scaling.toml --out notes/results/$(MACHINE)/scaling --plot
	./target/release/collide sweep experiments/strategies.toml --out notes/results/$(MACHINE)/strategies --plot
	./target/release/collide sweep experiments/cellsize.toml --out notes/results/$(MACHINE)/cellsize --plot
	./target/release/collide report notes/results/$(MACHINE)

fmt:
	$(CARGO) fmt --all

# notes/options.md from `collide run --help` and `collide gen --help` (tests/options_doc.rs checks it).
# The pinned team on an i7-13700, a two-socket SNC2 Xeon and a 64-core NPS4 EPYC, under compact
# and spread, equal and speed-weighted splits: a model calibrated on this machine's phase costs
# (rush-100k-0.9 at T = 1 and 2), with collide's own plans on fixture trees of those parts.
parts-model: build
	mkdir -p notes/results/parts
	./target/release/collide run --preset rush-100k-0.9 -t 1 -q --stats-json notes/results/parts/calib-t1.json
	./target/release/collide run --preset rush-100k-0.9 -t 2 -q --stats-json notes/results/parts/calib-t2.json
	python3 experiments/parts_model.py --calib notes/results/parts/calib-t1.json notes/results/parts/calib-t2.json > notes/results/parts/model.md
	cat notes/results/parts/model.md

# Speed shares against equal ones, with and without a worker slowed to half its speed, and the
# first step's disc set filled by one thread (--numa off): rush-100k-0.9 at T = 2, medians of 5
# interleaved runs, final states compared (notes/results/shares/bench.md). AGAINST=BIN adds
# an older build's default split beside this one's.
bench-shares: build
	mkdir -p notes/results/shares
	{ echo "# Speed shares, handicaps and first touch"; echo; \
	  echo "$$(./target/release/collide topology --json | python3 -c 'import json,sys; d=json.load(sys.stdin); print(d["model"], "(" + d["shape"] + ")")'), $$(date -u '+%Y-%m-%d %H:%M UTC'), commit $$(git rev-parse --short HEAD)"; echo; \
	  python3 experiments/ab.py --preset rush-100k-0.9 --reps 5 --same "-t 2" "-t 2 --shares equal" \
	    "-t 2 --handicap 1:0.5" "-t 2 --handicap 1:0.5 --shares equal" "-t 2 --numa off"; \
	  if [ -n "$(AGAINST)" ]; then echo; python3 experiments/ab.py --preset rush-100k-0.9 --reps 15 --same \
	    --bin $(AGAINST) --bin ./target/release/collide "-t 2"; fi; } > notes/results/shares/bench.md
	cat notes/results/shares/bench.md

options-doc:
	COLLIDE_BLESS=1 $(CARGO) test --release --test options_doc

# The lint steps, as .ci/run runs them (it calls this target): formatting, clippy on the
# workspace (with and without MPI) and on the Python module's crate, and the documentation
# without a warning.
lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --release --all-targets -- -D warnings
	$(CARGO) clippy --release --all-targets --features mpi -- -D warnings
	cd python && $(CARGO) fmt -- --check && $(CARGO) clippy --release --all-targets --quiet -- -D warnings
	RUSTDOCFLAGS="-D warnings" $(CARGO) doc --no-deps --quiet

# What CI runs on a clean machine, here (installs what is missing; about 15 minutes on 2 cores).
ci:
	bash .ci/run

clean:
	$(CARGO) clean
