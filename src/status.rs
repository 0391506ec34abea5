//! The status model: how an outcome becomes an exit code.
//!
//! - `0` clean: every input was read whole and every message was used.
//! - `3` finished with data loss: the command completed, but at least one message was skipped
//!   (bad value, bad chunk, truncated file, …) or at least one session was left out. Every such loss
//!   is reported as a diagnostic naming the file, the topic and the log time.
//! - `1` failed: the command could not do its job (unreadable input, refusing to overwrite, I/O).
//! - `2` usage: the command line was wrong (clap reports these itself).
//!
//! Only `main()` turns an [`Outcome`] into a process exit code.

/// What a command achieved, as far as the exit code is concerned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Outcome {
    /// Everything was read and used.
    Clean,
    /// Finished, but some messages were skipped or some sessions left out (all reported).
    DataLoss,
}

impl Outcome {
    pub fn exit_code(self) -> i32 {
        match self {
            Outcome::Clean => 0,
            Outcome::DataLoss => 3,
        }
    }

    /// The worse of two outcomes.
    pub fn and(self, other: Outcome) -> Outcome {
        self.max(other)
    }
}

/// Exit code for a command that failed outright.
pub const EXIT_FAILED: i32 = 1;
/// Exit code for a wrong command line.
pub const EXIT_USAGE: i32 = 2;
