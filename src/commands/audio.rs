//! `tgm audio`: the audio features `tgm` computes from close-talk microphones (one WAV or FLAC file per
//! microphone, on one clock), hop by hop, so a researcher can check them against another tool
//! before converting raw-audio sessions.
//!
//! What a file gets wrong is a counted diagnostic naming it (README.md, "tgm audio"): a file
//! that ends before the others or before its own header says is a loss (exit 3), since hops stop
//! where the first file ends, and so are samples that are not finite numbers (read as 0);
//! clipped samples, digital silence, channels left unread and files too short for one hop are
//! notices. What makes the files unusable together (a sample rate that differs, or that cannot
//! carry the F0 range, a file that is not a WAV or FLAC file) is an error naming the file.

use super::{arguments, shown, Versioned};
use anyhow::{bail, Result};
use serde::Serialize;
use std::io::Write;
use std::path::PathBuf;
use tgm::audio::pcm::{AudioFile, WavInfo};
use tgm::audio::{ExtractionConfig, Extractor, Hop};
use tgm::status::Outcome;

/// The version of the `--json` line format.
const FORMAT: &str = "tgm-audio/1";

/// Samples read per file between two rounds of extraction.
const BLOCK: usize = 4096;

pub const AFTER_HELP: &str = concat!(
    "Examples:
  tgm audio mic-a.wav mic-b.wav mic-c.wav       # time, then energy, pitch, speaking per file
  tgm audio --json mic-*.wav > features.jsonl   # JSON Lines (tgm-audio/1): header, hops, summary
  tgm audio --f0-min 75 --f0-max 400 mic-a.wav  # a narrower F0 search range
  tgm audio --config extraction.json mic-*.wav  # every parameter, as a header's configuration

",
    exit_codes!()
);

#[derive(clap::Args)]
pub struct Args {
    /// WAV files (FLAC for a `.flac` name), one microphone each (channel 0), all at the same
    /// sample rate and starting at
    /// the same instant.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Lowest F0 searched, Hz (from 20 to 1000).
    #[arg(long, default_value_t = 60.0, value_name = "HZ", value_parser = arguments::f0_min)]
    f0_min: f64,
    /// Highest F0 searched, Hz (from 40 to 2000, above --f0-min, at most a quarter of the sample
    /// rate).
    #[arg(long, default_value_t = 500.0, value_name = "HZ", value_parser = arguments::f0_max)]
    f0_max: f64,
    /// The extraction's configuration, every parameter, as JSON: the `configuration` of a
    /// `--json` header (an earlier run's, edited). Not with --f0-min or --f0-max.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["f0_min", "f0_max"])]
    config: Option<PathBuf>,
    /// JSON Lines: a header (`configuration`, `files`), one line per hop (`time`, and `energy`,
    /// `pitch`, `speaking` with one entry per file), a summary (`hops`, `diagnostics`,
    /// `outcome`), each with `format` and `record`, instead of a tab-separated table.
    #[arg(long)]
    json: bool,
}

impl Args {
    /// What the parser cannot check option by option: F0 range's ends in order.
    pub fn check(&self) -> Result<(), clap::Error> {
        if self.f0_min >= self.f0_max {
            return Err(clap::Error::raw(
                clap::error::ErrorKind::ArgumentConflict,
                format!(
                    "--f0-min ({}) must be below --f0-max ({})\n",
                    self.f0_min, self.f0_max
                ),
            ));
        }
        Ok(())
    }
}

/// One counted problem of one file.
#[derive(Debug, Serialize)]
struct Diagnostic {
    kind: &'static str,
    /// `loss` (part of the recording is not analysed: exit 3) or `notice`.
    severity: &'static str,
    file: String,
    count: u64,
    detail: String,
}

#[derive(Serialize)]
struct FileInfo {
    path: String,
    sample_rate: u32,
    channels: u16,
    sample_format: String,
    frames: u64,
    duration_s: f64,
}

#[derive(Serialize)]
struct Header<'a> {
    record: &'static str,
    configuration: &'a ExtractionConfig,
    sample_rate: u32,
    files: Vec<FileInfo>,
}

#[derive(Serialize)]
struct Summary<'a> {
    record: &'static str,
    hops: u64,
    diagnostics: &'a [Diagnostic],
    outcome: &'static str,
}

/// The configuration: from `--config`, checked, or the defaults with the F0 range given.
fn configuration(args: &Args) -> Result<ExtractionConfig> {
    let Some(path) = &args.config else {
        return Ok(ExtractionConfig {
            f0_min: args.f0_min,
            f0_max: args.f0_max,
            ..ExtractionConfig::default()
        });
    };
    let text = std::fs::read_to_string(path)
        .map_err(|error| anyhow::anyhow!("{}: {error}", shown(path)))?;
    let config: ExtractionConfig = serde_json::from_str(&text).map_err(|error| {
        anyhow::anyhow!("{}: not an extraction configuration: {error}", shown(path))
    })?;
    config
        .validate()
        .map_err(|problem| anyhow::anyhow!("{}: {problem}", shown(path)))?;
    Ok(config)
}

pub fn run(args: Args) -> Result<Outcome> {
    let config = configuration(&args)?;
    let mut streams = Vec::with_capacity(args.files.len());
    let mut infos: Vec<WavInfo> = Vec::with_capacity(args.files.len());
    for file in &args.files {
        let stream = AudioFile::open(file, 0)
            .map_err(|error| anyhow::anyhow!("{}: {error}", shown(file)))?;
        let info = stream.info();
        if let Err(problem) = config.validate_for(info.sample_rate) {
            bail!("{}: {problem}", shown(file));
        }
        infos.push(info);
        streams.push(stream);
    }
    let sample_rate = infos[0].sample_rate;
    for (file, info) in args.files.iter().zip(&infos) {
        if info.sample_rate != sample_rate {
            bail!(
                "{} is sampled at {} Hz, {} at {sample_rate} Hz: the microphones must share one \
                 clock (resample one of them first)",
                shown(file),
                info.sample_rate,
                shown(&args.files[0])
            );
        }
    }
    let names: Vec<String> = args.files.iter().map(|file| shown(file)).collect();
    let seconds = |frames: u64| frames as f64 / f64::from(sample_rate);
    let mut diagnostics = Vec::new();
    for (name, info) in names.iter().zip(&infos) {
        if info.channels > 1 {
            diagnostics.push(Diagnostic {
                kind: "extra_channels",
                severity: "notice",
                file: name.clone(),
                count: u64::from(info.channels - 1),
                detail: format!(
                    "{} channels: channel 0 is analysed, the others are not",
                    info.channels
                ),
            });
        }
    }
    let frames: Vec<u64> = infos.iter().map(|info| info.frames).collect();
    let shortest = frames.iter().copied().min().unwrap_or(0);
    let longest = frames.iter().copied().max().unwrap_or(0);
    if let Some(index) = frames.iter().position(|&length| length == longest) {
        for (name, &length) in names.iter().zip(&frames) {
            if length < longest {
                diagnostics.push(Diagnostic {
                    kind: "shorter_file",
                    severity: "loss",
                    file: name.clone(),
                    count: longest - length,
                    detail: format!(
                        "{:.3} s shorter than {} ({} samples): hops stop where the shortest file \
                         ends, and the other files' ends are not analysed",
                        seconds(longest - length),
                        names[index],
                        longest - length
                    ),
                });
            }
        }
    }

    let mut extractor = Extractor::new(streams.len(), sample_rate, config);
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let header = Header {
        record: "header",
        configuration: extractor.config(),
        sample_rate,
        files: names
            .iter()
            .zip(&infos)
            .map(|(name, info)| FileInfo {
                path: name.clone(),
                sample_rate: info.sample_rate,
                channels: info.channels,
                sample_format: info.format_name(),
                frames: info.frames,
                duration_s: seconds(info.frames),
            })
            .collect(),
    };
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::to_string(&Versioned::new(FORMAT, &header))?
        )?;
    } else {
        // The configuration first, as a comment line (`#`) that table readers can skip.
        writeln!(
            out,
            "# {FORMAT} configuration {}",
            serde_json::to_string(header.configuration)?
        )?;
        let mut columns = String::from("time");
        for index in 0..streams.len() {
            columns.push_str(&format!(
                "\tenergy_{index}\tpitch_{index}\tspeaking_{index}"
            ));
        }
        writeln!(out, "{columns}")?;
    }

    let mut hops = Vec::new();
    let mut written = 0u64;
    let mut samples = Vec::with_capacity(BLOCK);
    let mut read = vec![0u64; streams.len()];
    let mut remaining = shortest;
    while remaining > 0 {
        let take = (remaining as usize).min(BLOCK);
        let mut ended = false;
        for (microphone, stream) in streams.iter_mut().enumerate() {
            samples.clear();
            let result = stream.read(take, &mut samples);
            read[microphone] += samples.len() as u64;
            extractor.push(microphone, &samples, &mut hops);
            let problem = match result {
                Ok(count) if count == take => continue,
                Ok(_) => "its data ends".to_owned(),
                Err(error) => error,
            };
            let missing = frames[microphone] - read[microphone];
            diagnostics.push(Diagnostic {
                kind: "truncated",
                severity: "loss",
                file: names[microphone].clone(),
                count: missing,
                detail: format!(
                    "{problem} at {:.3} s, {:.3} s ({missing} samples) before its header says: \
                     hops stop there",
                    seconds(read[microphone]),
                    seconds(missing)
                ),
            });
            ended = true;
        }
        remaining -= take as u64;
        written += write_hops(&mut out, &hops, sample_rate, args.json)?;
        hops.clear();
        if ended {
            break;
        }
    }
    extractor.finish(&mut hops);
    written += write_hops(&mut out, &hops, sample_rate, args.json)?;
    if written == 0 {
        // Nothing is lost, but an empty table is easy to take for a failure.
        if let Some((name, &length)) = names.iter().zip(&frames).min_by_key(|(_, &f)| f) {
            diagnostics.push(Diagnostic {
                kind: "no_hops",
                severity: "notice",
                file: name.clone(),
                count: length,
                detail: format!(
                    "{length} samples ({:.4} s): too few to reach the first hop's centre, so no \
                     hop is analysed",
                    seconds(length)
                ),
            });
        }
    }

    for ((name, stream), counts) in names.iter().zip(&streams).zip(extractor.hop_counts()) {
        if let (count @ 1.., Some(first)) = (counts.non_finite, counts.first_non_finite) {
            diagnostics.push(Diagnostic {
                kind: "non_finite",
                severity: "loss",
                file: name.clone(),
                count,
                detail: format!(
                    "{count} samples are not finite numbers (NaN or infinite), the first at \
                     {:.4} s: read as 0",
                    seconds(first)
                ),
            });
        }
        if stream.clipped() > 0 {
            diagnostics.push(Diagnostic {
                kind: "clipped",
                severity: "notice",
                file: name.clone(),
                count: stream.clipped(),
                detail: format!(
                    "{} samples at full scale: the converter clipped, so energy reads low and \
                     pitch may be missing there",
                    stream.clipped()
                ),
            });
        }
        if counts.silent > 0 {
            let whole = counts.silent == counts.hops;
            diagnostics.push(Diagnostic {
                kind: "silent",
                severity: "notice",
                file: name.clone(),
                count: counts.silent,
                detail: if whole {
                    format!(
                        "all {} hops are digital silence: a muted, disconnected or dead \
                         microphone",
                        counts.hops
                    )
                } else {
                    format!(
                        "{} of {} hops are digital silence (exact zeros, which a live microphone \
                         never records: muted, disconnected or padded there)",
                        counts.silent, counts.hops
                    )
                },
            });
        }
    }
    let outcome = if diagnostics.iter().any(|d| d.severity == "loss") {
        Outcome::DataLoss
    } else {
        Outcome::Clean
    };
    for diagnostic in &diagnostics {
        tracing::warn!(
            file = %diagnostic.file,
            "{} ({}, {}): {}",
            diagnostic.kind,
            diagnostic.severity,
            diagnostic.count,
            diagnostic.detail
        );
    }
    if args.json {
        let summary = Summary {
            record: "summary",
            hops: written,
            diagnostics: &diagnostics,
            outcome: match outcome {
                Outcome::Clean => "clean",
                Outcome::DataLoss => "data_loss",
            },
        };
        writeln!(
            out,
            "{}",
            serde_json::to_string(&Versioned::new(FORMAT, &summary))?
        )?;
    }
    out.flush()?;
    Ok(outcome)
}

/// Writes `hops`; returns how many.
fn write_hops(out: &mut impl Write, hops: &[Hop], sample_rate: u32, json: bool) -> Result<u64> {
    for hop in hops {
        let time = hop.centre_sample as f64 / f64::from(sample_rate);
        if json {
            let line = serde_json::json!({
                "format": FORMAT,
                "record": "hop",
                "time": time,
                "energy": hop.microphones.iter().map(|m| m.energy).collect::<Vec<_>>(),
                "pitch": hop.microphones.iter().map(|m| m.pitch).collect::<Vec<_>>(),
                "speaking": hop.microphones.iter().map(|m| m.speaking).collect::<Vec<_>>(),
            });
            writeln!(out, "{line}")?;
        } else {
            let mut line = format!("{time:.4}");
            for microphone in &hop.microphones {
                let pitch = microphone
                    .pitch
                    .map_or(String::from("-"), |p| format!("{p:.2}"));
                line.push_str(&format!(
                    "\t{:.2}\t{pitch}\t{}",
                    microphone.energy, microphone.speaking as u8
                ));
            }
            writeln!(out, "{line}")?;
        }
    }
    Ok(hops.len() as u64)
}
