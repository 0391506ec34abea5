//! `tgm audio`: energy, F0 and voice activity from close-talk microphones' WAV files, checked
//! by hand on signals of known level and pitch, on broken inputs, and against Praat, librosa's
//! pYIN and WebRTC's VAD on real and synthetic speech (`tests/python/audio_reference.py`).

mod common;

use common::{exit_code, run, stderr};
use serde_json::Value;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::process::Command;

fn write_wav(path: &Path, rate: u32, samples: &[f64]) {
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: rate,
        bits_per_sample: 32,
        sample_format: hound::SampleFormat::Float,
    };
    let mut writer = hound::WavWriter::create(path, spec).unwrap();
    for &s in samples {
        writer.write_sample(s as f32).unwrap();
    }
    writer.finalize().unwrap();
}

fn write_wav_i16(path: &Path, rate: u32, channels: u16, samples: &[i16]) {
    let spec = hound::WavSpec {
        channels,
        sample_rate: rate,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut writer = hound::WavWriter::create(path, spec).unwrap();
    for &s in samples {
        writer.write_sample(s).unwrap();
    }
    writer.finalize().unwrap();
}

fn sine(rate: u32, f0: f64, amplitude: f64, seconds: f64) -> Vec<f64> {
    (0..(f64::from(rate) * seconds) as usize)
        .map(|i| amplitude * (2.0 * PI * f0 * i as f64 / f64::from(rate)).sin())
        .collect()
}

/// The three parts of `tgm audio --json`: the header, the hop lines and the summary.
fn parts(output: &std::process::Output) -> (Value, Vec<Value>, Value) {
    let mut lines: Vec<Value> = String::from_utf8_lossy(&output.stdout)
        .lines()
        .map(|line| serde_json::from_str(line).expect("one JSON object per line"))
        .collect();
    assert!(lines.len() >= 2, "a header and a summary at least");
    let summary = lines.pop().unwrap();
    let header = lines.remove(0);
    for line in [&header, &summary].into_iter().chain(&lines) {
        assert_eq!(line["format"], "tgm-audio/1");
    }
    assert_eq!(header["record"], "header");
    assert_eq!(summary["record"], "summary");
    assert!(lines.iter().all(|hop| hop["record"] == "hop"));
    assert_eq!(summary["hops"].as_u64(), Some(lines.len() as u64));
    (header, lines, summary)
}

/// `kind → (count, file)` of a summary's diagnostics.
fn diagnostics(summary: &Value) -> Vec<(String, u64, String)> {
    summary["diagnostics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| {
            (
                d["kind"].as_str().unwrap().to_owned(),
                d["count"].as_u64().unwrap(),
                d["file"].as_str().unwrap().to_owned(),
            )
        })
        .collect()
}

#[test]
fn a_tone_reads_its_level_and_pitch_hop_by_hop() {
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("tone.wav");
    // Half a second of silence, then a second of a 0.25-amplitude 200 Hz sine, then 0.3 s of a
    // quiet hum (−69 dBFS). A 25 ms window holds exactly five of the sine's periods, so its mean
    // square is exactly 0.25²/2: 20·log10(0.25/√2) = −15.05 dBFS. The sine is speech because the
    // hum, within the first two seconds, sets the noise floor; the digital silence does not.
    let mut samples = vec![0.0; 8000];
    samples.extend(sine(16_000, 200.0, 0.25, 1.0));
    samples.extend(sine(16_000, 100.0, 0.0005, 0.3));
    write_wav(&wav, 16_000, &samples);
    let output = run(["audio", "--json", wav.to_str().unwrap()]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let (header, hops, summary) = parts(&output);
    assert_eq!(hops.len(), 180, "one hop per 10 ms of 1.8 s");
    assert!(
        (hops[7]["time"].as_f64().unwrap() - 0.075).abs() < 1e-9,
        "hop centres"
    );
    let silent = &hops[20];
    assert_eq!(silent["energy"][0].as_f64().unwrap(), -120.0);
    assert!(silent["pitch"][0].is_null());
    assert_eq!(silent["speaking"][0], false);
    let voiced = &hops[100];
    assert!((voiced["energy"][0].as_f64().unwrap() + 15.05).abs() < 0.05);
    assert!((voiced["pitch"][0].as_f64().unwrap() - 200.0).abs() < 0.5);
    assert_eq!(voiced["speaking"][0], true);

    // The defaults: 25 ms windows every 10 ms, F0 from 60 to 500 Hz.
    let configuration = &header["configuration"];
    assert_eq!(configuration["window"], 0.025);
    assert_eq!(configuration["hop"], 0.01);
    assert_eq!(configuration["f0_min"], 60.0);
    assert_eq!(configuration["f0_max"], 500.0);
    assert!(configuration["algorithm"]
        .as_str()
        .unwrap()
        .starts_with("tgm-audio-"));
    assert!(configuration["vad"]["hangover"].is_number());
    assert_eq!(header["sample_rate"], 16_000);
    assert_eq!(header["files"][0]["sample_format"], "32-bit float");
    assert_eq!(header["files"][0]["frames"], 28_800);

    // The leading silence is a notice: hop k's 25 ms window is centred on sample 160k + 80, so
    // it lies wholly in the first 8000 samples for 160k + 280 ≤ 8000, i.e. k = 0..=48.
    assert_eq!(
        diagnostics(&summary),
        vec![("silent".to_owned(), 49, wav.display().to_string())]
    );
    assert_eq!(summary["outcome"], "clean");

    // The table gives the same figures, after the configuration as a comment line.
    let table = run(["audio", wav.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&table.stdout);
    let mut lines = text.lines();
    let comment = lines.next().unwrap();
    assert!(
        comment.starts_with("# tgm-audio/1 configuration {"),
        "{comment}"
    );
    let echoed: Value = serde_json::from_str(
        comment
            .strip_prefix("# tgm-audio/1 configuration ")
            .unwrap(),
    )
    .unwrap();
    assert_eq!(&echoed, configuration);
    assert_eq!(lines.next(), Some("time\tenergy_0\tpitch_0\tspeaking_0"));
    let row: Vec<&str> = lines.nth(100).unwrap().split('\t').collect();
    assert_eq!(row[0], "1.0050");
    assert_eq!(row[1], "-15.05");
    assert_eq!(row[3], "1");
}

/// Uniform noise at `dbfs` (RMS), from a fixed seed, as a microphone hears an empty room.
fn room(seed: u64, dbfs: f64, seconds: f64) -> Vec<f64> {
    // Uniform on ±a has RMS a/√3.
    let amplitude = 10f64.powf(dbfs / 20.0) * 3f64.sqrt();
    let mut rng = tgm::rng::Rng::new(seed);
    (0..(16_000.0 * seconds) as usize)
        .map(|_| rng.range(-amplitude, amplitude))
        .collect()
}

/// The hops of a `tgm audio --json` run on `files`, as (time, speaking per file).
fn speaking(files: &[&Path]) -> Vec<(f64, Vec<bool>)> {
    let mut arguments = vec!["audio".to_owned(), "--json".to_owned()];
    arguments.extend(files.iter().map(|file| file.to_str().unwrap().to_owned()));
    let output = run(arguments);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let (_, hops, _) = parts(&output);
    (hops.iter())
        .map(|hop| {
            let flags = hop["speaking"].as_array().unwrap();
            let flags = flags.iter().map(|flag| flag.as_bool().unwrap()).collect();
            (hop["time"].as_f64().unwrap(), flags)
        })
        .collect()
}

#[test]
fn a_wearer_speaking_from_the_first_sample_is_heard() {
    // Microphone 0: its wearer speaks from the first sample to 1.5 s (a 200 Hz sine at
    // −23 dBFS), then the room (−60 dBFS) to 4 s. Microphone 1: the room throughout. Started
    // from the first hop, the floor would be the speech, missed until its end.
    let dir = tempfile::tempdir().unwrap();
    let (speaker, quiet) = (dir.path().join("speaker.wav"), dir.path().join("quiet.wav"));
    let mut samples = sine(16_000, 200.0, 0.1, 1.5);
    samples.extend(room(1, -60.0, 2.5));
    write_wav(&speaker, 16_000, &samples);
    write_wav(&quiet, 16_000, &room(2, -60.0, 4.0));
    let hops = speaking(&[&speaker, &quiet]);
    assert_eq!(hops.len(), 400);
    for (time, speaking) in hops {
        // Speech to 1.5 s; after it, the 12.5 ms half window and the 100 ms hangover.
        if time < 1.48 {
            assert_eq!(speaking, [true, false], "at {time} s");
        } else if time > 1.62 {
            assert_eq!(speaking, [false, false], "at {time} s");
        }
    }
}

#[test]
fn an_edited_track_has_its_zeros_for_a_floor_and_a_padded_one_the_room() {
    // Microphone 0, an edited track: three utterances of 1.5 s (a 150 Hz sine whose amplitude
    // swings between 0.02 and 0.1 five times a second, a range of 14 dB) between stretches of
    // exact zeros, the first from 0.2 s (so that the first 2 s, over which the first floor is
    // taken, hold zeros after the signal: zeros only before it would be padding). Its floor is
    // the digital silence, so every utterance is speech; were the zeros taken for gaps, the floor
    // would be the utterances' quietest part, 10 dB under their loudest, below the 12 dB onset:
    // none of it speech.
    // Microphone 1, padded: 0.5 s of zeros (a late track's start in a multitrack export),
    // then the room at −60 dBFS and a word at −23 dBFS from 4 s to 4.5 s. Its floor is the room,
    // so only the word is speech; taken from the padding, the room would have been speech.
    let dir = tempfile::tempdir().unwrap();
    let utterance: Vec<f64> = (0..24_000)
        .map(|i| {
            let t = f64::from(i) / 16_000.0;
            (0.02 + 0.08 * (PI * t / 0.2).sin().abs()) * (2.0 * PI * 150.0 * t).sin()
        })
        .collect();
    let zeros = |seconds: f64| vec![0.0; (16_000.0 * seconds) as usize];
    let edited = [
        zeros(0.2),
        utterance.clone(),
        zeros(1.0),
        utterance.clone(),
        zeros(1.0),
        utterance,
        zeros(1.8),
    ]
    .concat();
    let padded = [
        zeros(0.5),
        room(3, -60.0, 3.5),
        sine(16_000, 200.0, 0.1, 0.5),
        room(4, -60.0, 4.0),
    ]
    .concat();
    let (edited_file, padded_file) = (dir.path().join("edited.wav"), dir.path().join("padded.wav"));
    write_wav(&edited_file, 16_000, &edited);
    write_wav(&padded_file, 16_000, &padded);
    // Together: the edited track's level over its digital-silence floor (some 95 dB) is compared
    // with the padded one's over the room's floor, else it would win the cross-talk test against
    // the padded track's word (4 s to 4.5 s, while the edited track's second utterance sounds).
    let hops = speaking(&[&edited_file, &padded_file]);
    assert_eq!(hops.len(), 850);
    let within = |time: f64, starts: &[f64], length: f64| {
        let inside = starts
            .iter()
            .any(|&s| time > s + 0.02 && time < s + length - 0.02);
        let outside = starts
            .iter()
            .all(|&s| time < s - 0.02 || time > s + length + 0.12);
        (inside, outside)
    };
    for (time, speaking) in hops {
        match within(time, &[0.2, 2.7, 5.2], 1.5) {
            (true, _) => assert!(speaking[0], "edited, at {time} s"),
            (_, true) => assert!(!speaking[0], "edited, at {time} s"),
            _ => {}
        }
        match within(time, &[4.0], 0.5) {
            (true, _) => assert!(speaking[1], "padded, at {time} s"),
            (_, true) => assert!(!speaking[1], "padded, at {time} s"),
            _ => {}
        }
    }
}

#[test]
fn samples_that_are_not_finite_are_a_counted_loss_read_as_zero() {
    // A float WAV: the room (−60 dBFS) for 0.4 s, then a 200 Hz tone at −23 dBFS with three
    // NaNs and an infinity from 0.5 s on. Read as they are, a window holding one has no energy:
    // it read −120 dBFS, as digital silence, and dragged the noise floor down with it. Read as
    // 0, the tone keeps its level in every hop, and the damage is a counted loss.
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("damaged.wav");
    let mut samples = room(5, -60.0, 0.4);
    samples.extend(sine(16_000, 200.0, 0.1, 1.6));
    for (index, value) in [(8000, f64::NAN), (8001, f64::NAN), (12_345, f64::NAN)] {
        samples[index] = value;
    }
    samples[20_000] = f64::INFINITY;
    write_wav(&wav, 16_000, &samples);
    let output = run(["audio", "--json", wav.to_str().unwrap()]);
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let (_, hops, summary) = parts(&output);
    let found = diagnostics(&summary);
    assert_eq!(
        found,
        vec![("non_finite".to_owned(), 4, wav.display().to_string())]
    );
    assert!(summary["diagnostics"][0]["detail"]
        .as_str()
        .unwrap()
        .contains("first at 0.5000 s"));
    for hop in &hops[42..198] {
        let energy = hop["energy"][0].as_f64().unwrap();
        assert!((energy + 23.0).abs() < 0.1, "{hop}");
    }
}

#[test]
fn files_too_short_for_one_hop_say_so() {
    // Hop 0 is centred on sample 80 (5 ms at 16 kHz): an empty file, or one of 79 samples, has
    // no hop, which is a notice (the run is clean), not a bare empty table.
    let dir = tempfile::tempdir().unwrap();
    for length in [0, 79] {
        let wav = dir.path().join(format!("short-{length}.wav"));
        write_wav(&wav, 16_000, &vec![0.1; length]);
        let output = run(["audio", "--json", wav.to_str().unwrap()]);
        assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
        let (_, hops, summary) = parts(&output);
        assert!(hops.is_empty());
        assert_eq!(
            diagnostics(&summary),
            vec![(
                "no_hops".to_owned(),
                length as u64,
                wav.display().to_string()
            )]
        );
        assert_eq!(summary["outcome"], "clean");
    }
}

#[test]
fn microphones_must_share_a_clock_and_a_short_one_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.wav");
    let b = dir.path().join("b.wav");
    let c = dir.path().join("c.wav");
    write_wav(&a, 16_000, &sine(16_000, 200.0, 0.1, 1.0));
    write_wav(&b, 22_050, &sine(22_050, 200.0, 0.1, 1.0));
    write_wav(&c, 16_000, &sine(16_000, 200.0, 0.1, 0.5));
    let mismatch = run(["audio", a.to_str().unwrap(), b.to_str().unwrap()]);
    assert_eq!(exit_code(&mismatch), 1);
    let message = stderr(&mismatch);
    assert!(
        message.contains("22050 Hz") && message.contains("b.wav"),
        "{message}"
    );
    let shorter = run(["audio", "--json", a.to_str().unwrap(), c.to_str().unwrap()]);
    assert_eq!(exit_code(&shorter), 3, "a cut is data loss");
    let (_, hops, summary) = parts(&shorter);
    assert_eq!(hops.len(), 50, "hops stop where the shorter file ends");
    // c.wav is 8000 samples short of a.wav.
    assert_eq!(
        diagnostics(&summary),
        vec![("shorter_file".to_owned(), 8000, c.display().to_string())]
    );
    assert_eq!(summary["outcome"], "data_loss");
    let message = stderr(&shorter);
    assert!(
        message.contains("c.wav")
            && message.contains("0.500 s shorter than")
            && message.contains("a.wav"),
        "{message}"
    );
}

#[test]
fn not_a_wav_file_and_an_impossible_range_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let bogus = dir.path().join("bogus.wav");
    std::fs::write(&bogus, b"not a riff file at all").unwrap();
    let output = run(["audio", bogus.to_str().unwrap()]);
    assert_eq!(exit_code(&output), 1);
    assert!(stderr(&output).contains("bogus.wav"));
    let inverted = run([
        "audio",
        "--f0-min",
        "400",
        "--f0-max",
        "100",
        bogus.to_str().unwrap(),
    ]);
    assert_eq!(exit_code(&inverted), 2, "a usage error");
    assert!(stderr(&inverted).contains("must be below --f0-max"));
    let low = run(["audio", "--f0-min", "5", bogus.to_str().unwrap()]);
    assert_eq!(exit_code(&low), 2);
    assert!(
        stderr(&low).contains("from 20 to 1000 Hz"),
        "{}",
        stderr(&low)
    );
    // 4 kHz cannot carry F0 up to 500 Hz with four samples a period, nor is it a microphone's.
    let narrow = dir.path().join("narrow.wav");
    write_wav(&narrow, 4_000, &sine(4_000, 200.0, 0.1, 0.5));
    let output = run(["audio", narrow.to_str().unwrap()]);
    assert_eq!(exit_code(&output), 1);
    let message = stderr(&output);
    assert!(
        message.contains("narrow.wav") && message.contains("4000 Hz"),
        "{message}"
    );
}

#[test]
fn a_configuration_file_sets_every_parameter_and_is_checked() {
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("tone.wav");
    write_wav(&wav, 16_000, &sine(16_000, 200.0, 0.25, 0.5));
    let defaults = run(["audio", "--json", wav.to_str().unwrap()]);
    let (header, _, _) = parts(&defaults);
    let mut configuration = header["configuration"].clone();
    // 40 ms windows every 20 ms: 0.5 s makes 25 hops.
    configuration["window"] = 0.04.into();
    configuration["hop"] = 0.02.into();
    configuration["vad"]["hangover"] = 0.0.into();
    let file = dir.path().join("extraction.json");
    std::fs::write(&file, configuration.to_string()).unwrap();
    let output = run([
        "audio",
        "--json",
        "--config",
        file.to_str().unwrap(),
        wav.to_str().unwrap(),
    ]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let (header, hops, _) = parts(&output);
    assert_eq!(header["configuration"], configuration);
    assert_eq!(hops.len(), 25);
    assert!((hops[1]["time"].as_f64().unwrap() - 0.03).abs() < 1e-9);

    let mut bad = configuration.clone();
    bad["vad"]["hangover"] = 5.0.into();
    std::fs::write(&file, bad.to_string()).unwrap();
    let output = run([
        "audio",
        "--config",
        file.to_str().unwrap(),
        wav.to_str().unwrap(),
    ]);
    assert_eq!(exit_code(&output), 1);
    let message = stderr(&output);
    assert!(
        message.contains("extraction.json") && message.contains("vad.hangover = 5"),
        "{message}"
    );
    let mut misspelt = configuration.clone();
    misspelt["hopp"] = 0.01.into();
    std::fs::write(&file, misspelt.to_string()).unwrap();
    let output = run([
        "audio",
        "--config",
        file.to_str().unwrap(),
        wav.to_str().unwrap(),
    ]);
    assert_eq!(exit_code(&output), 1);
    assert!(stderr(&output).contains("hopp"), "{}", stderr(&output));
    let both = run([
        "audio",
        "--config",
        file.to_str().unwrap(),
        "--f0-min",
        "80",
        wav.to_str().unwrap(),
    ]);
    assert_eq!(
        exit_code(&both),
        2,
        "--config with --f0-min is a usage error"
    );
}

#[test]
fn clipped_and_silent_channels_and_extra_channels_are_counted_notices() {
    let dir = tempfile::tempdir().unwrap();
    let clipped = dir.path().join("clipped.wav");
    let dead = dir.path().join("dead.wav");
    let stereo = dir.path().join("stereo.wav");
    // A 100 Hz sine at twice full scale, clipped to 16 bits: 16,000 samples, and the share of a
    // period where |2·sin| ≥ 1 is 2/3 (from 30° to 150° and 210° to 330°); the codes reach the
    // extremes only there. Counted independently below from the samples written.
    let samples: Vec<i16> = sine(16_000, 100.0, 2.0, 1.0)
        .iter()
        .map(|&x| (x * 32768.0).clamp(-32768.0, 32767.0) as i16)
        .collect();
    let at_extremes = samples
        .iter()
        .filter(|&&s| s == i16::MAX || s == i16::MIN)
        .count() as u64;
    assert!(
        (at_extremes as f64 / 16_000.0 - 2.0 / 3.0).abs() < 0.01,
        "{at_extremes}"
    );
    write_wav_i16(&clipped, 16_000, 1, &samples);
    write_wav_i16(&dead, 16_000, 1, &[0; 16_000]);
    // Two channels: a tone on the left, silence on the right; channel 0 is analysed.
    let left = sine(16_000, 200.0, 0.2, 1.0);
    let interleaved: Vec<i16> = left
        .iter()
        .flat_map(|&x| [(x * 32767.0) as i16, 0])
        .collect();
    write_wav_i16(&stereo, 16_000, 2, &interleaved);
    let output = run([
        "audio",
        "--json",
        clipped.to_str().unwrap(),
        dead.to_str().unwrap(),
        stereo.to_str().unwrap(),
    ]);
    assert_eq!(exit_code(&output), 0, "notices only: {}", stderr(&output));
    let (_, hops, summary) = parts(&output);
    assert_eq!(hops.len(), 100);
    let mut found = diagnostics(&summary);
    found.sort();
    let name = |path: &PathBuf| path.display().to_string();
    assert_eq!(
        found,
        vec![
            ("clipped".to_owned(), at_extremes, name(&clipped)),
            ("extra_channels".to_owned(), 1, name(&stereo)),
            ("silent".to_owned(), 100, name(&dead)),
        ]
    );
    let middle = &hops[50];
    assert!((middle["pitch"][2].as_f64().unwrap() - 200.0).abs() < 0.5);
    assert_eq!(middle["speaking"][1], false);
    assert!(stderr(&output).contains("all 100 hops are digital silence"));
}

#[test]
fn a_wav_cut_short_of_its_header_is_a_loss_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole.wav");
    let cut = dir.path().join("cut.wav");
    let samples: Vec<i16> = sine(16_000, 150.0, 0.3, 1.0)
        .iter()
        .map(|&x| (x * 32767.0) as i16)
        .collect();
    write_wav_i16(&whole, 16_000, 1, &samples);
    write_wav_i16(&cut, 16_000, 1, &samples);
    // The last 0.1 s (1600 samples of 2 bytes) torn off; the header still says 1 s.
    let bytes = std::fs::read(&cut).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() - 3200]).unwrap();
    let output = run([
        "audio",
        "--json",
        whole.to_str().unwrap(),
        cut.to_str().unwrap(),
    ]);
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let (_, hops, summary) = parts(&output);
    assert_eq!(
        diagnostics(&summary),
        vec![("truncated".to_owned(), 1600, cut.display().to_string())]
    );
    // 14,400 samples read: hops centred on 160k + 80 < 14,400, k = 0..=89.
    assert_eq!(hops.len(), 90);
    assert!(stderr(&output).contains("cut.wav"));
}

/// Real recorded speech shipped by Debian's alsa-utils: a person saying the names of the speaker
/// channels (the package's noise sample is left out).
const RECORDED: [&str; 8] = [
    "Front_Center",
    "Front_Left",
    "Front_Right",
    "Rear_Center",
    "Rear_Left",
    "Rear_Right",
    "Side_Left",
    "Side_Right",
];

/// espeak-ng's synthetic speech, a male and a female voice.
const SYNTHESISED: [(&str, &str); 2] = [
    (
        "en",
        "The robot asks the group what they think about the new library.",
    ),
    ("en+f3", "Could you tell us more about your idea, please?"),
];

fn recorded_speech() -> Option<Vec<PathBuf>> {
    let alsa = Path::new("/usr/share/sounds/alsa");
    let files: Vec<PathBuf> = RECORDED
        .iter()
        .map(|name| alsa.join(format!("{name}.wav")))
        .collect();
    if let Some(missing) = files.iter().find(|file| !file.is_file()) {
        common::skip(
            &format!("{} is missing", missing.display()),
            "install Debian's alsa-utils (`apt-get install alsa-utils`)",
        );
        return None;
    }
    Some(files)
}

fn synthetic_speech(dir: &Path) -> Option<Vec<PathBuf>> {
    let mut files = Vec::new();
    for (index, (voice, text)) in SYNTHESISED.iter().enumerate() {
        let out = dir.join(format!("espeak-{index}.wav"));
        let status = Command::new("espeak-ng")
            .args(["-v", voice, "-w", out.to_str().unwrap(), text])
            .status();
        if !status.is_ok_and(|status| status.success()) {
            common::skip(
                "espeak-ng does not run",
                "install Debian's espeak-ng (`apt-get install espeak-ng`)",
            );
            return None;
        }
        files.push(out);
    }
    Some(files)
}

/// Asserts the F0 targets on one comparison of `audio_reference.py`'s report.
fn assert_f0_agrees(report: &Value, path: &[&str]) {
    let figures = path.iter().fold(report, |value, key| &value[*key]);
    let name = path.join(".");
    let gross = figures["gross_error_share"].as_f64().unwrap();
    let median = figures["median_abs_error_hz"].as_f64().unwrap();
    let voicing = figures["voicing_agreement"].as_f64().unwrap();
    assert!(
        figures["both_voiced"].as_u64().unwrap() >= 300,
        "{name}: too few frames both call voiced to judge"
    );
    assert!(gross < 0.05, "{name}: gross pitch errors {gross}");
    assert!(median < 2.0, "{name}: median absolute error {median} Hz");
    assert!(voicing >= 0.90, "{name}: voicing agreement {voicing}");
}

#[test]
fn f0_voicing_and_voice_activity_agree_with_praat_pyin_and_webrtc() {
    if !common::python_with(&["parselmouth", "librosa", "webrtcvad", "soundfile"]) {
        return;
    }
    let Some(real) = recorded_speech() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let Some(synthetic) = synthetic_speech(dir.path()) else {
        return;
    };
    let script = common::repo().join("tests/python/audio_reference.py");
    let mut command = Command::new("python3");
    command
        .arg(script)
        .arg(env!("CARGO_BIN_EXE_tgm"))
        .arg(dir.path().join("work"))
        .arg("--real")
        .args(&real)
        .arg("--synthetic")
        .args(&synthetic);
    let output = command.output().unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let report: Value = serde_json::from_slice(&output.stdout).unwrap();
    eprintln!("{report:#}");
    for speech in ["real_speech", "synthetic_speech"] {
        for reference in ["vs_praat", "vs_pyin"] {
            assert_f0_agrees(&report, &[speech, reference]);
        }
        let vad = report[speech]["vad_vs_webrtc"].as_f64().unwrap();
        assert!(
            vad >= 0.90,
            "{speech}: voice activity agrees with WebRTC on {vad}"
        );
    }
    for reference in ["glottal_vs_truth", "glottal_vs_praat", "glottal_vs_pyin"] {
        assert_f0_agrees(&report, &[reference]);
    }
    let crosstalk = &report["crosstalk"][0];
    assert_eq!(crosstalk["bleed_db"], -16);
    let right = crosstalk["right_speaker"].as_f64().unwrap();
    assert!(
        right >= 0.90,
        "the right speaker wins on {right} of speech frames"
    );
}
