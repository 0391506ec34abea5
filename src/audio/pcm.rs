//! Sample formats: the bytes of a microphone stream (a ROS `AudioData` message, a WAV file) as
//! float samples with full scale at ±1.0, one channel at a time.
//!
//! WAV files are read with `hound`, which handles the RIFF container and its variants, and FLAC
//! files with `claxon` ([`AudioFile`] opens either by the file's extension); the raw formats of
//! audio messages are few and fixed, so they are converted here.

use serde::{Deserialize, Serialize};
use std::path::Path;

/// How the samples of a raw stream are laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SampleFormat {
    /// Unsigned 8-bit, 128 = silence.
    U8,
    /// Signed 16-bit little-endian (`S16LE`, the common microphone format).
    S16Le,
    /// Signed 32-bit little-endian.
    S32Le,
    /// 32-bit IEEE float little-endian, full scale ±1.0.
    F32Le,
}

impl SampleFormat {
    pub fn bytes_per_sample(self) -> usize {
        match self {
            SampleFormat::U8 => 1,
            SampleFormat::S16Le => 2,
            SampleFormat::S32Le | SampleFormat::F32Le => 4,
        }
    }

    /// The names ROS's `audio_common_msgs/AudioInfo` and GStreamer give these formats.
    pub fn from_name(name: &str) -> Option<SampleFormat> {
        Some(match name.to_ascii_uppercase().as_str() {
            "U8" => SampleFormat::U8,
            "S16LE" => SampleFormat::S16Le,
            "S32LE" => SampleFormat::S32Le,
            "F32LE" => SampleFormat::F32Le,
            _ => return None,
        })
    }
}

/// Why raw bytes are not whole samples.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PcmError {
    #[error(
        "{bytes} bytes are not whole frames of {channels} channel(s) of {format:?} \
         ({frame} bytes each)"
    )]
    PartialFrame {
        bytes: usize,
        channels: usize,
        format: SampleFormat,
        frame: usize,
    },
    #[error("channel {channel} asked of a stream of {channels} channel(s)")]
    NoSuchChannel { channel: usize, channels: usize },
}

/// Appends to `out` the samples of `channel` (0-based) of interleaved `bytes`.
pub fn decode_channel(
    bytes: &[u8],
    format: SampleFormat,
    channels: usize,
    channel: usize,
    out: &mut Vec<f32>,
) -> Result<(), PcmError> {
    if channel >= channels {
        return Err(PcmError::NoSuchChannel { channel, channels });
    }
    let width = format.bytes_per_sample();
    let frame = width * channels;
    if !bytes.len().is_multiple_of(frame) {
        return Err(PcmError::PartialFrame {
            bytes: bytes.len(),
            channels,
            format,
            frame,
        });
    }
    out.reserve(bytes.len() / frame);
    for frame_bytes in bytes.chunks_exact(frame) {
        let sample = &frame_bytes[channel * width..(channel + 1) * width];
        out.push(match format {
            SampleFormat::U8 => (f32::from(sample[0]) - 128.0) / 128.0,
            SampleFormat::S16Le => f32::from(i16::from_le_bytes([sample[0], sample[1]])) / 32768.0,
            SampleFormat::S32Le => {
                (f64::from(i32::from_le_bytes([
                    sample[0], sample[1], sample[2], sample[3],
                ])) / 2_147_483_648.0) as f32
            }
            SampleFormat::F32Le => f32::from_le_bytes([sample[0], sample[1], sample[2], sample[3]]),
        });
    }
    Ok(())
}

/// Converts typed integer samples (the `int16_data` variant of `AudioData`).
pub fn from_i16(samples: &[i16], out: &mut Vec<f32>) {
    out.extend(samples.iter().map(|&s| f32::from(s) / 32768.0));
}

/// A WAV file's description.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WavInfo {
    pub sample_rate: u32,
    pub channels: u16,
    /// Samples per channel, as the header states.
    pub frames: u64,
    pub bits_per_sample: u16,
    pub float: bool,
}

impl WavInfo {
    /// How a person names the sample format: `16-bit integer`, `32-bit float`.
    pub fn format_name(&self) -> String {
        let kind = if self.float { "float" } else { "integer" };
        format!("{}-bit {kind}", self.bits_per_sample)
    }
}

/// A WAV file read one channel at a time, in blocks (memory is one block, not the file).
pub struct WavStream {
    reader: hound::WavReader<std::io::BufReader<std::fs::File>>,
    spec: hound::WavSpec,
    channel: usize,
    clipped: u64,
}

impl WavStream {
    pub fn open(path: &Path, channel: usize) -> Result<WavStream, String> {
        let reader = hound::WavReader::open(path).map_err(|error| format!("{error}"))?;
        let spec = reader.spec();
        if channel >= usize::from(spec.channels) {
            return Err(format!(
                "channel {channel} asked of a file of {} channel(s)",
                spec.channels
            ));
        }
        Ok(WavStream {
            reader,
            spec,
            channel,
            clipped: 0,
        })
    }

    pub fn info(&self) -> WavInfo {
        WavInfo {
            sample_rate: self.spec.sample_rate,
            channels: self.spec.channels,
            frames: u64::from(self.reader.duration()),
            bits_per_sample: self.spec.bits_per_sample,
            float: self.spec.sample_format == hound::SampleFormat::Float,
        }
    }

    /// Samples of the channel read so far that sat at full scale: an integer sample at its
    /// format's most negative or most positive code, a float one at ±1.0 or beyond. Where the
    /// converter clipped, the waveform is flattened, so energy reads low and pitch may be lost.
    pub fn clipped(&self) -> u64 {
        self.clipped
    }

    /// Appends up to `frames` samples of the channel to `out`; returns how many (0 at the end).
    /// A file whose data stops before its header says is an error (hound's, naming what failed);
    /// the samples read before it are in `out`.
    pub fn read(&mut self, frames: usize, out: &mut Vec<f32>) -> Result<usize, String> {
        let channels = usize::from(self.spec.channels);
        let wanted = frames * channels;
        let before = out.len();
        let channel = self.channel;
        let mut position = 0usize;
        match self.spec.sample_format {
            hound::SampleFormat::Float => {
                for sample in self.reader.samples::<f32>().take(wanted) {
                    let sample = sample.map_err(|error| format!("{error}"))?;
                    if position % channels == channel {
                        if sample.is_finite() && sample.abs() >= 1.0 {
                            self.clipped += 1;
                        }
                        out.push(sample);
                    }
                    position += 1;
                }
            }
            hound::SampleFormat::Int => {
                let bits = u32::from(self.spec.bits_per_sample.clamp(1, 32));
                let full_scale = (1u64 << (bits - 1)) as f64;
                let lowest = -(1i64 << (bits - 1));
                let highest = (1i64 << (bits - 1)) - 1;
                for sample in self.reader.samples::<i32>().take(wanted) {
                    let sample = sample.map_err(|error| format!("{error}"))?;
                    if position % channels == channel {
                        let code = i64::from(sample);
                        if code == lowest || code == highest {
                            self.clipped += 1;
                        }
                        out.push((f64::from(sample) / full_scale) as f32);
                    }
                    position += 1;
                }
            }
        }
        Ok(out.len() - before)
    }
}

/// A FLAC file read one channel at a time, a FLAC block at a time (memory is one block).
pub struct FlacStream {
    reader: claxon::FlacReader<std::fs::File>,
    info: claxon::metadata::StreamInfo,
    channel: usize,
    /// Samples of the channel decoded but not yet read.
    pending: std::collections::VecDeque<f32>,
    buffer: Vec<i32>,
    ended: bool,
    clipped: u64,
}

impl FlacStream {
    pub fn open(path: &Path, channel: usize) -> Result<FlacStream, String> {
        let reader = claxon::FlacReader::open(path).map_err(|error| format!("{error}"))?;
        let info = reader.streaminfo();
        if channel >= info.channels as usize {
            return Err(format!(
                "channel {channel} asked of a file of {} channel(s)",
                info.channels
            ));
        }
        Ok(FlacStream {
            reader,
            info,
            channel,
            pending: std::collections::VecDeque::new(),
            buffer: Vec::new(),
            ended: false,
            clipped: 0,
        })
    }

    pub fn info(&self) -> WavInfo {
        WavInfo {
            sample_rate: self.info.sample_rate,
            channels: self.info.channels as u16,
            frames: self.info.samples.unwrap_or(0),
            bits_per_sample: self.info.bits_per_sample as u16,
            float: false,
        }
    }

    /// [`WavStream::read`], for FLAC.
    pub fn read(&mut self, frames: usize, out: &mut Vec<f32>) -> Result<usize, String> {
        let bits = self.info.bits_per_sample.clamp(1, 32);
        let full_scale = (1u64 << (bits - 1)) as f64;
        let (lowest, highest) = (-(1i64 << (bits - 1)), (1i64 << (bits - 1)) - 1);
        while self.pending.len() < frames && !self.ended {
            let buffer = std::mem::take(&mut self.buffer);
            match self.reader.blocks().read_next_or_eof(buffer) {
                Ok(Some(block)) => {
                    for &code in block.channel(self.channel as u32) {
                        if i64::from(code) == lowest || i64::from(code) == highest {
                            self.clipped += 1;
                        }
                        self.pending
                            .push_back((f64::from(code) / full_scale) as f32);
                    }
                    self.buffer = block.into_buffer();
                }
                Ok(None) => self.ended = true,
                Err(error) => {
                    self.ended = true;
                    let take = self.pending.len();
                    out.extend(self.pending.drain(..take));
                    return Err(format!("{error}"));
                }
            }
        }
        let take = frames.min(self.pending.len());
        out.extend(self.pending.drain(..take));
        Ok(take)
    }

    pub fn clipped(&self) -> u64 {
        self.clipped
    }
}

/// A WAV or a FLAC file (by its extension, `.flac` for FLAC), read one channel at a time.
pub enum AudioFile {
    Wav(WavStream),
    Flac(FlacStream),
}

impl AudioFile {
    pub fn open(path: &Path, channel: usize) -> Result<AudioFile, String> {
        let flac = path
            .extension()
            .is_some_and(|extension| extension.eq_ignore_ascii_case("flac"));
        Ok(match flac {
            true => AudioFile::Flac(FlacStream::open(path, channel)?),
            false => AudioFile::Wav(WavStream::open(path, channel)?),
        })
    }

    pub fn info(&self) -> WavInfo {
        match self {
            AudioFile::Wav(stream) => stream.info(),
            AudioFile::Flac(stream) => stream.info(),
        }
    }

    pub fn read(&mut self, frames: usize, out: &mut Vec<f32>) -> Result<usize, String> {
        match self {
            AudioFile::Wav(stream) => stream.read(frames, out),
            AudioFile::Flac(stream) => stream.read(frames, out),
        }
    }

    pub fn clipped(&self) -> u64 {
        match self {
            AudioFile::Wav(stream) => stream.clipped(),
            AudioFile::Flac(stream) => stream.clipped(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_format_maps_full_scale_to_one() {
        let mut out = Vec::new();
        decode_channel(&[0, 128, 255], SampleFormat::U8, 1, 0, &mut out).unwrap();
        assert_eq!(out, vec![-1.0, 0.0, 127.0 / 128.0]);
        out.clear();
        let bytes: Vec<u8> = [i16::MIN, 0, 16384]
            .iter()
            .flat_map(|s| s.to_le_bytes())
            .collect();
        decode_channel(&bytes, SampleFormat::S16Le, 1, 0, &mut out).unwrap();
        assert_eq!(out, vec![-1.0, 0.0, 0.5]);
        out.clear();
        let bytes: Vec<u8> = [0.25f32, -0.5]
            .iter()
            .flat_map(|s| s.to_le_bytes())
            .collect();
        decode_channel(&bytes, SampleFormat::F32Le, 1, 0, &mut out).unwrap();
        assert_eq!(out, vec![0.25, -0.5]);
    }

    #[test]
    fn one_channel_of_interleaved_stereo() {
        // Frames (left, right): (1000, −1000), (2000, −2000).
        let bytes: Vec<u8> = [1000i16, -1000, 2000, -2000]
            .iter()
            .flat_map(|s| s.to_le_bytes())
            .collect();
        let mut right = Vec::new();
        decode_channel(&bytes, SampleFormat::S16Le, 2, 1, &mut right).unwrap();
        assert_eq!(right, vec![-1000.0 / 32768.0, -2000.0 / 32768.0]);
    }

    #[test]
    fn partial_frames_and_missing_channels_are_errors() {
        let mut out = Vec::new();
        assert!(matches!(
            decode_channel(&[1, 2, 3], SampleFormat::S16Le, 1, 0, &mut out),
            Err(PcmError::PartialFrame { bytes: 3, .. })
        ));
        assert!(matches!(
            decode_channel(&[1, 2], SampleFormat::S16Le, 1, 1, &mut out),
            Err(PcmError::NoSuchChannel { .. })
        ));
    }

    #[test]
    fn a_wav_file_reads_back_its_samples() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("stereo.wav");
        let spec = hound::WavSpec {
            channels: 2,
            sample_rate: 16_000,
            bits_per_sample: 16,
            sample_format: hound::SampleFormat::Int,
        };
        let mut writer = hound::WavWriter::create(&path, spec).unwrap();
        for i in 0..100i16 {
            writer.write_sample(i * 10).unwrap();
            writer.write_sample(-i * 10).unwrap();
        }
        writer.finalize().unwrap();
        let mut stream = WavStream::open(&path, 1).unwrap();
        assert_eq!(
            stream.info(),
            WavInfo {
                sample_rate: 16_000,
                channels: 2,
                frames: 100,
                bits_per_sample: 16,
                float: false,
            }
        );
        assert_eq!(stream.info().format_name(), "16-bit integer");
        let mut out = Vec::new();
        assert_eq!(stream.read(60, &mut out).unwrap(), 60);
        assert_eq!(stream.read(60, &mut out).unwrap(), 40);
        assert_eq!(stream.read(60, &mut out).unwrap(), 0);
        assert_eq!(out[3], -30.0 / 32768.0);
        assert_eq!(stream.clipped(), 0);
    }

    #[test]
    fn eight_and_twenty_four_bit_files_scale_to_full_scale() {
        let dir = tempfile::tempdir().unwrap();
        for (bits, samples, expected) in [
            // 8 bits: codes −128..=127 (stored unsigned, read signed), full scale 128.
            (
                8u16,
                vec![-128i32, 64, 127],
                vec![-1.0f32, 0.5, 127.0 / 128.0],
            ),
            // 24 bits: full scale 2²³ = 8,388,608.
            (24, vec![-8_388_608, 4_194_304, 0], vec![-1.0, 0.5, 0.0]),
        ] {
            let path = dir.path().join(format!("{bits}.wav"));
            let spec = hound::WavSpec {
                channels: 1,
                sample_rate: 8_000,
                bits_per_sample: bits,
                sample_format: hound::SampleFormat::Int,
            };
            let mut writer = hound::WavWriter::create(&path, spec).unwrap();
            for &sample in &samples {
                if bits == 8 {
                    writer.write_sample(sample as i8).unwrap();
                } else {
                    writer.write_sample(sample).unwrap();
                }
            }
            writer.finalize().unwrap();
            let mut stream = WavStream::open(&path, 0).unwrap();
            assert_eq!(stream.info().format_name(), format!("{bits}-bit integer"));
            let mut out = Vec::new();
            stream.read(10, &mut out).unwrap();
            assert_eq!(out, expected, "{bits} bits");
            // The most negative code is at full scale, and for 8 bits so is 127.
            assert_eq!(
                stream.clipped(),
                if bits == 8 { 2 } else { 1 },
                "{bits} bits"
            );
        }
    }

    #[test]
    fn samples_at_full_scale_are_counted_as_clipped() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("clipped.wav");
        let spec = hound::WavSpec {
            channels: 1,
            sample_rate: 16_000,
            bits_per_sample: 16,
            sample_format: hound::SampleFormat::Int,
        };
        let mut writer = hound::WavWriter::create(&path, spec).unwrap();
        // Two samples at the extremes of 16 bits, two just inside them.
        for sample in [i16::MAX, i16::MIN, i16::MAX - 1, i16::MIN + 1, 0] {
            writer.write_sample(sample).unwrap();
        }
        writer.finalize().unwrap();
        let mut stream = WavStream::open(&path, 0).unwrap();
        let mut out = Vec::new();
        stream.read(10, &mut out).unwrap();
        assert_eq!(stream.clipped(), 2);
    }
}
