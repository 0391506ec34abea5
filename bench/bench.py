#!/usr/bin/env python3
"""`make bench`: measure `tgm convert` against the bare MCAP scan and write BENCHMARKS.md.

What it does (issue 7):

1. builds the release binary and the bare scan (`cargo build --release --locked -p tgm -p bare_scan`);
2. generates its corpora with `tgm simulate`, cached under `target/bench-corpus/`, keyed by the
   simulate arguments, `tgm --version` and a hash of the simulator's source and schemas;
3. measures, as medians of several runs (min and max kept), on the main corpus (12 sessions of
   20 minutes, 2-4 people): the bare scan, `tgm convert --jobs 1` and `--jobs 2`, run in interleaved
   rounds so that drifting machine load hits all three alike;
4. peak memory (max RSS, from `/usr/bin/time -v`) converting one 10-, one 40- and one 160-minute
   group-of-four session; how time grows with session length (10-160 min) and group size (2, 3, 4,
   6 people);
5. the same content from another writer (issue 12): the 3- and 4-person sessions of the group-size
   series rewritten by Python's `mcap` writer (`bench/python_writer.py`), with JSON payloads in the
   compact layout and in `json.dumps`' default spaced layout, against tgm's own writer: CPU times
   of the bare scan and of convert in paired rounds, and instruction counts;
6. raw audio (issue 16): `tgm audio` on three simulated close-talk microphones at 16 kHz
   (`bench/bench.py` writes them with the standard library, cached like the corpora), CPU time
   as a multiple of real time per microphone, and peak memory for two session lengths; and
   `tgm convert` of a triad simulated with `--raw-audio wav`, through its map, at the same two
   lengths (the whole pipeline from raw audio: CPU time per microphone, peak memory);
7. writes the tables, the machine, date and commit and a pass/miss column per target into
   BENCHMARKS.md between the `bench:begin`/`bench:end` markers (the prose around them is kept),
   and every raw timing into `target/bench/results.json`.

`--quick` uses fewer runs and shorter sessions for trying the harness out; its report goes to
`target/bench/BENCHMARKS.quick.md` unless `--out` says otherwise, so quick numbers never pose as
the benchmark. `--only audio` measures step 6 alone and writes its section to
`target/bench/BENCHMARKS.audio.md`; `--only main` measures the main corpus alone (throughput, the
two-job speed-up, sharded conversion and merge) into `target/bench/BENCHMARKS.main.md`;
`--only live` measures `tgm replay --follow`'s latency into `target/bench/BENCHMARKS.live.md`
(needs Python's `mcap`); `--only ros` converts one triad as tgm's JSON and as ROS 2, ROS4HRI and
ROS 1 rigs record it (issue 13; needs Foxglove's `mcap-ros2-support` and `mcap-ros1-support`)
into `target/bench/BENCHMARKS.ros.md`. Standard library only.
"""

import argparse
import concurrent.futures
import array
import datetime
import hashlib
import importlib.metadata
import importlib.util
import inspect
import json
import math
import os
import pathlib
import platform
import random
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import wave

ROOT = pathlib.Path(__file__).resolve().parent.parent
TARGET = ROOT / "target"
BUILT_TGM = TARGET / "release" / "tgm"
BUILT_BARE_SCAN = TARGET / "release" / "bare_scan"
# The binaries measured: copies taken right after the build, because the shared target directory's
# `target/release/tgm` is replaced by whoever builds next while the benchmark runs.
BIN_DIR = TARGET / "bench" / "bin"
TGM = BIN_DIR / "tgm"
BARE_SCAN = BIN_DIR / "bare_scan"
CORPUS_ROOT = TARGET / "bench-corpus"
BEGIN_MARKER = "<!-- bench:begin (written by bench/bench.py; edits inside are overwritten) -->"
END_MARKER = "<!-- bench:end -->"

# The targets.
MAX_CONVERT_TO_SCAN = 2.0
MIN_PARALLEL_EFFICIENCY = 0.85
MAX_PEAK_MB = 100.0
MAX_MEMORY_GROWTH = 1.2
# "Linear in session length": the longest session must convert at no less than this share of the
# messages/s of the reference length (20 min). A fixed start-up cost only favours long sessions,
# so this is a one-sided test; growth like L^1.2 over 20 -> 160 min would score 0.66.
MIN_LENGTH_THROUGHPUT_RATIO = 0.9
# Issue 12: convert close to the scan whoever wrote the file, and whatever the JSON layout.
GOAL_CONVERT_TO_SCAN = 1.3
GOAL_SPACED_TO_COMPACT = 1.1
# Issue 16: raw audio extracted at least this many times faster than real time per microphone on
# one core; memory flat in session length (the longer session's peak within MAX_MEMORY_GROWTH).
GOAL_AUDIO_REAL_TIME = 200.0
AUDIO_RATE = 16000
AUDIO_MICROPHONES = 3

PROFILES = {
    "full": {
        "runs": 5,
        "reader_runs": 3,
        "memory_runs": 3,
        "main_groups": [2, 3, 4] * 4,
        "main_minutes": 20,
        "lengths": [10, 20, 40, 80, 160],
        "reference_length": 20,
        "memory_lengths": [10, 40, 160],
        "sizes": [2, 3, 4, 6],
        "size_minutes": 20,
        "instruction_lengths": [20, 80],
        "writer_sizes": [3, 4],
        "audio_minutes": [10, 40],
    },
    "quick": {
        "runs": 3,
        "reader_runs": 1,
        "memory_runs": 1,
        "main_groups": [2, 3, 4],
        "main_minutes": 2,
        "lengths": [1, 2, 4, 8, 16],
        "reference_length": 2,
        "memory_lengths": [1, 4, 16],
        "sizes": [2, 3, 4, 6],
        "size_minutes": 2,
        "instruction_lengths": [2, 8],
        "writer_sizes": [3, 4],
        "audio_minutes": [1, 4],
    },
}
MAIN_SEED = 1
LENGTH_SEED = 1001
SIZE_SEED = 2001
RAW_AUDIO_SEED = 3001
PYTHON_WRITER = ROOT / "bench" / "python_writer.py"
# Writers and layouts of the same content, in the order the report lists them.
WRITERS = {
    "tgm": "tgm's writer (`tgm simulate`), compact JSON",
    "python-compact": "Python `mcap` writer, compact JSON (`separators=(\",\", \":\")`)",
    "python-spaced": "Python `mcap` writer, `json.dumps` default layout (`\", \"`, `\": \"`)",
}


class BenchError(Exception):
    """A step of the benchmark could not run; the message says which and why."""


# ---------------------------------------------------------------------------------------------
# Running and timing commands


def run_timed(command, cwd=None):
    """Runs `command` once; returns wall seconds, user+sys CPU seconds, exit code, stdout and
    stderr. Wall time is taken around the child alone; CPU time comes from wait4.

    Not the memory: wait4's ru_maxrss of a child of this Python process never reads below
    Python's own resident size (about 21 MB here), because the kernel carries the high-water mark
    of the forked copy of Python over the exec. `max_rss_kib` runs a command under
    `/usr/bin/time -v`, whose fork is small, instead."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        started = time.perf_counter()
        process = subprocess.Popen(command, stdout=out, stderr=err, cwd=cwd)
        _, status, usage = os.wait4(process.pid, 0)
        wall = time.perf_counter() - started
        # wait4 reaped the child; tell Popen so that it does not try again.
        process.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        return {
            "wall_s": wall,
            "cpu_s": usage.ru_utime + usage.ru_stime,
            "exit_code": process.returncode,
            "stdout": out.read().decode(errors="replace"),
            "stderr": err.read().decode(errors="replace"),
        }


def checked(result, what):
    if result["exit_code"] != 0:
        tail = "\n".join(result["stderr"].strip().splitlines()[-5:])
        hint = ""
        if result["exit_code"] == 2:
            # Seen here: a concurrent build left a target/release/tgm that did not match the tree.
            hint = "\n(a usage error: is target/release/tgm a build of this tree? rebuild and rerun)"
        raise BenchError(f"{what} exited with {result['exit_code']}:\n{tail}{hint}")
    return result


def summary(values):
    return {
        "median": statistics.median(values),
        "min": min(values),
        "max": max(values),
        "runs": len(values),
        "values": values,
    }


class Converter:
    """Runs `tgm convert` into a scratch dataset folder that is removed before every run, so no
    run pays for deleting the previous one's output."""

    def __init__(self, scratch):
        self.out = scratch / "dataset"

    def command(self, files, jobs):
        return [str(TGM), "-q", "convert", *map(str, files), "--out", str(self.out),
                "--jobs", str(jobs), "--force"]

    def run(self, files, jobs, wrapper=()):
        shutil.rmtree(self.out, ignore_errors=True)
        command = [*wrapper, *self.command(files, jobs)]
        return checked(run_timed(command), f"tgm convert --jobs {jobs} ({len(files)} files)")

    def max_rss_kib(self, files, jobs):
        shutil.rmtree(self.out, ignore_errors=True)
        return max_rss_kib(self.command(files, jobs))

    def decisions(self):
        """Decisions converted by the last run, from its manifest (None if it does not say)."""
        try:
            manifest = json.loads((self.out / "manifest.json").read_text())
            return sum(int(entry["decisions"]) for entry in manifest["inputs"])
        except (OSError, ValueError, KeyError, TypeError):
            return None


def bare_scan_command(files, reader="linear"):
    return [str(BARE_SCAN), "--reader", reader, *map(str, files)]


def bare_scan(files, reader="linear"):
    result = checked(run_timed(bare_scan_command(files, reader)), f"bare_scan --reader {reader}")
    result["report"] = json.loads(result["stdout"])
    return result


# ---------------------------------------------------------------------------------------------
# Build and corpus


def build(skip):
    if skip:
        # The copies stand unless a build is newer: copy2 keeps the build's modification time, so
        # a newer one means target/release was rebuilt since, and measuring the copies would
        # report an older binary under the current commit.
        stale = any(built.exists() and (not copy.exists()
                                        or built.stat().st_mtime > copy.stat().st_mtime)
                    for built, copy in ((BUILT_TGM, TGM), (BUILT_BARE_SCAN, BARE_SCAN)))
        if TGM.exists() and BARE_SCAN.exists() and not stale:
            print(f"--no-build: measuring the copies already in {BIN_DIR}", flush=True)
            return
        print("--no-build: copying the existing release build", flush=True)
    else:
        # Not an example of tgm: building one would unify tgm's dev-dependencies' features into
        # the binary measured (bench/bare_scan/Cargo.toml).
        print("cargo build --release --locked -p tgm -p bare_scan", flush=True)
        subprocess.run(["cargo", "build", "--release", "--locked", "-p", "tgm", "-p", "bare_scan"],
                       cwd=ROOT, check=True)
    BIN_DIR.mkdir(parents=True, exist_ok=True)
    for built, copy in ((BUILT_TGM, TGM), (BUILT_BARE_SCAN, BARE_SCAN)):
        if not built.exists():
            raise BenchError(f"{built} is missing; build it or drop --no-build")
        shutil.copy2(built, copy)


def simulator_fingerprint():
    """The corpus depends on the simulator and on the binary's version string; the version alone
    does not change while the simulator is being developed, so its sources are hashed too, and
    the command's, which writes the cached `simulate.json` listing."""
    digest = hashlib.sha256()
    version = subprocess.run([str(TGM), "--version"], capture_output=True, text=True, check=True)
    digest.update(version.stdout.encode())
    sources = [ROOT / "src" / "commands" / "simulate.rs"]
    for folder in ("src/simulate", "schemas"):
        sources += sorted((ROOT / folder).rglob("*"))
    for path in sources:
        if path.is_file():
            digest.update(str(path.relative_to(ROOT)).encode())
            digest.update(path.read_bytes())
    return version.stdout.strip(), digest.hexdigest()


def corpus(name, groups, minutes, seed, fingerprint):
    """The .mcap files of `tgm simulate --groups G --minutes M --seed S`, generated once per key."""
    arguments = ["--groups", ",".join(map(str, groups)), "--minutes", str(minutes),
                 "--seed", str(seed)]
    key = hashlib.sha256(json.dumps([arguments, fingerprint]).encode()).hexdigest()[:16]
    folder = CORPUS_ROOT / f"{name}-{key}"
    listing = folder / "simulate.json"
    if not listing.exists():
        print(f"simulating {name}: tgm simulate {' '.join(arguments)}", flush=True)
        staging = folder.with_name(folder.name + ".partial")
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir(parents=True)
        result = checked(run_timed([str(TGM), "-q", "simulate", "--out", str(staging),
                                    *arguments, "--json"]), f"tgm simulate {name}")
        (staging / "simulate.json").write_text(result["stdout"])
        shutil.rmtree(folder, ignore_errors=True)
        staging.rename(folder)
        # A corpus of an older simulator is never used again; keep the disk from filling up.
        for stale in CORPUS_ROOT.glob(f"{name}-*"):
            if stale != folder and stale.is_dir():
                shutil.rmtree(stale, ignore_errors=True)
    sessions = json.loads(listing.read_text())["sessions"]
    files = sorted(folder.glob("*.mcap"))
    if len(files) != len(groups):
        raise BenchError(f"{folder}: {len(files)} .mcap files, expected {len(groups)}")
    simulated = sum(sum(session["messages"].values()) for session in sessions)
    return {"folder": folder, "files": files, "simulated_messages": simulated,
            "file_bytes": sum(path.stat().st_size for path in files)}


def python_writer_missing():
    """Why Python's `mcap` writer cannot run here, or None if it can."""
    missing = [module for module in ("mcap", "zstandard")
               if importlib.util.find_spec(module) is None]
    if missing:
        return f"Python module(s) {', '.join(missing)} not installed (pip install mcap)"
    return None


def package_versions(*packages):
    """The installed versions of Python packages, for a cache key: a corpus written by another
    writer (or compressed by another zstandard) is another corpus."""
    return {package: importlib.metadata.version(package) for package in packages}


def python_corpus(layout, sources):
    """`sources` (simulated corpora) rewritten by `bench/python_writer.py --layout LAYOUT`,
    generated once per key: the sources' folders, the script and the versions of the packages
    that write the files (`mcap`, `zstandard`)."""
    source_files = [path for source in sources for path in source["files"]]
    digest = hashlib.sha256()
    digest.update(json.dumps([layout, [str(path.relative_to(CORPUS_ROOT)) for path in source_files],
                              package_versions("mcap", "zstandard")]).encode())
    digest.update(PYTHON_WRITER.read_bytes())
    name = f"python-{layout}"
    folder = CORPUS_ROOT / f"{name}-{digest.hexdigest()[:16]}"
    files = [folder / f"{index}-{path.name}" for index, path in enumerate(source_files)]
    if not (folder / "done").exists():
        print(f"rewriting {len(files)} sessions with Python's mcap writer ({layout})", flush=True)
        staging = folder.with_name(folder.name + ".partial")
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir(parents=True)
        for source, target in zip(source_files, files):
            checked(run_timed([sys.executable, str(PYTHON_WRITER), "--layout", layout,
                               str(source), str(staging / target.name)]),
                    f"python_writer.py --layout {layout} {source.name}")
        (staging / "done").write_text("")
        shutil.rmtree(folder, ignore_errors=True)
        staging.rename(folder)
        for stale in CORPUS_ROOT.glob(f"{name}-*"):
            if stale != folder and stale.is_dir():
                shutil.rmtree(stale, ignore_errors=True)
    return {"folder": folder, "files": files,
            "file_bytes": sum(path.stat().st_size for path in files)}


def writer_corpora(sources):
    """The same sessions from tgm's writer and from Python's in both layouts, or the reason
    why only tgm's can be had."""
    tgm = {"files": [path for source in sources for path in source["files"]]}
    missing = python_writer_missing()
    if missing:
        print(f"skipping the other writer's corpus: {missing}", flush=True)
        return {"tgm": tgm}, missing
    return {"tgm": tgm,
            "python-compact": python_corpus("compact", sources),
            "python-spaced": python_corpus("spaced", sources)}, None


# ---------------------------------------------------------------------------------------------
# Measurements


def measure_main(profile, main, converter):
    """Bare scan and convert --jobs 1/2 on the main corpus, in interleaved rounds after a warm-up
    round (page cache, first-touch allocations)."""
    files = main["files"]
    rounds = {"scan": [], "jobs1": [], "jobs2": []}
    print(f"main corpus: warm-up + {profile['runs']} interleaved rounds", flush=True)
    bare_scan(files)
    converter.run(files, 1)
    converter.run(files, 2)
    for number in range(profile["runs"]):
        rounds["scan"].append(bare_scan(files))
        rounds["jobs1"].append(converter.run(files, 1))
        rounds["jobs2"].append(converter.run(files, 2))
        print(f"  round {number + 1}: scan {rounds['scan'][-1]['wall_s']:.3f} s, "
              f"jobs1 {rounds['jobs1'][-1]['wall_s']:.3f} s, "
              f"jobs2 {rounds['jobs2'][-1]['wall_s']:.3f} s", flush=True)
    decisions = converter.decisions()
    report = rounds["scan"][0]["report"]
    result = {
        "messages": report["messages"],
        "payload_bytes": report["payload_bytes"],
        "file_bytes": report["file_bytes"],
        "simulated_messages": main["simulated_messages"],
        "decisions": decisions,
        "sessions": len(files),
    }
    for name, runs in rounds.items():
        result[name] = {
            "wall_s": summary([run["wall_s"] for run in runs]),
            "cpu_s": summary([run["cpu_s"] for run in runs]),
        }
    result["scan"]["max_rss_kib"] = summary([max_rss_kib(bare_scan_command(files))])
    for jobs in (1, 2):
        result[f"jobs{jobs}"]["max_rss_kib"] = summary([converter.max_rss_kib(files, jobs)])
    return result


def measure_shards(profile, files, scratch):
    """Sharded conversion of the main corpus: one shard (`--jobs 2`) then `tgm merge`, and two
    shard processes at once (`--jobs 1` each, started together) then `tgm merge`, in interleaved
    rounds after a warm-up; the merge's share of the work, and sessions per second."""
    def shard_command(parts, index, count, jobs):
        return [str(TGM), "-q", "convert", *map(str, files), "--shard", f"{index}/{count}",
                "--parts", str(parts), "--jobs", str(jobs), "--force"]

    def merge_command(parts, out):
        return [str(TGM), "-q", "merge", str(parts), "--out", str(out), "--force"]

    def one_round():
        timings = {}
        for count in (1, 2):
            parts = scratch / f"parts-{count}"
            out = scratch / f"merged-{count}"
            shutil.rmtree(parts, ignore_errors=True)
            shutil.rmtree(out, ignore_errors=True)
            started = time.perf_counter()
            errors = [tempfile.TemporaryFile() for _ in range(count)]
            processes = [subprocess.Popen(shard_command(parts, index, count, 2 // count),
                                          stdout=subprocess.DEVNULL, stderr=errors[index])
                         for index in range(count)]
            shards_cpu = 0.0
            for process, error in zip(processes, errors):
                _, status, usage = os.wait4(process.pid, 0)
                process.returncode = os.waitstatus_to_exitcode(status)
                shards_cpu += usage.ru_utime + usage.ru_stime
                error.seek(0)
                message = error.read().decode(errors="replace")
                error.close()
                if process.returncode not in (0, 3):
                    raise BenchError(f"tgm convert --shard failed: {message[-500:]}")
            shards = time.perf_counter() - started
            merge = checked(run_timed(merge_command(parts, out)), f"tgm merge ({count} parts)")
            timings[count] = {"shards_s": shards, "merge_s": merge["wall_s"],
                              "shards_cpu_s": shards_cpu, "merge_cpu_s": merge["cpu_s"]}
        return timings

    print(f"shards: warm-up + {profile['runs']} interleaved rounds", flush=True)
    one_round()
    rounds = [one_round() for _ in range(profile["runs"])]
    result = {"sessions": len(files)}
    for count in (1, 2):
        result[f"shards{count}"] = {
            key: summary([r[count][key] for r in rounds])
            for key in ("shards_s", "merge_s", "shards_cpu_s", "merge_cpu_s")}
    return result


def measure_mixed(profile, files, converter):
    """Convert --jobs 1 and --jobs 2 of a batch of unequal sessions, in interleaved rounds: how
    well the two workers share a batch whose sessions differ in length."""
    print(f"mixed lengths: warm-up + {profile['runs']} interleaved rounds", flush=True)
    converter.run(files, 1)
    converter.run(files, 2)
    rounds = {"jobs1": [], "jobs2": []}
    for _ in range(profile["runs"]):
        rounds["jobs1"].append(converter.run(files, 1)["wall_s"])
        rounds["jobs2"].append(converter.run(files, 2)["wall_s"])
    return {"sessions": len(files), **{key: summary(values) for key, values in rounds.items()}}


def measure_readers(profile, main):
    """The three mcap readers on the main corpus, for the choice of the bare scan's reader."""
    files = main["files"]
    result = {}
    for reader in ("linear", "stream", "indexed"):
        print(f"reader comparison: {reader}", flush=True)
        bare_scan(files, reader)
        runs = [bare_scan(files, reader) for _ in range(profile["reader_runs"])]
        result[reader] = {
            "wall_s": summary([run["wall_s"] for run in runs]),
            "messages": runs[0]["report"]["messages"],
            "checks_chunk_crcs": runs[0]["report"]["checks_chunk_crcs"],
        }
    return result


TIME_BINARY = "/usr/bin/time"


def max_rss_kib(command):
    """Max RSS in KiB of one run of `command`, from `/usr/bin/time -v` (see `run_timed`)."""
    if not os.access(TIME_BINARY, os.X_OK):
        raise BenchError(f"{TIME_BINARY} is needed to measure peak memory (apt install time)")
    result = checked(run_timed([TIME_BINARY, "-v", *command]), f"{TIME_BINARY} -v {command[0]}")
    match = re.search(r"Maximum resident set size \(kbytes\): (\d+)", result["stderr"])
    if not match:
        raise BenchError(f"{TIME_BINARY} -v printed no maximum resident set size")
    return int(match.group(1))


def peak_memory(files, jobs, converter, runs):
    """Max RSS in KiB of converting `files`, `runs` times."""
    values = [converter.max_rss_kib(files, jobs) for _ in range(runs)]
    return {"source": f"{TIME_BINARY} -v", "max_rss_kib": summary(values)}


def measure_series(label, sessions, profile, converter):
    """Bare scan and convert --jobs 1 of each session on its own."""
    rows = []
    for key, session in sessions:
        files = session["files"]
        print(f"{label} {key}: warm-up + {profile['runs']} rounds", flush=True)
        bare_scan(files)
        converter.run(files, 1)
        scans, converts = [], []
        for _ in range(profile["runs"]):
            scans.append(bare_scan(files))
            converts.append(converter.run(files, 1))
        report = scans[0]["report"]
        rows.append({
            "key": key,
            "messages": report["messages"],
            "payload_bytes": report["payload_bytes"],
            "file_bytes": report["file_bytes"],
            "decisions": converter.decisions(),
            "scan_s": summary([run["wall_s"] for run in scans]),
            "convert_s": summary([run["wall_s"] for run in converts]),
        })
    return rows


def measure_writers(profile, corpora, converter):
    """Bare scan and convert --jobs 1 of each writer's corpus, in paired rounds (each round runs
    every corpus once, so load drift hits all alike; ratios are taken within a round), CPU time
    (user + sys) rather than wall time; then instruction counts of the last session of each."""
    print(f"writers: warm-up + {profile['runs']} rounds of {', '.join(corpora)}", flush=True)
    rounds = {name: {"scan": [], "convert": []} for name in corpora}
    reports = {}
    for name, corpus in corpora.items():
        reports[name] = bare_scan(corpus["files"])["report"]
        converter.run(corpus["files"], 1)
    for _ in range(profile["runs"]):
        for name, corpus in corpora.items():
            rounds[name]["scan"].append(bare_scan(corpus["files"])["cpu_s"])
            rounds[name]["convert"].append(converter.run(corpus["files"], 1)["cpu_s"])
    result = {}
    for name, corpus in corpora.items():
        scans, converts = rounds[name]["scan"], rounds[name]["convert"]
        report = reports[name]
        last = corpus["files"][-1]
        instructions = None
        if shutil.which("valgrind"):
            instructions = {"scan": callgrind(f"{name} scan", [str(BARE_SCAN), str(last)],
                                              converter),
                            "convert": callgrind(f"{name} convert",
                                                 converter.command([last], 1), converter)}
        result[name] = {
            "sessions": len(corpus["files"]),
            "messages": report["messages"],
            "payload_bytes": report["payload_bytes"],
            "file_bytes": report["file_bytes"],
            "scan_cpu_s": summary(scans),
            "convert_cpu_s": summary(converts),
            "convert_to_scan": summary([c / s for c, s in zip(converts, scans)]),
            "instructions": instructions,
        }
    if "python-spaced" in rounds:
        result["spaced_to_compact"] = summary(
            [spaced / compact for spaced, compact in zip(rounds["python-spaced"]["convert"],
                                                         rounds["python-compact"]["convert"])])
    return result


def callgrind(name, command, converter):
    """Instructions executed by `command` under valgrind's callgrind."""
    print(f"callgrind: {name}", flush=True)
    shutil.rmtree(converter.out, ignore_errors=True)
    with tempfile.TemporaryDirectory() as scratch:
        result = checked(run_timed(["valgrind", "--tool=callgrind",
                                    f"--callgrind-out-file={scratch}/callgrind.out", *command]),
                         f"callgrind {name}")
    match = re.search(r"Collected : (\d+)", result["stderr"])
    if not match:
        raise BenchError(f"callgrind {name}: no instruction count in its output")
    return int(match.group(1))


def instruction_counts(short, long, converter):
    """Instructions executed (valgrind callgrind) by the bare scan and by `convert --jobs 1` of the
    `short` session, and by `convert --jobs 1` of the `long` one: unlike times, these do not depend
    on what else the machine is doing."""
    if not shutil.which("valgrind"):
        return None
    return {name: callgrind(name, command, converter)
            for name, command in (("scan", [str(BARE_SCAN), *map(str, short)]),
                                  ("convert", converter.command(short, 1)),
                                  ("convert_long", converter.command(long, 1)))}


def audio_block(seconds, seed):
    """`seconds` of three close-talk microphones, as lists of 16-bit samples: the wearers speak in
    turn (a pulse train through two formants, its F0 gliding, with short pauses), and each
    microphone hears the others 16 dB down over its own noise floor (-60 dBFS). A sessions's
    files repeat such a block: extraction does the same work on any signal of this kind."""
    rng = random.Random(seed)
    n = int(seconds * AUDIO_RATE)
    own = [[0.0] * n for _ in range(AUDIO_MICROPHONES)]
    turn = n // AUDIO_MICROPHONES
    for speaker in range(AUDIO_MICROPHONES):
        f0 = 100.0 + 60.0 * speaker
        phase = 0.0
        start = speaker * turn
        for i in range(start, start + turn):
            t = (i - start) / AUDIO_RATE
            if t % 1.0 > 0.8:  # a pause between words
                phase = 0.0
                continue
            phase += (f0 + 20.0 * math.sin(2 * math.pi * 0.5 * t)) / AUDIO_RATE
            ring = (phase % 1.0) / (f0 / AUDIO_RATE) / AUDIO_RATE  # seconds since the pulse
            own[speaker][i] = 0.3 * math.exp(-ring / 0.003) * (
                math.sin(2 * math.pi * 700 * ring) + 0.6 * math.sin(2 * math.pi * 1200 * ring))
    bleed = 10 ** (-16 / 20)
    noise = 10 ** (-60 / 20)
    microphones = []
    for i in range(AUDIO_MICROPHONES):
        samples = array.array("h")
        for k in range(n):
            value = own[i][k] + bleed * sum(own[j][k] for j in range(AUDIO_MICROPHONES) if j != i)
            value += rng.gauss(0.0, noise)
            samples.append(max(-32768, min(32767, int(round(value * 32767)))))
        microphones.append(samples)
    return microphones


def audio_corpus(minutes):
    """Three 16-bit mono WAV files of `minutes` each, cached under target/bench-corpus/ and keyed
    by the generator's own source, so that a change to the signal writes them anew."""
    block_seconds = 30
    key = hashlib.sha256(json.dumps([minutes, block_seconds, AUDIO_RATE, AUDIO_MICROPHONES,
                                     inspect.getsource(audio_block)]).encode()).hexdigest()[:16]
    folder = CORPUS_ROOT / f"audio-m{minutes}-{key}"
    files = [folder / f"microphone-{i}.wav" for i in range(AUDIO_MICROPHONES)]
    if not (folder / "done").exists():
        print(f"writing {AUDIO_MICROPHONES} microphones of {minutes} min at {AUDIO_RATE} Hz",
              flush=True)
        staging = folder.with_name(folder.name + ".partial")
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir(parents=True)
        block = [samples.tobytes() for samples in audio_block(block_seconds, seed=16)]
        repeats = math.ceil(minutes * 60 / block_seconds)
        for path, data in zip(files, block):
            with wave.open(str(staging / path.name), "wb") as out:
                out.setnchannels(1)
                out.setsampwidth(2)
                out.setframerate(AUDIO_RATE)
                for _ in range(repeats):
                    out.writeframes(data)
        (staging / "done").write_text("")
        shutil.rmtree(folder, ignore_errors=True)
        staging.rename(folder)
        for stale in CORPUS_ROOT.glob(f"audio-m{minutes}-*"):
            if stale != folder and stale.is_dir():
                shutil.rmtree(stale, ignore_errors=True)
    with wave.open(str(files[0]), "rb") as first:
        seconds = first.getnframes() / first.getframerate()
    return {"files": files, "seconds": seconds}


def measure_audio(profile):
    """`tgm audio` (the table, to /dev/null as a pipe would take it) on each length: CPU time of
    `runs` runs after a warm-up, as a multiple of real time per microphone; then max RSS."""
    rows = []
    for minutes in profile["audio_minutes"]:
        session = audio_corpus(minutes)
        command = [str(TGM), "-q", "audio", *map(str, session["files"])]
        print(f"tgm audio: {minutes}-min session of {AUDIO_MICROPHONES} microphones, warm-up + "
              f"{profile['runs']} runs", flush=True)
        checked(run_timed(command), "tgm audio")
        runs = [checked(run_timed(command), "tgm audio") for _ in range(profile["runs"])]
        audio = session["seconds"] * AUDIO_MICROPHONES
        rows.append({
            "minutes": minutes,
            "microphones": AUDIO_MICROPHONES,
            "sample_rate": AUDIO_RATE,
            "seconds": session["seconds"],
            "wall_s": summary([run["wall_s"] for run in runs]),
            "cpu_s": summary([run["cpu_s"] for run in runs]),
            "real_time_per_microphone": summary([audio / run["cpu_s"] for run in runs]),
            "max_rss_kib": summary([max_rss_kib(command)
                                    for _ in range(profile["memory_runs"])]),
        })
    return rows


def raw_audio_corpus(minutes, fingerprint):
    """A triad of `minutes` simulated with `--raw-audio wav` (its MCAP, three WAV files and the
    map), cached under target/bench-corpus/ like the other corpora."""
    arguments = ["--groups", "3", "--minutes", str(minutes), "--seed", str(RAW_AUDIO_SEED),
                 "--raw-audio", "wav"]
    key = hashlib.sha256(json.dumps([arguments, fingerprint]).encode()).hexdigest()[:16]
    folder = CORPUS_ROOT / f"raw-audio-m{minutes}-{key}"
    if not (folder / "simulate.json").exists():
        print(f"simulating raw audio: tgm simulate {' '.join(arguments)}", flush=True)
        staging = folder.with_name(folder.name + ".partial")
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir(parents=True)
        result = checked(run_timed([str(TGM), "-q", "simulate", "--out", str(staging),
                                    *arguments, "--json"]), "tgm simulate --raw-audio wav")
        (staging / "simulate.json").write_text(result["stdout"])
        shutil.rmtree(folder, ignore_errors=True)
        staging.rename(folder)
        for stale in CORPUS_ROOT.glob(f"raw-audio-m{minutes}-*"):
            if stale != folder and stale.is_dir():
                shutil.rmtree(stale, ignore_errors=True)
    files = sorted(folder.glob("*.mcap"))
    if len(files) != 1:
        raise BenchError(f"{folder}: {len(files)} .mcap files, expected 1")
    return {"mcap": files[0], "map": folder / "raw-audio-wav.toml", "seconds": minutes * 60}


def measure_raw_convert(profile, fingerprint, scratch):
    """`tgm convert --jobs 1` of a triad from its raw audio (WAV files through the map), on each
    of the audio lengths: CPU time of `runs` runs after a warm-up, as a multiple of real time
    per microphone; then max RSS."""
    rows = []
    for minutes in profile["audio_minutes"]:
        session = raw_audio_corpus(minutes, fingerprint)
        out = scratch / f"raw-convert-{minutes}"
        command = [str(TGM), "-q", "convert", str(session["mcap"]), "--out", str(out), "--force",
                   "--jobs", "1", "--map", str(session["map"])]
        print(f"tgm convert from raw audio: {minutes}-min triad, warm-up + {profile['runs']} "
              "runs", flush=True)
        checked(run_timed(command), "tgm convert from raw audio")
        runs = [checked(run_timed(command), "tgm convert from raw audio")
                for _ in range(profile["runs"])]
        audio = session["seconds"] * 3
        rows.append({
            "minutes": minutes,
            "microphones": 3,
            "seconds": session["seconds"],
            "wall_s": summary([run["wall_s"] for run in runs]),
            "cpu_s": summary([run["cpu_s"] for run in runs]),
            "real_time_per_microphone": summary([audio / run["cpu_s"] for run in runs]),
            "max_rss_kib": summary([max_rss_kib(command)
                                    for _ in range(profile["memory_runs"])]),
        })
    return rows


def linear_fit(xs, ys):
    """Least squares y = a + b x; returns a, b and R^2."""
    mean_x, mean_y = statistics.fmean(xs), statistics.fmean(ys)
    sxx = sum((x - mean_x) ** 2 for x in xs)
    sxy = sum((x - mean_x) * (y - mean_y) for x, y in zip(xs, ys))
    slope = sxy / sxx
    intercept = mean_y - slope * mean_x
    total = sum((y - mean_y) ** 2 for y in ys)
    residual = sum((y - intercept - slope * x) ** 2 for x, y in zip(xs, ys))
    return intercept, slope, (1 - residual / total) if total else 1.0


# ---------------------------------------------------------------------------------------------
# Report


def machine():
    cpu_model = "unknown"
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu_model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    memory = "unknown"
    try:
        for line in pathlib.Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                memory = f"{int(line.split()[1]) / 1024 / 1024:.1f} GiB"
    except (OSError, ValueError):
        pass

    def output(command):
        try:
            return subprocess.run(command, capture_output=True, text=True, cwd=ROOT).stdout.strip()
        except OSError:
            return "unknown"

    commit = output(["git", "rev-parse", "--short", "HEAD"])
    # The report this run rewrites does not count as a change to what was measured.
    if output(["git", "status", "--porcelain", "--untracked-files=no", "--", ".",
               ":(exclude)BENCHMARKS.md"]):
        commit += " (working tree has uncommitted changes)"
    return {
        "nproc": len(os.sched_getaffinity(0)),
        "cpu": cpu_model,
        "memory": memory,
        "kernel": platform.release(),
        "rustc": output(["rustc", "--version"]),
        "commit": commit,
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
    }


def seconds(stat):
    return f"{stat['median']:.3f} s ({stat['min']:.3f}–{stat['max']:.3f})"


def rate(count, stat, scale=1.0):
    return count / scale / stat["median"]


def mb(kib):
    return kib * 1024 / 1e6


def verdict(ok):
    return "pass" if ok else "**miss**"


def render(results):
    profile = results["profile"]
    info = results["machine"]
    main = results["main"]
    lines = [
        BEGIN_MARKER,
        "",
        f"Measured {info['date']} at commit `{info['commit']}` with profile `{profile['name']}` "
        f"({profile['runs']} runs per figure after a warm-up run; medians, min–max in brackets).",
        "",
        f"Machine: {info['nproc']} CPUs ({info['cpu']}), {info['memory']} RAM, Linux "
        f"{info['kernel']}, {info['rustc']}; load average {results['load_before']} before, "
        f"{results['load_after']} after.",
        "",
    ]
    # The load after includes the benchmark's own processes; the one before is other work.
    busiest = float(results["load_before"].split()[0])
    if busiest >= 0.5 * info["nproc"]:
        lines += [
            f"**The machine was busy when this started (1-minute load {busiest:.2f} on {info['nproc']} "
            "CPUs): wall times are inflated and the two-job speed-up is understated.**",
            "",
        ]
    lines += [
        f"Main corpus: {main['sessions']} sessions of {profile['main_minutes']} min "
        f"(groups {','.join(map(str, profile['main_groups']))}), {main['messages']:,} messages, "
        f"{main['file_bytes'] / 1e6:.1f} MB of files, {main['payload_bytes'] / 1e6:.1f} MB of "
        f"payloads, {main['decisions'] if main['decisions'] is not None else '?'} decisions. "
        "MB = 10^6 bytes.",
        "",
        "### Throughput (main corpus)",
        "",
        "| run | wall time | CPU time | messages/s | MB/s compressed | MB/s uncompressed | max RSS |",
        "|---|---|---|---|---|---|---|",
    ]
    names = {"scan": "bare scan (mcap `LinearReader`, CRCs checked)",
             "jobs1": "`tgm convert --jobs 1`", "jobs2": "`tgm convert --jobs 2`"}
    for key, name in names.items():
        wall = main[key]["wall_s"]
        lines.append(
            f"| {name} | {seconds(wall)} | {main[key]['cpu_s']['median']:.3f} s | "
            f"{rate(main['messages'], wall) / 1e6:.2f} M | {rate(main['file_bytes'], wall, 1e6):.1f} | "
            f"{rate(main['payload_bytes'], wall, 1e6):.1f} | "
            f"{mb(main[key]['max_rss_kib']['median']):.1f} MB |")
    if main["simulated_messages"] != main["messages"]:
        lines += ["", f"**Warning:** the simulator reported {main['simulated_messages']:,} messages, "
                  f"the bare scan counted {main['messages']:,}."]

    t_scan = main["scan"]["wall_s"]["median"]
    t1 = main["jobs1"]["wall_s"]["median"]
    t2 = main["jobs2"]["wall_s"]["median"]
    ratio = t1 / t_scan
    efficiency = t1 / (2 * t2)
    memory = results["memory"]
    peaks = {row["minutes"]: mb(row["max_rss_kib"]["median"]) for row in memory}
    shortest, longest = min(peaks), max(peaks)
    growth = peaks[longest] / peaks[shortest]
    lengths = results["lengths"]
    reference = next(row for row in lengths if row["key"] == profile["reference_length"])
    last = max(lengths, key=lambda row: row["key"])
    throughput_ratio = (rate(last["messages"], last["convert_s"])
                        / rate(reference["messages"], reference["convert_s"]))

    lines += [
        "",
        "### Targets",
        "",
        "| target | measured | result |",
        "|---|---|---|",
        f"| convert `--jobs 1` within {MAX_CONVERT_TO_SCAN:g}× the bare scan | "
        f"{t1:.3f} s / {t_scan:.3f} s = {ratio:.2f}× | {verdict(ratio <= MAX_CONVERT_TO_SCAN)} |",
        f"| parallel efficiency with 2 jobs ≥ {MIN_PARALLEL_EFFICIENCY:.0%} (t1 / (2·t2)) | "
        f"{t1:.3f} / (2 × {t2:.3f}) = {efficiency:.0%} | "
        f"{verdict(efficiency >= MIN_PARALLEL_EFFICIENCY)} |",
    ]
    for minutes in sorted(peaks):
        lines.append(f"| peak memory < {MAX_PEAK_MB:g} MB, {minutes}-min group of four | "
                     f"{peaks[minutes]:.1f} MB | {verdict(peaks[minutes] < MAX_PEAK_MB)} |")
    lines += [
        f"| {longest}-min peak within {MAX_MEMORY_GROWTH:g}× the {shortest}-min | "
        f"{peaks[longest]:.1f} / {peaks[shortest]:.1f} MB = {growth:.2f}× | "
        f"{verdict(growth <= MAX_MEMORY_GROWTH)} |",
        f"| time linear in session length: messages/s at {last['key']} min ≥ "
        f"{MIN_LENGTH_THROUGHPUT_RATIO:.0%} of {reference['key']} min | "
        f"{throughput_ratio:.0%} | {verdict(throughput_ratio >= MIN_LENGTH_THROUGHPUT_RATIO)} |",
    ]
    counts = results.get("instructions")
    if counts:
        short, long = results["instruction_lengths"]
        messages = {row["key"]: row["messages"] for row in lengths}
        per_message_short = counts["convert"] / messages[short]
        per_message_long = counts["convert_long"] / messages[long]
        instruction_ratio = per_message_short / per_message_long
        lines += [
            f"| time linear in session length, in instructions (load-independent): messages per "
            f"instruction at {long} min ≥ {MIN_LENGTH_THROUGHPUT_RATIO:.0%} of {short} min | "
            f"{instruction_ratio:.1%} | {verdict(instruction_ratio >= MIN_LENGTH_THROUGHPUT_RATIO)} |",
            f"| convert within {MAX_CONVERT_TO_SCAN:g}× the bare scan, in instructions "
            f"(load-independent, one {short}-min group-of-four session) | "
            f"{counts['convert'] / 1e6:,.0f} M / {counts['scan'] / 1e6:,.0f} M = "
            f"{counts['convert'] / counts['scan']:.3f}× | "
            f"{verdict(counts['convert'] / counts['scan'] <= MAX_CONVERT_TO_SCAN)} |",
        ]
    lines += [
        f"| convert `--jobs 1` within {GOAL_CONVERT_TO_SCAN:g}× the bare scan, main corpus "
        f"(issue 12) | {ratio:.2f}× | {verdict(ratio <= GOAL_CONVERT_TO_SCAN)} |",
    ]
    writers = results.get("writers")
    if writers and "python-compact" in writers:
        compact = writers["python-compact"]["convert_to_scan"]["median"]
        spaced = writers["spaced_to_compact"]["median"]
        lines += [
            f"| convert within {GOAL_CONVERT_TO_SCAN:g}× the bare scan, Python writer, compact "
            f"JSON (CPU time, median of paired rounds) | {compact:.2f}× | "
            f"{verdict(compact <= GOAL_CONVERT_TO_SCAN)} |",
            f"| convert of spaced JSON within {GOAL_SPACED_TO_COMPACT:g}× compact, Python writer "
            f"(CPU time, median of paired rounds) | {spaced:.2f}× | "
            f"{verdict(spaced <= GOAL_SPACED_TO_COMPACT)} |",
        ]
    lines += [
        "",
        f"Peak memory is the maximum resident set size reported by `{memory[0]['source']}` for "
        f"`tgm convert --jobs 1` of one session ({profile['memory_runs']} runs; median, min–max "
        "in the table below).",
        "",
        "### Peak memory (one group-of-four session, `--jobs 1`)",
        "",
        "| session | messages | max RSS | bare scan max RSS |",
        "|---|---|---|---|",
    ]
    for row in memory:
        rss = row["max_rss_kib"]
        lines.append(f"| {row['minutes']} min | {row['messages']:,} | {mb(rss['median']):.1f} MB "
                     f"({mb(rss['min']):.1f}–{mb(rss['max']):.1f}) | "
                     f"{mb(row['scan_rss_kib']):.1f} MB |")

    xs = [row["key"] for row in lengths]
    ys = [row["convert_s"]["median"] for row in lengths]
    intercept, slope, r_squared = linear_fit(xs, ys)
    lines += [
        "",
        "### Growth with session length (group of four, `--jobs 1`)",
        "",
        "| minutes | messages | bare scan | convert | convert / scan | messages/s | ms per minute |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in lengths:
        convert = row["convert_s"]
        lines.append(
            f"| {row['key']} | {row['messages']:,} | {seconds(row['scan_s'])} | {seconds(convert)} | "
            f"{convert['median'] / row['scan_s']['median']:.2f}× | "
            f"{rate(row['messages'], convert) / 1e6:.2f} M | "
            f"{1000 * convert['median'] / row['key']:.1f} |")
    lines += [
        "",
        f"Least-squares fit: convert time = {intercept:.3f} s + {1000 * slope:.1f} ms × minutes, "
        f"R² = {r_squared:.4f}.",
        "",
        f"### Growth with group size ({profile['size_minutes']}-min sessions, `--jobs 1`)",
        "",
        "| people | messages | decisions | bare scan | convert | convert / scan | messages/s "
        "| µs per message | ms per decision |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in results["sizes"]:
        convert = row["convert_s"]
        per_decision = (f"{1000 * convert['median'] / row['decisions']:.2f}"
                        if row["decisions"] else "?")
        lines.append(
            f"| {row['key']} | {row['messages']:,} | {row['decisions'] or '?'} | "
            f"{seconds(row['scan_s'])} | {seconds(convert)} | "
            f"{convert['median'] / row['scan_s']['median']:.2f}× | "
            f"{rate(row['messages'], convert) / 1e6:.2f} M | "
            f"{1e6 * convert['median'] / row['messages']:.3f} | {per_decision} |")

    lines += render_writers(results, profile)

    mixed = results.get("mixed")
    if mixed:
        t1, t2 = mixed["jobs1"], mixed["jobs2"]
        longest = results["mixed_minutes"]
        lines += [
            "",
            "### Parallel scaling with sessions of mixed length (no target)",
            "",
            f"The main corpus plus the {longest}-minute group of four: {mixed['sessions']} "
            f"sessions, one of them {longest // profile['main_minutes']}× as long as the others "
            "(`tgm convert` starts the largest files first).",
            "",
            "| `--jobs 1` | `--jobs 2` | efficiency t1 / (2·t2) |",
            "|---|---|---|",
            f"| {seconds(t1)} | {seconds(t2)} | {t1['median'] / (2 * t2['median']):.0%} |",
        ]

    if counts:
        short, long = results["instruction_lengths"]
        messages = {row["key"]: row["messages"] for row in lengths}
        lines += [
            "",
            "### Instructions (valgrind callgrind; group-of-four sessions of the length series)",
            "",
            "Independent of the machine's load, unlike the times above.",
            "",
            "| run | instructions | per message | ratio to the bare scan |",
            "|---|---|---|---|",
            f"| bare scan, {short} min | {counts['scan'] / 1e6:,.0f} M | "
            f"{counts['scan'] / messages[short]:,.0f} | 1 |",
            f"| `tgm convert --jobs 1`, {short} min | {counts['convert'] / 1e6:,.0f} M | "
            f"{counts['convert'] / messages[short]:,.0f} | "
            f"{counts['convert'] / counts['scan']:.2f}× |",
            f"| `tgm convert --jobs 1`, {long} min | {counts['convert_long'] / 1e6:,.0f} M | "
            f"{counts['convert_long'] / messages[long]:,.0f} | |",
        ]

    if results.get("shards"):
        lines += ["", "### Sharded conversion and merge (main corpus; issue 15)", "",
                  *render_shards(results["shards"], main)]

    readers = results["readers"]
    lines += [
        "",
        "### mcap 0.26 readers on the main corpus (bare scan, no decoding)",
        "",
        "| reader | checks chunk CRCs | wall time | messages/s |",
        "|---|---|---|---|",
    ]
    for name, row in readers.items():
        lines.append(f"| `{name}` | {'yes' if row['checks_chunk_crcs'] else 'no'} | "
                     f"{seconds(row['wall_s'])} | {rate(row['messages'], row['wall_s']) / 1e6:.2f} M |")
    lines += render_audio(results)
    lines += render_ros(results.get("ros"))
    lines += ["", END_MARKER]
    return "\n".join(lines) + "\n"


def render_writers(results, profile):
    """The section on writers and layouts (issue 12)."""
    writers = results.get("writers")
    if not writers:
        return []
    sizes = profile["writer_sizes"]
    lines = [
        "",
        f"### Writers and JSON layouts ({profile['size_minutes']}-min sessions of "
        f"{' and '.join(map(str, sizes))} people, `--jobs 1`)",
        "",
        "The sessions of the group-size series, and the same content rewritten by Python's `mcap` "
        "writer (`bench/python_writer.py`: every JSON payload through `json.loads` and "
        "`json.dumps`, the library's default chunking). CPU time (user + sys) in rounds that run "
        "every corpus once; ratios are taken within a round, then the median. Instructions "
        f"(callgrind) are of the {sizes[-1]}-person session alone.",
        "",
    ]
    if results.get("writers_missing"):
        lines += [f"**Only tgm's writer was measured: {results['writers_missing']}.**", ""]
    lines += [
        "| writer and layout | messages | payload MB | file MB | bare scan CPU | convert CPU "
        "| convert / scan | instructions: scan | convert | convert / scan |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, label in WRITERS.items():
        row = writers.get(name)
        if not row:
            continue
        counts = row["instructions"]
        if counts:
            instructions = (f"{counts['scan'] / 1e6:,.0f} M | {counts['convert'] / 1e6:,.0f} M | "
                            f"{counts['convert'] / counts['scan']:.3f}×")
        else:
            instructions = "— | — | —"
        lines.append(
            f"| {label} | {row['messages']:,} | {row['payload_bytes'] / 1e6:.1f} | "
            f"{row['file_bytes'] / 1e6:.1f} | {seconds(row['scan_cpu_s'])} | "
            f"{seconds(row['convert_cpu_s'])} | {row['convert_to_scan']['median']:.2f}× | "
            f"{instructions} |")
    if "spaced_to_compact" in writers:
        spaced = writers["spaced_to_compact"]
        lines += ["", f"Convert CPU, spaced / compact (Python writer): {spaced['median']:.2f}× "
                      f"({spaced['min']:.2f}–{spaced['max']:.2f})."]
        compact = writers["python-compact"]["instructions"]
        spaced_counts = writers["python-spaced"]["instructions"]
        if compact and spaced_counts:
            lines[-1] += (f" In instructions: {spaced_counts['convert'] / 1e6:,.0f} M / "
                          f"{compact['convert'] / 1e6:,.0f} M = "
                          f"{spaced_counts['convert'] / compact['convert']:.3f}×.")
    return lines


def render_audio(results):
    """The section on raw audio (issue 16), or nothing for results measured before it."""
    rows = results.get("audio")
    if not rows:
        return []
    short, long = rows[0], rows[-1]
    slowest = min(row["real_time_per_microphone"]["median"] for row in rows)
    growth = long["max_rss_kib"]["median"] / short["max_rss_kib"]["median"]
    lines = [
        "",
        f"### Raw audio extraction (`tgm audio`, {short['microphones']} close-talk microphones at "
        f"{short['sample_rate'] // 1000} kHz, one core)",
        "",
        "Energy, YIN pitch and voice activity every 10 ms, written as the tab-separated table "
        "(to a file, as a pipe would take it). Real time per microphone = seconds of audio × "
        "microphones / CPU seconds (user + sys); the files are 16-bit WAV written by "
        "`bench/bench.py` (three wearers taking turns, each heard by the others' microphones "
        "16 dB down, over a -60 dBFS noise floor).",
        "",
        "| session | audio | wall time | CPU time | × real time per microphone | max RSS |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        speed = row["real_time_per_microphone"]
        rss = row["max_rss_kib"]
        lines.append(
            f"| {row['minutes']} min × {row['microphones']} | "
            f"{row['seconds'] * row['microphones'] / 60:.0f} min | {seconds(row['wall_s'])} | "
            f"{seconds(row['cpu_s'])} | {speed['median']:.0f}× ({speed['min']:.0f}–"
            f"{speed['max']:.0f}) | {mb(rss['median']):.1f} MB |")
    lines += [
        "",
        "| target | measured | result |",
        "|---|---|---|",
        f"| extraction ≥ {GOAL_AUDIO_REAL_TIME:g}× real time per microphone on one core "
        f"(slowest median) | {slowest:.0f}× | {verdict(slowest >= GOAL_AUDIO_REAL_TIME)} |",
        f"| memory flat in session length: {long['minutes']}-min peak within "
        f"{MAX_MEMORY_GROWTH:g}× the {short['minutes']}-min | "
        f"{mb(long['max_rss_kib']['median']):.1f} / {mb(short['max_rss_kib']['median']):.1f} MB "
        f"= {growth:.2f}× | {verdict(growth <= MAX_MEMORY_GROWTH)} |",
    ]
    return lines + render_raw_convert(results)


def render_raw_convert(results):
    """`tgm convert` from raw audio, or nothing for results measured before it."""
    rows = results.get("raw_convert")
    if not rows:
        return []
    lines = [
        "",
        "### Converting from raw audio (`tgm convert --jobs 1`, a triad simulated with "
        "`--raw-audio wav`)",
        "",
        "The whole pipeline from three 16 kHz WAV files through the map `tgm simulate` writes "
        "beside them: extraction, the merge with the recording's events, frames, features, "
        "labels and the dataset. Real time per microphone = seconds of audio × 3 / CPU seconds.",
        "",
        "| session | wall time | CPU time | × real time per microphone | max RSS |",
        "|---|---|---|---|---|",
    ]
    for row in rows:
        speed = row["real_time_per_microphone"]
        lines.append(
            f"| {row['minutes']} min × {row['microphones']} | {seconds(row['wall_s'])} | "
            f"{seconds(row['cpu_s'])} | {speed['median']:.0f}× ({speed['min']:.0f}–"
            f"{speed['max']:.0f}) | {mb(row['max_rss_kib']['median']):.1f} MB |")
    short, long = rows[0], rows[-1]
    growth = long["max_rss_kib"]["median"] / short["max_rss_kib"]["median"]
    lines += [
        "",
        f"Peak memory {mb(long['max_rss_kib']['median']):.1f} MB at {long['minutes']} min against "
        f"{mb(short['max_rss_kib']['median']):.1f} MB at {short['minutes']} min ({growth:.2f}×).",
    ]
    return lines


def render_audio_only(results):
    """The report of `--only audio`: the machine, then the audio section."""
    info = results["machine"]
    lines = [
        f"Measured {info['date']} at commit `{info['commit']}` with profile "
        f"`{results['profile']['name']}`, `--only audio` ({results['profile']['runs']} runs per "
        "figure after a warm-up run; medians, min–max in brackets).",
        "",
        f"Machine: {info['nproc']} CPUs ({info['cpu']}), {info['memory']} RAM, Linux "
        f"{info['kernel']}, {info['rustc']}; load average {results['load_before']} before, "
        f"{results['load_after']} after.",
    ]
    return "\n".join(lines + render_audio(results)) + "\n"


DEFAULT_DOCUMENT = """# Benchmarks

Produced by `make bench` (`bench/bench.py`); see the notes below the generated section.

{section}
"""


def write_report(path, section):
    """Replaces the generated section of `path`, keeping the hand-written text around it."""
    if path.exists():
        text = path.read_text()
        begin = text.find(BEGIN_MARKER)
        end = text.find(END_MARKER)
        if begin >= 0 and end > begin:
            text = text[:begin] + section.rstrip("\n") + text[end + len(END_MARKER):]
        else:
            text = text.rstrip("\n") + "\n\n" + section
    else:
        text = DEFAULT_DOCUMENT.format(section=section.rstrip("\n"))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


# ---------------------------------------------------------------------------------------------


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer runs, shorter sessions")
    parser.add_argument("--runs", type=int, help="runs per figure (default 5, quick 3)")
    parser.add_argument("--no-build", action="store_true",
                        help="no cargo build: measure target/bench/bin/ (or copy target/release/)")
    parser.add_argument("--out", type=pathlib.Path,
                        help="report file (default BENCHMARKS.md, quick: target/bench/...)")
    parser.add_argument("--from-results", type=pathlib.Path,
                        help="measure nothing: render the report from a results.json")
    parser.add_argument("--only", choices=["audio", "main", "live", "ros"],
                        help="measure one section alone (report: target/bench/BENCHMARKS.audio.md)")
    args = parser.parse_args()

    if args.from_results:
        results = json.loads(args.from_results.read_text())
        out = args.out or (TARGET / "bench" / "BENCHMARKS.quick.md"
                           if results["profile"]["name"] == "quick" else ROOT / "BENCHMARKS.md")
        write_report(out, render(results))
        print(f"wrote {out}")
        return

    name = "quick" if args.quick else "full"
    profile = dict(PROFILES[name], name=name)
    if args.runs:
        profile["runs"] = max(1, args.runs)
    if args.only == "audio":
        measure_audio_only(profile, args)
        return
    if args.only == "main":
        measure_main_only(profile, args)
        return
    if args.only == "live":
        measure_live_only(args)
        return
    if args.only == "ros":
        measure_ros_only(profile, args)
        return
    out = args.out or (TARGET / "bench" / "BENCHMARKS.quick.md" if args.quick
                       else ROOT / "BENCHMARKS.md")
    try:
        build(args.no_build)
        version, source_hash = simulator_fingerprint()
        fingerprint = [version, source_hash]
        load_before = " ".join(pathlib.Path("/proc/loadavg").read_text().split()[:3])
        main_corpus = corpus("main", profile["main_groups"], profile["main_minutes"], MAIN_SEED,
                             fingerprint)
        length_corpora = [(minutes, corpus(f"length-g4-m{minutes}", [4], minutes, LENGTH_SEED,
                                           fingerprint)) for minutes in profile["lengths"]]
        size_corpora = [(size, corpus(f"size-g{size}", [size], profile["size_minutes"], SIZE_SEED,
                                      fingerprint)) for size in profile["sizes"]]
        by_size = dict(size_corpora)
        writers, writers_missing = writer_corpora(
            [by_size[size] for size in profile["writer_sizes"]])
        with tempfile.TemporaryDirectory(prefix="tgm-bench-") as scratch:
            converter = Converter(pathlib.Path(scratch))
            results = {"profile": profile, "tgm_version": version}
            results["main"] = measure_main(profile, main_corpus, converter)
            results["shards"] = measure_shards(profile, main_corpus["files"], pathlib.Path(scratch))
            results["readers"] = measure_readers(profile, main_corpus)
            by_length = dict(length_corpora)
            results["memory"] = []
            for minutes in profile["memory_lengths"]:
                files = by_length[minutes]["files"]
                print(f"peak memory: {minutes}-min group of four", flush=True)
                row = peak_memory(files, 1, converter, profile["memory_runs"])
                row["minutes"] = minutes
                row["messages"] = bare_scan(files)["report"]["messages"]
                row["scan_rss_kib"] = max_rss_kib(bare_scan_command(files))
                results["memory"].append(row)
            results["lengths"] = measure_series("length", length_corpora, profile, converter)
            results["sizes"] = measure_series("group size", size_corpora, profile, converter)
            results["writers"] = measure_writers(profile, writers, converter)
            results["writers_missing"] = writers_missing
            longest = profile["lengths"][-1]
            results["mixed"] = measure_mixed(
                profile, main_corpus["files"] + by_length[longest]["files"], converter)
            results["mixed_minutes"] = longest
            short, long = profile["instruction_lengths"]
            by_length = dict(length_corpora)
            results["instructions"] = instruction_counts(by_length[short]["files"],
                                                         by_length[long]["files"], converter)
            results["instruction_lengths"] = [short, long]
            results["audio"] = measure_audio(profile)
            results["raw_convert"] = measure_raw_convert(profile, fingerprint,
                                                         pathlib.Path(scratch))
            results["ros"] = measure_ros(profile, fingerprint, pathlib.Path(scratch))
        results["load_before"] = load_before
        results["load_after"] = " ".join(pathlib.Path("/proc/loadavg").read_text().split()[:3])
        results["machine"] = machine()
    except (BenchError, subprocess.CalledProcessError) as error:
        sys.exit(f"bench: {error}")

    raw = TARGET / "bench" / ("results.quick.json" if args.quick else "results.json")
    raw.parent.mkdir(parents=True, exist_ok=True)
    raw.write_text(json.dumps(results, indent=1, default=str))
    section = render(results)
    write_report(out, section)
    print(section)
    print(f"wrote {out} and {raw}")


def measure_main_only(profile, args):
    """`--only main`: throughput and the two-job speed-up on the main corpus alone (a few
    minutes rather than the whole run), never written into BENCHMARKS.md."""
    out = args.out or TARGET / "bench" / "BENCHMARKS.main.md"
    try:
        build(args.no_build)
        version, source_hash = simulator_fingerprint()
        load_before = " ".join(pathlib.Path("/proc/loadavg").read_text().split()[:3])
        main_corpus = corpus("main", profile["main_groups"], profile["main_minutes"], MAIN_SEED,
                             [version, source_hash])
        with tempfile.TemporaryDirectory(prefix="tgm-bench-") as scratch:
            main = measure_main(profile, main_corpus, Converter(pathlib.Path(scratch)))
            shards = measure_shards(profile, main_corpus["files"], pathlib.Path(scratch))
        load_after = " ".join(pathlib.Path("/proc/loadavg").read_text().split()[:3])
        info = machine()
    except (BenchError, subprocess.CalledProcessError) as error:
        sys.exit(f"bench: {error}")
    t_scan, t1, t2 = (main[key]["wall_s"]["median"] for key in ("scan", "jobs1", "jobs2"))
    wall = lambda key: seconds(main[key]["wall_s"])
    lines = [
        f"Measured {info['date']} at commit `{info['commit']}` with profile `{profile['name']}`, "
        f"`--only main` ({profile['runs']} interleaved rounds after a warm-up; medians, min–max "
        "in brackets).",
        "",
        f"Machine: {info['nproc']} CPUs ({info['cpu']}), {info['memory']} RAM, Linux "
        f"{info['kernel']}, {info['rustc']}; load average {load_before} before, {load_after} "
        "after.",
        "",
        f"Main corpus: {main['sessions']} sessions of {profile['main_minutes']} min, "
        f"{main['messages']:,} messages.",
        "",
        "| run | wall time | CPU time |",
        "|---|---|---|",
        f"| bare scan | {wall('scan')} | {main['scan']['cpu_s']['median']:.3f} s |",
        f"| `tgm convert --jobs 1` | {wall('jobs1')} | {main['jobs1']['cpu_s']['median']:.3f} s |",
        f"| `tgm convert --jobs 2` | {wall('jobs2')} | {main['jobs2']['cpu_s']['median']:.3f} s |",
        "",
        f"convert `--jobs 1` / scan = {t1 / t_scan:.2f}× (target ≤ {MAX_CONVERT_TO_SCAN:g}×: "
        f"{verdict(t1 / t_scan <= MAX_CONVERT_TO_SCAN)}); parallel efficiency t1 / (2·t2) = "
        f"{t1:.3f} / (2 × {t2:.3f}) = {t1 / (2 * t2):.1%} (target ≥ "
        f"{MIN_PARALLEL_EFFICIENCY:.0%}: {verdict(t1 / (2 * t2) >= MIN_PARALLEL_EFFICIENCY)}).",
    ]
    lines += ["", *render_shards(shards, main)]
    report = "\n".join(lines) + "\n"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(report)
    print(report)
    print(f"wrote {out}")


def render_shards(shards, main, corpus_sessions=10_000, workers=100):
    """The sharded conversion's figures, and a paper estimate of a large corpus from the measured
    per-session cost (one job's CPU time per session)."""
    sessions = shards["sessions"]
    lines = [
        "`convert --shard K/N` then `tgm merge`:",
        "",
        "| shards | shards' wall time | merge wall time | merge share of the wall time | "
        "shards' CPU time | merge CPU time | merge share of the work (CPU) | sessions/s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    shares = []
    for count in (1, 2):
        row = shards[f"shards{count}"]
        shard_s, merge_s = row["shards_s"]["median"], row["merge_s"]["median"]
        cpu = row.get("shards_cpu_s")
        merge_cpu = row["merge_cpu_s"]["median"]
        if cpu:
            share = merge_cpu / (cpu["median"] + merge_cpu)
            shares.append(share)
            work = f"{seconds(cpu)} | {seconds(row['merge_cpu_s'])} | {share:.1%}"
        else:
            work = "– | – | –"
        lines.append(
            f"| {count} (`--jobs {2 // count}` each) | {seconds(row['shards_s'])} | "
            f"{seconds(row['merge_s'])} | {merge_s / (shard_s + merge_s):.1%} | {work} | "
            f"{sessions / (shard_s + merge_s):.1f} |")
    per_session = main["jobs1"]["cpu_s"]["median"] / sessions
    merge_per_session = shards["shards1"]["merge_cpu_s"]["median"] / sessions
    map_hours = corpus_sessions / workers * per_session / 3600
    merge_hours = corpus_sessions * merge_per_session / 3600
    lines += [
        "",
        "The work is CPU time (user + sys): on a batch engine the shards' work is spread over "
        "the workers and the merge's is not, so the merge's share of the CPU is what it adds to "
        "the whole job; its share of one machine's wall time is larger, because the shards use "
        "both cores there and the merge mostly one."
        + (f" Merge goal ≤ 10 % of the conversion work: {max(shares):.1%} at most, "
           f"{verdict(max(shares) <= 0.10)}." if shares else ""),
        "",
        f"Paper estimate for {corpus_sessions:,} sessions "
        f"like these on {workers} workers: {per_session:.3f} CPU-s per session (one job) gives "
        f"{map_hours * 60:.1f} min of map step per worker; the one merge, at "
        f"{merge_per_session * 1000:.1f} CPU-ms per session, {merge_hours * 60:.1f} min, serial "
        "(it reads every part once more to label it).",
    ]
    return lines


def follow_while_written(source, destination, layout):
    """`tgm replay --follow` of `destination` while tests/python/live_writer.py writes `source`
    into it in real time. Per decision line, two latencies in ms, to the moment the line was
    read: from the wall-clock moment its log time came at the writer, and from the moment the
    message was in the file (later, in chunks: a message is written with its chunk)."""
    writer = subprocess.Popen(
        [sys.executable, str(ROOT / "tests/python/live_writer.py"), str(source), str(destination),
         layout, "60", "--growth"], stdout=subprocess.PIPE, text=True)
    replay = subprocess.Popen(
        [str(TGM), "replay", str(destination), "--follow", "--json", "--speed", "1",
         "--idle-timeout", "10"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    # The writer's lines are read on a thread of their own, so its pipe never fills and blocks it.
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        written = pool.submit(lambda: [json.loads(line) for line in writer.stdout])
        timed = [(time.time(), json.loads(line)) for line in replay.stdout]
        replay.wait()
        writer_lines = written.result()
    writer.wait()
    if replay.returncode != 0 or writer.returncode != 0:
        raise BenchError(f"replay --follow of a {layout} file: exit {replay.returncode}")
    start, growth = writer_lines[0], writer_lines[1:]
    latencies = []
    for read_at, line in timed:
        if line.get("kind") != "decision":
            continue
        due = start["wall_start"] + (line["log_time"] - start["log_start"]) / 1e9
        readable = next(g["readable_at"] for g in growth if g["through"] >= line["log_time"])
        latencies.append(((read_at - due) * 1e3, (read_at - max(due, readable)) * 1e3))
    return latencies


def measure_live_only(args):
    """`--only live`: the latency of `tgm replay --follow` on the three bundled fixtures written
    in real time by Python's `mcap` writer, unchunked and in 2 KiB chunks (the three files of a
    layout at once: a minute of real time per layout)."""
    out = args.out or TARGET / "bench" / "BENCHMARKS.live.md"
    try:
        build(args.no_build)
        load_before = " ".join(pathlib.Path("/proc/loadavg").read_text().split()[:3])
        latencies = {}
        with tempfile.TemporaryDirectory(prefix="tgm-bench-") as scratch:
            for layout in ("unchunked", "2048"):
                print(f"live: three fixtures written {layout}, followed", flush=True)
                with concurrent.futures.ThreadPoolExecutor(3) as pool:
                    runs = pool.map(
                        lambda name: follow_while_written(
                            ROOT / "fixtures" / f"{name}.mcap",
                            pathlib.Path(scratch) / f"{name}-{layout}.mcap", layout),
                        ("dyad", "triad", "group4"))
                    latencies[layout] = [value for run in runs for value in run]
        load_after = " ".join(pathlib.Path("/proc/loadavg").read_text().split()[:3])
        info = machine()
    except (BenchError, subprocess.CalledProcessError, OSError, ValueError) as error:
        sys.exit(f"bench: {error}")
    lines = [
        f"Measured {info['date']} at commit `{info['commit']}`, `--only live`: the release "
        "binary's `tgm replay --follow --speed 1` on the three bundled fixtures, each written in "
        "real time by Python's `mcap` writer (tests/python/live_writer.py); latency to the moment "
        "a decision's line was read, from the moment its log time came at the writer, and from "
        "the moment its message was in the file (in chunks, when its chunk was written out).",
        "",
        f"Machine: {info['nproc']} CPUs ({info['cpu']}); load average {load_before} before, "
        f"{load_after} after.",
        "",
        "| layout | decisions | from the log time: median | worst | from the message in the file: "
        "median | worst | goal: within one frame (100 ms) of the message |",
        "|---|---|---|---|---|---|---|",
    ]
    for layout, values in latencies.items():
        from_log = sorted(value[0] for value in values)
        from_file = sorted(value[1] for value in values)
        name = "unchunked" if layout == "unchunked" else f"chunks of {int(layout) // 1024} KiB"
        lines.append(
            f"| {name} | {len(values)} | {statistics.median(from_log):.0f} ms | "
            f"{from_log[-1]:.0f} ms | {statistics.median(from_file):.0f} ms | "
            f"{from_file[-1]:.0f} ms | {verdict(from_file[-1] <= 100)} |")
    report = "\n".join(lines) + "\n"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(report)
    print(report)
    print(f"wrote {out}")


ROS_SEED = 3001
ROS_REWRITE = ROOT / "tests" / "python" / "ros_rewrite.py"
RIG_MAP = ROOT / "tests" / "data" / "rig.toml"
ROS4HRI_MAP = ROOT / "maps" / "ros4hri.toml"
# The same session as each rig records it, in the order the report lists them.
ROS_FLAVOURS = {
    "ros2": ("ROS 2 (CDR), `tests/data/rig.toml`", "mcap_ros2"),
    "ros4hri": ("ROS 2 as ROS4HRI publishes it, `--map ros4hri` + the rig's events", "mcap_ros2"),
    "ros1": ("ROS 1, `tests/data/rig.toml`", "mcap_ros1"),
}


def ros_corpus(flavour, source):
    """`source`'s one session rewritten by tests/python/ros_rewrite.py FLAVOUR, cached per key:
    the source file, the script, and the versions of the packages that read and write it (the
    flavour's writer package, `mcap` and `zstandard` under it)."""
    module = ROS_FLAVOURS[flavour][1]
    package = {"mcap_ros2": "mcap-ros2-support", "mcap_ros1": "mcap-ros1-support"}[module]
    digest = hashlib.sha256()
    digest.update(json.dumps([flavour, str(source.relative_to(CORPUS_ROOT)),
                              package_versions(package, "mcap", "zstandard")]).encode())
    digest.update(ROS_REWRITE.read_bytes())
    folder = CORPUS_ROOT / f"ros-{flavour}-{digest.hexdigest()[:16]}"
    target = folder / source.name
    if not (folder / "done").exists():
        print(f"rewriting {source.name} as {flavour} (tests/python/ros_rewrite.py)", flush=True)
        staging = folder.with_name(folder.name + ".partial")
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir(parents=True)
        checked(run_timed([sys.executable, str(ROS_REWRITE), flavour, str(source),
                           str(staging / source.name)]), f"ros_rewrite.py {flavour}")
        (staging / "done").write_text("")
        shutil.rmtree(folder, ignore_errors=True)
        staging.rename(folder)
        for stale in CORPUS_ROOT.glob(f"ros-{flavour}-*"):
            if stale != folder and stale.is_dir():
                shutil.rmtree(stale, ignore_errors=True)
    return target


def measure_ros(profile, fingerprint, scratch):
    """One simulated triad as tgm writes it (JSON) and as three rigs record it, converted in
    paired rounds (CPU time, user + sys), then instruction counts of each (issue 13)."""
    missing = [module for module in {module for _, module in ROS_FLAVOURS.values()}
               if importlib.util.find_spec(module) is None]
    if missing:
        print(f"skipping the ROS recordings: {', '.join(sorted(missing))} not installed", flush=True)
        return {"missing": f"Python module(s) {', '.join(sorted(missing))} not installed"}
    minutes = profile["size_minutes"]
    source = corpus("ros-source-g3", [3], minutes, ROS_SEED, fingerprint)["files"][0]
    ros4hri_map = scratch / "ros4hri-rig.toml"
    rig = RIG_MAP.read_text()
    ros4hri_map.write_text(ROS4HRI_MAP.read_text() + "\n" + rig[rig.index("[decision_point]"):])
    out = scratch / "ros-dataset"
    recordings = {"json": (source, [])}
    for flavour in ROS_FLAVOURS:
        map_file = ros4hri_map if flavour == "ros4hri" else RIG_MAP
        recordings[flavour] = (ros_corpus(flavour, source), ["--map", str(map_file)])

    def command(name):
        path, extra = recordings[name]
        return [str(TGM), "-q", "convert", str(path), "--out", str(out), "--jobs", "1",
                "--force", *extra]

    def convert(name):
        shutil.rmtree(out, ignore_errors=True)
        return checked(run_timed(command(name)), f"tgm convert ({name})")

    print(f"ros: warm-up + {profile['runs']} rounds of {', '.join(recordings)}", flush=True)
    rounds = {name: [] for name in recordings}
    decisions = {}
    for name in recordings:
        convert(name)
        manifest = json.loads((out / "manifest.json").read_text())
        decisions[name] = manifest["inputs"][0]["decisions"]
    for _ in range(profile["runs"]):
        for name in recordings:
            rounds[name].append(convert(name)["cpu_s"])
    result = {"minutes": minutes, "recordings": {}}
    for name, (path, _) in recordings.items():
        report = bare_scan([path])["report"]
        instructions = None
        if shutil.which("valgrind"):
            shutil.rmtree(out, ignore_errors=True)
            print(f"callgrind: convert {name}", flush=True)
            with tempfile.TemporaryDirectory() as calls:
                run = checked(run_timed(["valgrind", "--tool=callgrind",
                                         f"--callgrind-out-file={calls}/callgrind.out",
                                         *command(name)]), f"callgrind convert {name}")
            match = re.search(r"Collected : (\d+)", run["stderr"])
            instructions = int(match.group(1)) if match else None
        result["recordings"][name] = {
            "messages": report["messages"],
            "file_bytes": report["file_bytes"],
            "payload_bytes": report["payload_bytes"],
            "decisions": decisions[name],
            "convert_cpu_s": summary(rounds[name]),
            "to_json": summary([own / json_cpu for own, json_cpu in
                                zip(rounds[name], rounds["json"])]),
            "instructions": instructions,
        }
    return result


def render_ros(ros):
    """The section on ROS recordings against tgm's JSON (issue 13)."""
    if not ros:
        return []
    lines = ["", "### ROS recordings through a topic map (issue 13)", ""]
    if "missing" in ros:
        return lines + [f"Not measured: {ros['missing']}."]
    recordings = ros["recordings"]
    json_row = recordings["json"]
    lines += [
        f"One simulated triad of {ros['minutes']} min, as `tgm simulate` writes it (the contract's "
        "JSON) and as three rigs record it (rewritten by `tests/python/ros_rewrite.py` with "
        "Foxglove's writers), converted with `--jobs 1` in paired rounds (CPU time, user + sys; "
        "ratios taken within a round). Every conversion gives the same decisions "
        f"({json_row['decisions']}). A rig publishes more, smaller messages than the contract: "
        "a voice's speaking flag and its features are two messages where the contract has one, "
        "and each head its own pose where the contract has one message for all heads.",
        "",
        "| recording | messages | payload MB | convert CPU | to JSON | instructions | "
        "per message |",
        "|---|---|---|---|---|---|---|",
    ]
    names = {"json": "tgm JSON (`tgm simulate`)",
             **{flavour: label for flavour, (label, _) in ROS_FLAVOURS.items()}}
    for name, row in recordings.items():
        instructions = row["instructions"]
        counted = (f"{instructions / 1e6:,.0f} M | {instructions / row['messages']:,.0f}"
                   if instructions else "– | –")
        lines.append(
            f"| {names[name]} | {row['messages']:,} | {row['payload_bytes'] / 1e6:.1f} | "
            f"{seconds(row['convert_cpu_s'])} | {row['to_json']['median']:.2f}× | {counted} |")
    ros2 = recordings["ros2"]
    per_message = None
    if ros2["instructions"] and json_row["instructions"]:
        per_message = ((ros2["instructions"] / ros2["messages"])
                       / (json_row["instructions"] / json_row["messages"]))
    lines += [
        "",
        "| target | measured | verdict |",
        "|---|---|---|",
        f"| ROS 2 convert no slower than JSON convert of the same session (CPU time) | "
        f"{ros2['to_json']['median']:.2f}× | {verdict(ros2['to_json']['median'] <= 1.0)} |",
    ]
    if per_message is not None:
        lines.append(
            f"| ROS 2 convert per message no slower than JSON per message (instructions) | "
            f"{per_message:.2f}× | {verdict(per_message <= 1.0)} |")
    return lines


def measure_ros_only(profile, args):
    """`--only ros`: the ROS section alone, into target/bench/BENCHMARKS.ros.md."""
    out = args.out or TARGET / "bench" / "BENCHMARKS.ros.md"
    try:
        build(args.no_build)
        version, source_hash = simulator_fingerprint()
        load_before = " ".join(pathlib.Path("/proc/loadavg").read_text().split()[:3])
        with tempfile.TemporaryDirectory(prefix="tgm-bench-") as scratch:
            ros = measure_ros(profile, [version, source_hash], pathlib.Path(scratch))
        info = machine()
    except (BenchError, subprocess.CalledProcessError) as error:
        sys.exit(f"bench: {error}")
    raw = TARGET / "bench" / "results.ros.json"
    raw.parent.mkdir(parents=True, exist_ok=True)
    raw.write_text(json.dumps(ros, indent=1, default=str))
    load_after = " ".join(pathlib.Path("/proc/loadavg").read_text().split()[:3])
    report = "\n".join([
        f"Measured {info['date']} at commit `{info['commit']}`, `--only ros` "
        f"({profile['runs']} rounds after a warm-up; medians). Machine: {info['nproc']} CPUs, "
        f"load average {load_before} before, {load_after} after.",
        *render_ros(ros), ""])
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(report)
    print(report)
    print(f"wrote {out} and {raw}")


def measure_audio_only(profile, args):
    """`--only audio`: the raw-audio section alone, never written into BENCHMARKS.md."""
    out = args.out or TARGET / "bench" / "BENCHMARKS.audio.md"
    try:
        build(args.no_build)
        results = {"profile": profile,
                   "load_before": " ".join(pathlib.Path("/proc/loadavg").read_text().split()[:3])}
        results["audio"] = measure_audio(profile)
        version, source_hash = simulator_fingerprint()
        with tempfile.TemporaryDirectory(prefix="tgm-bench-") as scratch:
            results["raw_convert"] = measure_raw_convert(profile, [version, source_hash],
                                                         pathlib.Path(scratch))
        results["load_after"] = " ".join(pathlib.Path("/proc/loadavg").read_text().split()[:3])
        results["machine"] = machine()
    except (BenchError, subprocess.CalledProcessError) as error:
        sys.exit(f"bench: {error}")
    raw = TARGET / "bench" / "results.audio.json"
    raw.parent.mkdir(parents=True, exist_ok=True)
    raw.write_text(json.dumps(results, indent=1, default=str))
    report = render_audio_only(results)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(report)
    print(report)
    print(f"wrote {out} and {raw}")


if __name__ == "__main__":
    main()
