# Targets for a fresh machine; `make test` is what CI runs (via .ci/run).
CARGO ?= cargo

.PHONY: build test bench fmt lint experiments-quick clean

build:
	$(CARGO) build --release

test:
	$(CARGO) test --release

bench: build
	python3 experiments/bench.py --out notes/results/bench-latest.md

experiments-quick: build
	./target/release/collide sweep experiments/quick.toml --out notes/results/quick --plot

fmt:
	$(CARGO) fmt --all

lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --all-targets -- -D warnings

clean:
	$(CARGO) clean
