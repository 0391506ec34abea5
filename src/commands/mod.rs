//! One file per subcommand. Each has clap `Args` and a `run` that returns an [`Outcome`]
//! (or an error, which `main` turns into exit code 1).
//!
//! [`Outcome`]: tgm::status::Outcome

pub mod annotate;
pub mod convert;
pub mod export;
pub mod import;
pub mod inspect;
pub mod simulate;
pub mod split;
