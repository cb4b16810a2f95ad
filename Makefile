# Targets for a fresh machine; `make test` is what CI runs (via .ci/run).
CARGO ?= cargo

.PHONY: build test bench fmt lint experiments-quick clean

build:
	$(CARGO) build --release

test:
	$(CARGO) test --release

bench: build
	bash experiments/bench.sh

experiments-quick: build
	bash experiments/quick.sh

fmt:
	$(CARGO) fmt --all

lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --all-targets -- -D warnings

clean:
	$(CARGO) clean
