# The README's two commands are `make demo` and `make test`.
CARGO ?= cargo

.PHONY: demo test lint fixtures bench build profiling

build:
	$(CARGO) build --release --locked

# The release build with symbols and tgm's line tables, for callgrind and perf:
# target/profiling/tgm. Built in a copy of the release target, where only tgm recompiles (a
# profile of its own rebuilds every dependency: 45 minutes on a 2-core machine).
profiling: build
	rm -rf target/profiling-build
	mkdir -p target/profiling-build target/profiling
	cp -a target/release target/profiling-build/release
	CARGO_TARGET_DIR=target/profiling-build $(CARGO) rustc --release --locked --bin tgm \
		--config 'profile.release.package.tgm.debug="line-tables-only"' -- -C strip=none
	cp target/profiling-build/release/tgm target/profiling/tgm

# Convert the bundled good fixtures with the embedded defaults (no arguments).
demo: build
	./target/release/tgm convert

# Everything CI checks.
test:
	$(CARGO) test --locked
	$(CARGO) fmt --check
	$(CARGO) clippy --locked --workspace --all-targets -- -D warnings

lint:
	$(CARGO) fmt --check
	$(CARGO) clippy --locked --workspace --all-targets -- -D warnings

# Regenerate the committed fixtures (a test checks regeneration is byte-identical).
fixtures:
	$(CARGO) run --release --locked --example make_fixtures -- fixtures

# Benchmarks (issue 7): builds the release binary, simulates a cached corpus, writes BENCHMARKS.md.
# `make bench BENCH_ARGS=--quick` for a short trial run (report under target/bench/).
bench:
	python3 bench/bench.py $(BENCH_ARGS)
