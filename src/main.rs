//! The `tgm` binary: parses the command line, runs one command, and turns its outcome into the
//! exit code. This is the only place that decides exit codes (the model is in `tgm::status`).

use clap::{Parser, Subcommand};
use std::io::IsTerminal;
use std::process::ExitCode;
use tgm::record::diagnostics::escape;
use tgm::status::{EXIT_FAILED, EXIT_USAGE};
use tracing_subscriber::field::MakeExt;

#[macro_use]
mod commands;

const AFTER_HELP: &str = concat!(
    "Examples:
  tgm convert                                   # the demo: bundled sessions -> ./tgm-demo-dataset
  tgm simulate -o sims --groups 2,3,4 --minutes 10
  tgm inspect sims/sim-s0-g2.mcap
  tgm convert sims -o dataset --jobs 2
  tgm convert sims --shard 0/2 --parts parts && tgm convert sims --shard 1/2 --parts parts
  tgm merge parts -o dataset
  tgm annotate dataset --rule paper-literal
  tgm export legacy dataset -o legacy-csv --variant who
  tgm split dataset --scheme paper --seed 1
  tgm stats dataset
  tgm replay sims/sim-s0-g3.mcap --speed 1

`tgm COMMAND --help` describes each command, with its examples.

",
    exit_codes!()
);

/// Turn recordings of robot-moderated group conversations into TGM graph datasets.
#[derive(Parser)]
#[command(name = "tgm", version, about, propagate_version = true, after_help = AFTER_HELP)]
struct Cli {
    /// More log output on stderr (-v debug, -vv trace).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    /// Only errors on stderr.
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Write simulated MCAP sessions (and their ground truth).
    #[command(after_help = commands::simulate::AFTER_HELP)]
    Simulate(commands::simulate::Args),
    /// Describe recordings: session, streams, decisions, diagnostics.
    #[command(after_help = commands::inspect::AFTER_HELP)]
    Inspect(commands::inspect::Args),
    /// Convert recordings into a Parquet graph dataset.
    #[command(
        after_help = commands::convert::AFTER_HELP,
        override_usage = "tgm convert [OPTIONS] <INPUTS>... --out <DATASET>\n       \
                          tgm convert [OPTIONS] <INPUTS>... --shard <K/N> --parts <DIR>\n       \
                          tgm convert [OPTIONS]  (the demo)"
    )]
    Convert(commands::convert::Args),
    /// Merge the parts of a sharded conversion (convert --shard) into one dataset.
    #[command(after_help = commands::merge::AFTER_HELP)]
    Merge(commands::merge::Args),
    /// Relabel a finished dataset in place.
    #[command(after_help = commands::annotate::AFTER_HELP)]
    Annotate(commands::annotate::Args),
    /// Export a dataset to another layout.
    #[command(subcommand)]
    Export(commands::export::Command),
    /// Import a dataset from another layout.
    #[command(subcommand)]
    Import(commands::import::Command),
    /// Assign sessions to splits and compute normalisation statistics.
    #[command(after_help = commands::split::AFTER_HELP)]
    Split(commands::split::Args),
    /// Dataset statistics: labels per group size and session, features, theta, diagnostics.
    #[command(after_help = commands::stats::AFTER_HELP)]
    Stats(commands::stats::Args),
    /// A self-contained HTML page of a dataset or a recording: what the pipeline computed, drawn.
    #[command(after_help = commands::report::AFTER_HELP)]
    Report(commands::report::Args),
    /// Each recording with the pipeline's results as topics of their own, for Foxglove.
    #[command(after_help = commands::overlay::AFTER_HELP)]
    Overlay(commands::overlay::Args),
    /// Replay a recording (or follow one being written) decision by decision, as a robot would.
    #[command(after_help = commands::replay::AFTER_HELP)]
    Replay(commands::replay::Args),
    /// Energy, F0 and voice activity, every 10 ms, from close-talk microphones' WAV files.
    #[command(after_help = commands::audio::AFTER_HELP)]
    Audio(commands::audio::Args),
}

fn main() -> ExitCode {
    // Output piped into `head` and the like should end the process quietly, as it does for other
    // Unix tools, rather than make `println!` panic on a closed pipe.
    #[cfg(unix)]
    // SAFETY: called first thing in main, before any other thread exists; restores the default
    // action of one signal.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let parsed = Cli::try_parse().and_then(|cli| match &cli.command {
        // A rule between options that clap cannot state is still a usage error.
        Command::Split(args) => args.check().map(|()| cli),
        Command::Audio(args) => args.check().map(|()| cli),
        _ => Ok(cli),
    });
    let cli = match parsed {
        Ok(cli) => cli,
        Err(error) => {
            let code = if error.use_stderr() { EXIT_USAGE } else { 0 };
            let _ = error.print();
            return ExitCode::from(code as u8);
        }
    };
    init_logging(cli.verbose, cli.quiet);
    let result = match cli.command {
        Command::Simulate(args) => commands::simulate::run(args),
        Command::Inspect(args) => commands::inspect::run(args),
        Command::Convert(args) => commands::convert::run(args),
        Command::Merge(args) => commands::merge::run(args),
        Command::Annotate(args) => commands::annotate::run(args),
        Command::Export(command) => commands::export::run(command),
        Command::Import(command) => commands::import::run(command),
        Command::Split(args) => commands::split::run(args),
        Command::Stats(args) => commands::stats::run(args),
        Command::Report(args) => commands::report::run(args),
        Command::Overlay(args) => commands::overlay::run(args),
        Command::Replay(args) => commands::replay::run(args),
        Command::Audio(args) => commands::audio::run(args),
    };
    match result {
        Ok(outcome) => ExitCode::from(outcome.exit_code() as u8),
        Err(error) => {
            // Straight to stderr, not through the log: `-q` or `TGM_LOG=off` silence the log,
            // never the reason a command failed.
            eprintln!("error: {error:#}");
            ExitCode::from(EXIT_FAILED as u8)
        }
    }
}

fn init_logging(verbose: u8, quiet: bool) {
    let level = match (quiet, verbose) {
        (true, _) => "error",
        (false, 0) => "info",
        (false, 1) => "debug",
        (false, _) => "trace",
    };
    // The HTTP stack under object storage logs every connection at debug level, and more at
    // trace: `-v` and `-vv` are for tgm's own messages (TGM_LOG can still ask for those).
    let directives = match level {
        "debug" | "trace" => format!("{level},hyper=info,hyper_util=info,reqwest=info,h2=info"),
        _ => level.to_string(),
    };
    let filter = tracing_subscriber::EnvFilter::try_from_env("TGM_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(directives));
    // Colour only for a person at a terminal who has not asked for none (https://no-color.org).
    let colour = std::io::stderr().is_terminal()
        && std::env::var_os("NO_COLOR").is_none_or(|value| value.is_empty());
    // Messages carry file names, session ids and topics from the recordings: their control
    // characters are escaped, so a log line is one line and cannot drive the terminal.
    let fields = tracing_subscriber::fmt::format::debug_fn(|writer, field, value| {
        let text = format!("{value:?}");
        if field.name() == "message" {
            write!(writer, "{}", escape(&text))
        } else {
            write!(writer, "{}={}", field.name(), escape(&text))
        }
    })
    .delimited(" ");
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(colour)
        .fmt_fields(fields)
        .with_target(false)
        .without_time()
        .init();
}
