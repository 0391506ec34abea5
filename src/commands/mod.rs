//! One file per subcommand. Each has clap `Args` and a `run` that returns an [`Outcome`]
//! (or an error, which `main` turns into exit code 1).
//!
//! [`Outcome`]: tgm::status::Outcome

use serde::Serialize;

/// The exit-code table every `--help` ends with (the README's, and `tgm::status`'s).
macro_rules! exit_codes {
    () => {
        "Exit codes:
  0  clean: every input read whole, every message used
  3  finished with data loss: messages skipped or sessions left out (inspect, convert,
     merge), each reported with file, topic and log time; a file ending early (audio)
  1  failed: the command could not do its job (nothing half-written is left behind)
  2  usage: the command line was wrong"
    };
}

/// A path as printed for a person: control characters in its name escaped.
pub fn shown(path: &std::path::Path) -> String {
    tgm::record::diagnostics::escape(&path.display().to_string()).into_owned()
}

/// A `--json` document: `format` (`tgm-<output>/<version>`, the version bumped on any change a
/// reader must know about) first, then the document's own fields. README.md's "JSON outputs"
/// lists every one.
#[derive(Serialize)]
pub struct Versioned<'a, T: Serialize> {
    pub format: &'static str,
    #[serde(flatten)]
    pub body: &'a T,
}

impl<'a, T: Serialize> Versioned<'a, T> {
    pub fn new(format: &'static str, body: &'a T) -> Versioned<'a, T> {
        Versioned { format, body }
    }
}

pub mod annotate;
pub mod arguments;
pub mod audio;
pub mod convert;
pub mod export;
pub mod import;
pub mod inspect;
pub mod merge;
pub mod overlay;
pub mod replay;
pub mod report;
pub mod simulate;
pub mod split;
pub mod stats;
