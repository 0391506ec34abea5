//! Value parsers and limits shared by the commands' options: a value out of range is a usage
//! error (exit 2) whose message states the valid range, as the option's `--help` does.

/// `--jobs`: more workers than this only adds threads that wait (sessions are the unit of work).
pub const MAX_JOBS: i64 = 256;

/// `--frame-rate` in Hz. The top is the contract's audio rate: a shorter frame holds no audio
/// message of its own.
pub const FRAME_RATE_HZ: (f64, f64) = (0.1, 100.0);

/// `--head-pose-staleness` and `--min-pause`, in seconds.
pub const SECONDS: (f64, f64) = (0.0, 60.0);

/// Simulated session length and mean topic length, in minutes: more than 0, at most a day.
pub const MAX_MINUTES: f64 = 1440.0;

/// `tgm audio --f0-min` and `--f0-max`, Hz: the ranges `tgm::audio::ExtractionConfig::validate`
/// accepts.
pub const F0_MIN_HZ: (f64, f64) = (20.0, 1000.0);
pub const F0_MAX_HZ: (f64, f64) = (40.0, 2000.0);

fn number(text: &str) -> Result<f64, String> {
    let value: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("{text:?} is not a number"))?;
    if value.is_finite() {
        Ok(value)
    } else {
        Err(format!("{text} is not a finite number"))
    }
}

fn within(text: &str, (low, high): (f64, f64), unit: &str) -> Result<f64, String> {
    let value = number(text)?;
    if (low..=high).contains(&value) {
        Ok(value)
    } else {
        Err(format!("must be from {low} to {high} {unit}, not {text}"))
    }
}

/// Any finite number (`NaN` and infinities are refused).
pub fn finite(text: &str) -> Result<f64, String> {
    number(text)
}

pub fn frame_rate(text: &str) -> Result<f64, String> {
    within(text, FRAME_RATE_HZ, "Hz")
}

pub fn seconds(text: &str) -> Result<f64, String> {
    within(text, SECONDS, "s")
}

pub fn f0_min(text: &str) -> Result<f64, String> {
    within(text, F0_MIN_HZ, "Hz")
}

pub fn f0_max(text: &str) -> Result<f64, String> {
    within(text, F0_MAX_HZ, "Hz")
}

/// More than 0 and at most [`MAX_MINUTES`].
pub fn minutes(text: &str) -> Result<f64, String> {
    let value = number(text)?;
    if value > 0.0 && value <= MAX_MINUTES {
        Ok(value)
    } else {
        Err(format!(
            "must be more than 0 and at most {MAX_MINUTES} minutes, not {text}"
        ))
    }
}

/// How decisions are labelled: `tgm convert`, `tgm merge`, and the commands that label a
/// recording they replay (`tgm report`, `tgm overlay`).
#[derive(clap::Args, Debug, Clone)]
pub struct LabelArgs {
    /// The annotation rule.
    #[arg(long, value_enum, default_value_t = tgm::annotate::Rule::BrainstormV1)]
    pub rule: tgm::annotate::Rule,
    /// Pitch threshold theta, any finite number (default: the mean `pitch_mean` of the node rows
    /// labelled together: the dataset's, or the one recording's).
    #[arg(long, allow_hyphen_values = true, value_name = "THETA", value_parser = finite)]
    pub pitch_threshold: Option<f64>,
}

impl LabelArgs {
    pub fn threshold(&self) -> tgm::dataset::relabel::Threshold {
        use tgm::dataset::relabel::Threshold;
        self.pitch_threshold
            .map_or(Threshold::DatasetMean, Threshold::Given)
    }
}

/// What a replay of a recording computes: the frame grid, decision points and staleness
/// (contract sections 2–3), for every command that replays recordings.
#[derive(clap::Args, Debug, Clone)]
pub struct PipelineArgs {
    /// Where decision points come from.
    #[arg(long, value_enum, default_value_t = tgm::config::DecisionSource::Logged)]
    pub decision_points: tgm::config::DecisionSource,
    /// Frames per second of the frame grid, 0.1 to 100.
    #[arg(long, default_value_t = 10.0, value_name = "HZ", value_parser = frame_rate)]
    pub frame_rate: f64,
    /// Seconds after which a head pose counts as not tracked, 0 to 60.
    #[arg(long, default_value_t = 0.5, value_name = "SECONDS", value_parser = seconds)]
    pub head_pose_staleness: f64,
    /// Seconds of pause before a new speaker makes a speech-derived decision point, 0 to 60.
    #[arg(long, default_value_t = 1.0, value_name = "SECONDS", value_parser = seconds)]
    pub min_pause: f64,
}

impl PipelineArgs {
    pub fn config(&self) -> tgm::config::PipelineConfig {
        tgm::config::PipelineConfig {
            frame_rate: self.frame_rate,
            head_pose_staleness: self.head_pose_staleness,
            decision_points: self.decision_points,
            min_pause: self.min_pause,
        }
    }
}

/// What a command that replays recordings one by one needs besides the pipeline's options: the
/// topic map they are read through (`tgm report` of a recording, `tgm overlay`).
#[derive(clap::Args, Debug, Clone)]
pub struct ReplayArgs {
    /// Read the recordings through a topic map (TOML), as `tgm convert --map` does.
    #[arg(long, value_name = "MAP.toml")]
    pub map: Option<std::path::PathBuf>,
    #[command(flatten)]
    pub labels: LabelArgs,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
}

impl ReplayArgs {
    /// The topic map, read once for all the recordings.
    pub fn read_map(
        &self,
    ) -> anyhow::Result<Option<std::sync::Arc<tgm::record::topic_map::TopicMap>>> {
        self.map
            .as_deref()
            .map(|path| {
                Ok(std::sync::Arc::new(tgm::record::topic_map::TopicMap::read(
                    path,
                )?))
            })
            .transpose()
    }
}

/// Open `given` (an MCAP file, or a rosbag2 folder: its MCAP file), through `map` if there is
/// one, checked against the recording first. Returns the file opened and the recording.
pub fn open_recording(
    given: &std::path::Path,
    map: Option<&std::sync::Arc<tgm::record::topic_map::TopicMap>>,
) -> anyhow::Result<(std::path::PathBuf, tgm::record::Recording)> {
    use anyhow::Context;
    use tgm::record::{rosbag2, Recording};
    let path = if rosbag2::is_bag(given) {
        rosbag2::recording_of(given).map_err(anyhow::Error::msg)?
    } else {
        given.to_path_buf()
    };
    let opened = match map {
        Some(map) => {
            map.check(&path)?;
            Recording::open_mapped(&path, std::sync::Arc::clone(map))
        }
        None => Recording::open(&path),
    };
    let recording = opened.with_context(|| format!("opening {}", super::shown(&path)))?;
    Ok((path, recording))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_include_their_ends_and_refuse_the_rest() {
        assert_eq!(frame_rate("0.1"), Ok(0.1));
        assert_eq!(frame_rate("100"), Ok(100.0));
        for bad in ["0", "1e9", "NaN", "inf", "-10", "ten", ""] {
            assert!(frame_rate(bad).is_err(), "{bad:?}");
        }
        assert_eq!(seconds("0"), Ok(0.0));
        assert_eq!(seconds("60"), Ok(60.0));
        assert!(seconds("-0.5").is_err());
        assert!(seconds("60.5").is_err());
        assert_eq!(minutes("1440"), Ok(1440.0));
        for bad in ["0", "-1", "1441", "NaN"] {
            assert!(minutes(bad).is_err(), "{bad:?}");
        }
        assert_eq!(f0_min("20"), Ok(20.0));
        assert_eq!(f0_max("2000"), Ok(2000.0));
        for bad in ["19.9", "1001", "NaN"] {
            assert!(f0_min(bad).is_err(), "{bad:?}");
        }
        assert!(f0_max("39").is_err());
        assert_eq!(finite("-3.5"), Ok(-3.5));
        for bad in ["NaN", "-inf", "infinity", "x"] {
            assert!(finite(bad).is_err(), "{bad:?}");
        }
    }
}

/// A command-line place: a local path (any bytes, as a path may have), `file:///path` or
/// `s3://bucket/prefix/`.
#[derive(Clone)]
pub struct LocationParser;

impl clap::builder::TypedValueParser for LocationParser {
    type Value = tgm::storage::Location;

    fn parse_ref(
        &self,
        command: &clap::Command,
        _argument: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> Result<tgm::storage::Location, clap::Error> {
        tgm::storage::Location::parse(value).map_err(|problem| {
            let value = value.to_string_lossy();
            let message = format!("invalid value '{value}': {problem}\n");
            clap::Error::raw(clap::error::ErrorKind::ValueValidation, message).with_cmd(command)
        })
    }
}
