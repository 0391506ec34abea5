//! `tgm convert INPUT... --out DATASET`: the main job.
//!
//! With no inputs at all it is the demo: the simulator writes the bundled good sessions (the
//! committed `fixtures/*.mcap`, byte for byte) into `tgm-demo-recordings/` and they are converted
//! into `tgm-demo-dataset/` (replacing an earlier demo output, which came from the same sessions).
//! The binary needs no source tree for it, so the README's first command needs no arguments.

use super::arguments;
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use tgm::convert::shard::{convert_shard, share, ShardReport};
use tgm::convert::{convert, find_inputs, ConvertOptions, ConvertReport, ProgressHooks};
use tgm::dataset::manifest::InputStatus;
use tgm::dataset::part::Shard;
use tgm::record::diagnostics::escape;
use tgm::record::topic_map::TopicMap;
use tgm::status::Outcome;
use tgm::storage::Location;

/// Where the no-argument demo writes its recordings, and its dataset.
const DEMO_RECORDINGS: &str = "tgm-demo-recordings";
const DEMO_OUTPUT: &str = "tgm-demo-dataset";

pub const AFTER_HELP: &str = concat!(
    "Examples:
  tgm convert                                   # the demo: bundled sessions -> ./tgm-demo-dataset
  tgm convert recordings/ -o dataset            # every .mcap under recordings/, searched recursively
  tgm convert a.mcap b.mcap -o dataset --jobs 2 --strict
  tgm convert recordings/ -o dataset --force --decision-points speech --min-pause 1.5
  tgm convert bags/ -o dataset --map rig.toml        # ROS 2 / ROS 1 recordings through a topic map
  tgm convert recordings/ --shard 2/8 --parts parts  # shard 2 of 8 -> parts/part-2-of-8 (tgm merge)
  tgm convert s3://lab/recordings/ -o s3://lab/dataset/  # object storage (README: Object storage)

",
    exit_codes!()
);

#[derive(clap::Args)]
#[command(group = clap::ArgGroup::new("destination").args(["out", "parts"]))]
pub struct Args {
    /// Recordings (.mcap) or folders to search recursively, or s3://bucket/prefix/ (every .mcap
    /// object under it) or s3://bucket/key.mcap. None: the demo (the bundled sessions, written
    /// to ./tgm-demo-recordings and converted into ./tgm-demo-dataset).
    #[arg(requires = "destination", value_parser = arguments::LocationParser)]
    inputs: Vec<Location>,
    /// The dataset folder to write, or s3://bucket/prefix/ (required when inputs are given,
    /// unless --shard).
    #[arg(long, short, value_name = "DATASET", conflicts_with = "parts",
          value_parser = arguments::LocationParser)]
    out: Option<Location>,
    /// Convert only shard K of N (counting from 0) of the inputs, unlabelled, into a part for
    /// `tgm merge`: every shard lists the same inputs and takes its own share of them.
    #[arg(long, value_name = "K/N", requires_all = ["parts", "inputs"],
          conflicts_with_all = ["rule", "pitch_threshold"])]
    shard: Option<Shard>,
    /// With --shard: the folder (or s3:// prefix) the part goes into, as part-K-of-N.
    #[arg(long, value_name = "DIR", requires = "shard", value_parser = arguments::LocationParser)]
    parts: Option<Location>,
    /// Sessions converted at once, 1 to 256 (default: all cores).
    #[arg(long, short, value_name = "N",
          value_parser = clap::value_parser!(u16).range(1..=arguments::MAX_JOBS))]
    jobs: Option<u16>,
    /// Replace an existing dataset (with --shard: an existing part of the same shard).
    #[arg(long)]
    force: bool,
    /// Leave out any session that lost data (by default it is kept and the loss reported).
    #[arg(long)]
    strict: bool,
    /// The labels (with --shard none: `tgm merge` labels the parts).
    #[command(flatten)]
    labels: arguments::LabelArgs,
    #[command(flatten)]
    pipeline: arguments::PipelineArgs,
    /// The folder (or s3:// prefix) the manifest's input paths are relative to (default: the
    /// deepest folder holding every input), so the same inputs mounted elsewhere give the same
    /// bytes.
    #[arg(long, value_name = "DIR", value_parser = arguments::LocationParser)]
    input_root: Option<Location>,
    /// Read the recordings through a topic map (TOML): ROS 2 / ROS 1 bags, or any recording of
    /// the rig's own message types (README: Topic maps).
    #[arg(long, value_name = "MAP.toml")]
    map: Option<PathBuf>,
    /// Print the summary as JSON (the manifest; with --shard, the part's part.json) on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> Result<Outcome> {
    let jobs = args.jobs.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        usize::from,
    );
    bound_polars_threads(jobs);
    let demo = args.inputs.is_empty();
    let input_paths = if demo {
        let dir = PathBuf::from(DEMO_RECORDINGS);
        tgm::simulate::fixtures::write_good(&dir)
            .with_context(|| format!("writing the demo recordings into {}", dir.display()))?
            .into_iter()
            .map(Location::Local)
            .collect()
    } else {
        args.inputs.clone()
    };
    // Clap makes `--out` required whenever inputs are given.
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Location::Local(PathBuf::from(DEMO_OUTPUT)));
    let inputs = find_inputs(&input_paths, args.input_root.as_ref())?;
    let map = match &args.map {
        Some(path) => Some(Arc::new(TopicMap::read(path)?)),
        None => None,
    };
    let options = ConvertOptions {
        config: args.pipeline.config(),
        rule: args.labels.rule,
        threshold: args.labels.threshold(),
        jobs,
        strict: args.strict,
        replace: args.force || (demo && args.out.is_none()),
        map,
    };

    let sessions = match args.shard {
        Some(shard) => share(&inputs, shard).len(),
        None => inputs.len(),
    };
    let bar = progress_bar(sessions as u64);
    let messages = AtomicU64::new(0);
    let on_messages = |count: u64| {
        let total = messages.fetch_add(count, Ordering::Relaxed) + count;
        bar.set_message(format!("{} messages", human_count(total)));
    };
    let on_session = |entry: &tgm::dataset::manifest::InputEntry| {
        bar.inc(1);
        if entry.status == InputStatus::Skipped {
            bar.println(format!("skipped {}", escape(&entry.path)));
        }
    };
    let hooks = ProgressHooks {
        messages: &on_messages,
        session_done: &on_session,
    };
    if let (Some(shard), Some(parts)) = (args.shard, &args.parts) {
        let report = convert_shard(&inputs, shard, parts, &options, &hooks)
            .with_context(|| format!("converting shard {shard} into {parts}"))?;
        bar.finish_and_clear();
        if args.json {
            println!("{}", serde_json::to_string_pretty(&report.part)?);
        } else {
            print_part_summary(&report, inputs.len(), messages.load(Ordering::Relaxed));
        }
        return Ok(report.outcome);
    }
    let report = convert(&inputs, &out, &options, &hooks)
        .with_context(|| format!("converting into {out}"))?;
    bar.finish_and_clear();
    if report.decisions() == 0 && report.converted().next().is_some() {
        // Said only now: a map without a [decision_point] table is right for recordings that
        // carry tgm.DecisionPoint messages (as `tgm simulate --raw-audio` writes them).
        let hint = match options.map.as_deref() {
            Some(map) => map
                .without_decision_points()
                .unwrap_or_else(|| "does the map name the rig's decision messages?".to_string()),
            None => "the recordings have no tgm.DecisionPoint messages".to_string(),
        };
        tracing::warn!("no session has a decision point, so the dataset has no graphs: {hint}");
    } else {
        // One such session among others loses nothing it had, so it is no data loss (exit 0),
        // but a batch of many would hide it in the summary's figures.
        for entry in report.converted().filter(|entry| entry.decisions == 0) {
            tracing::warn!(
                "{}: no decision point in the session, so it adds no graph to the dataset",
                escape(&entry.path)
            );
        }
    }

    if args.json {
        println!("{}", serde_json::to_string_pretty(&report.manifest)?);
    } else {
        print_summary(&report, &out, Some(messages.load(Ordering::Relaxed)));
    }
    Ok(report.outcome)
}

/// `--jobs` bounds the threads of the dataset card's polars queries too. polars sizes its pool
/// once, when it first runs, from `POLARS_MAX_THREADS` or else to every core; with fewer jobs
/// than cores its idle workers spin and switch (some 2,000 context switches, 6 ms of CPU for one
/// session's card here) for no gain in wall time on the card's small queries, and a batch job
/// given one core by its scheduler should not use more. A value the user set is kept.
fn bound_polars_threads(jobs: usize) {
    if std::env::var_os("POLARS_MAX_THREADS").is_none() {
        // Sound because no other thread exists yet: this is the command's first step, and
        // nothing before it (argument parsing, the log subscriber) starts one.
        std::env::set_var("POLARS_MAX_THREADS", jobs.to_string());
    }
}

/// What a shard wrote: its share of the batch, and where the part went.
fn print_part_summary(report: &ShardReport, batch: usize, messages: u64) {
    let part = &report.part;
    let converted = part
        .inputs
        .iter()
        .filter(|input| input.tables.is_some())
        .count();
    let decisions: u64 = part.inputs.iter().map(|input| input.entry.decisions).sum();
    println!(
        "shard {}: {} of the batch's {batch} input(s); converted {converted} session(s), \
         {decisions} decision(s), {messages} message(s) into {} (unlabelled: tgm merge labels)",
        part.shard,
        part.inputs.len(),
        super::shown_location(&report.destination)
    );
    for input in &part.inputs {
        let entry = &input.entry;
        match &entry.skip_reason {
            None => println!(
                "  {}  session {}  {} people  {} decisions{}",
                escape(&entry.path),
                escape(entry.session_id.as_deref().unwrap_or("?")),
                entry.group_size.unwrap_or(0),
                entry.decisions,
                diagnostics_note(entry)
            ),
            Some(reason) => println!("  {}: skipped: {}", escape(&entry.path), escape(reason)),
        }
    }
}

fn progress_bar(sessions: u64) -> ProgressBar {
    let target = if std::io::stderr().is_terminal() {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let bar = ProgressBar::with_draw_target(Some(sessions), target);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} sessions {pos}/{len} [{bar:30}] {msg} ({per_sec}, eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    bar
}

fn human_count(count: u64) -> String {
    match count {
        0..=9_999 => count.to_string(),
        10_000..=9_999_999 => format!("{:.1}k", count as f64 / 1e3),
        _ => format!("{:.2}M", count as f64 / 1e6),
    }
}

/// What a dataset holds; `messages` replayed, when they were replayed by this run (not merge's).
pub fn print_summary(report: &ConvertReport, out: &Location, messages: Option<u64>) {
    let converted: Vec<_> = report.converted().collect();
    let skipped: Vec<_> = report.skipped().collect();
    let messages = messages.map_or(String::new(), |count| format!(", {count} message(s)"));
    println!(
        "converted {} session(s), {} decision(s){messages} into {}",
        converted.len(),
        report.decisions(),
        super::shown_location(out)
    );
    for input in &converted {
        println!(
            "  {}  session {}  {} people  {} decisions{}",
            escape(&input.path),
            escape(input.session_id.as_deref().unwrap_or("?")),
            input.group_size.unwrap_or(0),
            input.decisions,
            diagnostics_note(input)
        );
    }
    if !skipped.is_empty() {
        println!("skipped {} session(s):", skipped.len());
        for input in &skipped {
            println!(
                "  {}: {}",
                escape(&input.path),
                escape(input.skip_reason.as_deref().unwrap_or("unknown reason"))
            );
        }
    }
    if let Some(labels) = &report.manifest.labels {
        match labels.theta {
            Some(theta) => println!(
                "labels: rule {}, theta {theta} ({})",
                labels.rule, labels.theta_source
            ),
            None => println!(
                "labels: rule {}, no voiced node rows: no pitch is high",
                labels.rule
            ),
        }
    }
    for output in &report.manifest.outputs {
        match output.rows {
            Some(rows) => println!("  {}: {rows} rows", output.file),
            None => println!("  {}", output.file),
        }
    }
}

fn diagnostics_note(input: &tgm::dataset::manifest::InputEntry) -> String {
    if input.diagnostics.is_empty() {
        return String::new();
    }
    let kinds: Vec<String> = input
        .diagnostics
        .iter()
        .map(|summary| format!("{} x{}", summary.kind, summary.count))
        .collect();
    format!("  diagnostics: {}", kinds.join(", "))
}
