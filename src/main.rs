//! The `tgm` binary: parses the command line, runs one command, and turns its outcome into the
//! exit code. This is the only place that decides exit codes (the model is in `tgm::status`).

use clap::{Parser, Subcommand};
use std::process::ExitCode;
use tgm::status::{EXIT_FAILED, EXIT_USAGE};

mod commands;

/// Turn recordings of robot-moderated group conversations into TGM graph datasets.
#[derive(Parser)]
#[command(name = "tgm", version, about, propagate_version = true)]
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
    Simulate(commands::simulate::Args),
    /// Describe recordings: session, streams, decisions, diagnostics.
    Inspect(commands::inspect::Args),
    /// Convert recordings into a Parquet graph dataset.
    Convert(commands::convert::Args),
    /// Relabel a finished dataset in place.
    Annotate(commands::annotate::Args),
    /// Export a dataset to another layout.
    #[command(subcommand)]
    Export(commands::export::Command),
    /// Import a dataset from another layout.
    #[command(subcommand)]
    Import(commands::import::Command),
    /// Assign sessions to splits and compute normalisation statistics.
    Split(commands::split::Args),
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
    let cli = match Cli::try_parse() {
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
        Command::Annotate(args) => commands::annotate::run(args),
        Command::Export(command) => commands::export::run(command),
        Command::Import(command) => commands::import::run(command),
        Command::Split(args) => commands::split::run(args),
    };
    match result {
        Ok(outcome) => ExitCode::from(outcome.exit_code() as u8),
        Err(error) => {
            tracing::error!("{error:#}");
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
    let filter = tracing_subscriber::EnvFilter::try_from_env("TGM_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .without_time()
        .init();
}
