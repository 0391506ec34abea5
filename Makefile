# The README's two commands are `make demo` and `make test`.
CARGO ?= cargo

.PHONY: demo test lint fixtures bench build profiling

build:
	$(CARGO) build --release --locked

# The release build with line tables and symbols, for callgrind and perf: target/profiling/tgm.
profiling:
	$(CARGO) build --profile profiling --locked

# Convert the bundled good fixtures with the embedded defaults (no arguments).
demo: build
	./target/release/tgm convert

# Everything CI checks.
test:
	$(CARGO) test --locked
	$(CARGO) fmt --check
	$(CARGO) clippy --locked --all-targets -- -D warnings

lint:
	$(CARGO) fmt --check
	$(CARGO) clippy --locked --all-targets -- -D warnings

# Regenerate the committed fixtures (a test checks regeneration is byte-identical).
fixtures:
	$(CARGO) run --release --locked --example make_fixtures -- fixtures

# Benchmarks (issue 7): builds the release binary, simulates a cached corpus, writes BENCHMARKS.md.
# `make bench BENCH_ARGS=--quick` for a short trial run (report under target/bench/).
bench:
	python3 bench/bench.py $(BENCH_ARGS)
