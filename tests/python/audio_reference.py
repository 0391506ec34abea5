"""Checks `tgm audio` against independent tools: Praat (parselmouth) and librosa's pYIN for F0 and
voicing, WebRTC's VAD for voice activity, and signals whose F0 and speaker are known by
construction.

Usage: audio_reference.py TGM_BINARY WORK_DIR --real SPEECH.wav... --synthetic SPEECH.wav...

The real speech is recorded (Debian's alsa-utils ships a person saying the names of the speaker
channels), the synthetic speech is espeak-ng's, made by the caller. Prints one JSON object of
measurements; the Rust test decides pass or fail from it. Nothing is downloaded.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import librosa
import numpy as np
import parselmouth
import soundfile
import webrtcvad

F0_MIN, F0_MAX = 60.0, 500.0
HOP = 0.010
RATE = 16000  # every signal is brought to one rate, which WebRTC's VAD accepts


def tgm_features(binary, wavs):
    """`tgm audio --json`: the header's configuration, and the hop lines."""
    out = subprocess.run([binary, "-q", "audio", "--json", *map(str, wavs)],
                         check=False, capture_output=True, text=True)
    if out.returncode not in (0, 3):
        raise SystemExit(f"tgm audio failed ({out.returncode}): {out.stderr}")
    lines = [json.loads(line) for line in out.stdout.splitlines()]
    assert all(line["format"] == "tgm-audio/1" for line in lines)
    header, hops, summary = lines[0], lines[1:-1], lines[-1]
    assert header["record"] == "header" and summary["record"] == "summary"
    assert all(hop["record"] == "hop" for hop in hops) and summary["hops"] == len(hops)
    configuration = header["configuration"]
    assert (configuration["f0_min"], configuration["f0_max"]) == (F0_MIN, F0_MAX)
    assert configuration["hop"] == HOP
    return hops


def write(path, samples):
    soundfile.write(str(path), np.asarray(samples, dtype=np.float32), RATE, subtype="PCM_16")
    return path


def padded_speech(path, seed):
    """A speech file at RATE, with half a second of faint noise on each side (a microphone is
    never digitally silent), so that voice activity has something to tell apart."""
    y, _ = librosa.load(str(path), sr=RATE, mono=True)
    y = 0.5 * y / max(1e-9, float(np.max(np.abs(y))))
    rng = np.random.default_rng(seed)
    pad = np.zeros(RATE // 2, dtype=np.float32)
    y = np.concatenate([pad, y, pad])
    return (y + rng.normal(0.0, 10 ** (-60 / 20), len(y))).astype(np.float32)


def glottal(seconds, seed):
    """A voiced signal of known F0: a pulse train gliding 90 → 240 Hz with a slow vibrato, each
    pulse ringing through two formants, with unvoiced gaps of noise. Returns samples and the
    true F0 (None when unvoiced) at each hop centre."""
    rng = np.random.default_rng(seed)
    n = int(seconds * RATE)
    t = np.arange(n) / RATE
    f0 = 90 + 150 * t / seconds + 6 * np.sin(2 * math.pi * 5 * t)
    voiced = (t % 1.0) < 0.75  # 0.75 s voiced, 0.25 s unvoiced, each second
    phase = np.cumsum(f0 / RATE)
    pulses = np.zeros(n)
    pulse_at = np.nonzero(np.diff(np.floor(phase)) > 0)[0] + 1
    pulses[pulse_at] = 1.0
    ring = np.arange(int(0.012 * RATE)) / RATE
    kernel = np.exp(-ring / 0.003) * (np.sin(2 * math.pi * 700 * ring)
                                      + 0.6 * np.sin(2 * math.pi * 1200 * ring))
    y = np.convolve(pulses, kernel)[:n] * 0.4
    y = np.where(voiced, y, rng.normal(0, 0.02, n))
    y += rng.normal(0, 10 ** (-60 / 20), n)
    truth = []
    for k in range(int(seconds / HOP)):
        c = k * HOP + HOP / 2
        i = int(c * RATE)
        # A hop counts as voiced only when its whole pitch window (±20 ms) is voiced.
        lo, hi = max(0, i - 320), min(n - 1, i + 320)
        truth.append(float(f0[i]) if voiced[lo] and voiced[hi] and voiced[i] else None)
    return y.astype(np.float32), truth


def praat_f0(path, times):
    pitch = parselmouth.Sound(str(path)).to_pitch_ac(time_step=HOP, pitch_floor=F0_MIN,
                                                     pitch_ceiling=F0_MAX)
    values = []
    for t in times:
        v = pitch.get_value_at_time(t)
        values.append(None if v is None or math.isnan(v) else float(v))
    return values


def pyin_f0(samples, times):
    """pYIN's F0 at the given times: its frames are centred on multiples of the hop, ours on
    the hops' centres, so the value is interpolated between the two neighbouring frames (when
    both are voiced; otherwise the nearer frame decides)."""
    hop = int(HOP * RATE)
    f0, voiced, _ = librosa.pyin(samples, fmin=F0_MIN, fmax=F0_MAX, sr=RATE,
                                 frame_length=1024, hop_length=hop, center=True)
    values = []
    for t in times:
        position = t * RATE / hop
        left = min(int(math.floor(position)), len(f0) - 1)
        right = min(left + 1, len(f0) - 1)
        weight = position - left
        def at(k):
            return float(f0[k]) if voiced[k] and not np.isnan(f0[k]) else None
        a, b = at(left), at(right)
        if a is not None and b is not None:
            values.append(a + weight * (b - a))
        else:
            values.append(a if weight < 0.5 else b)
    return values


def webrtc_speech(samples, mode=2):
    """WebRTC's decision for each 10 ms frame. Its noise model starts from defaults that call the
    first frames of a quiet signal speech, so it is first given half a second of the signal's
    own noise floor (−60 dBFS, as `padded_speech` adds), whose frames are then dropped."""
    vad = webrtcvad.Vad(mode)
    lead_in = np.random.default_rng(0).normal(0.0, 10 ** (-60 / 20), RATE // 2)
    signal = np.concatenate([lead_in, samples])
    pcm = (np.clip(signal, -1, 1) * 32767).astype("<i2").tobytes()
    frame = int(HOP * RATE) * 2
    decisions = [vad.is_speech(pcm[i:i + frame], RATE)
                 for i in range(0, len(pcm) - frame + 1, frame)]
    return decisions[len(lead_in) // int(HOP * RATE):]


def compare_f0(ours, reference):
    """Frame-by-frame agreement of two F0 tracks (None = unvoiced): the errors on the frames both
    call voiced, and how many frames agree on voicing. `figures` turns this into the issue's
    measures; tracks of several files are pooled by adding these up."""
    both = [(a, b) for a, b in zip(ours, reference) if a is not None and b is not None]
    return {
        "frames": len(ours),
        "voicing_agreed": sum((a is None) == (b is None) for a, b in zip(ours, reference)),
        "errors_hz": [abs(a - b) for a, b in both],
        "gross": sum(abs(a - b) / b > 0.2 for a, b in both),
    }


def pooled(parts):
    """The pooled comparison of several files, frame-weighted (the issue's figures are over
    frames, so the median is over every frame both call voiced, not a median of medians)."""
    return {
        "frames": sum(p["frames"] for p in parts),
        "voicing_agreed": sum(p["voicing_agreed"] for p in parts),
        "errors_hz": [e for p in parts for e in p["errors_hz"]],
        "gross": sum(p["gross"] for p in parts),
    }


def figures(comparison):
    errors = comparison["errors_hz"]
    frames = comparison["frames"]
    return {
        "frames": frames,
        "both_voiced": len(errors),
        "gross_error_share": comparison["gross"] / len(errors) if errors else None,
        "median_abs_error_hz": float(np.median(errors)) if errors else None,
        "voicing_agreement": comparison["voicing_agreed"] / frames if frames else None,
    }


def speech_figures(binary, work, files, seed):
    """F0 and voicing against Praat and pYIN, voice activity against WebRTC, pooled over `files`."""
    vs_praat, vs_pyin, vad_agreed, vad_frames = [], [], 0, 0
    for index, source in enumerate(files):
        samples = padded_speech(source, seed + index)
        wav = write(work / f"speech-{seed + index}.wav", samples)
        hops = tgm_features(binary, [wav])
        times = [h["time"] for h in hops]
        ours = [h["pitch"][0] for h in hops]
        vs_praat.append(compare_f0(ours, praat_f0(wav, times)))
        vs_pyin.append(compare_f0(ours, pyin_f0(samples, times)))
        reference = webrtc_speech(samples)
        speaking = [h["speaking"][0] for h in hops][:len(reference)]
        vad_agreed += sum(a == b for a, b in zip(speaking, reference))
        vad_frames += len(speaking)
    return {
        "files": [p.name for p in files],
        "vs_praat": figures(pooled(vs_praat)),
        "vs_pyin": figures(pooled(vs_pyin)),
        "vad_vs_webrtc": vad_agreed / vad_frames,
        "vad_frames": vad_frames,
    }


def crosstalk(binary, work, speech_files, bleed_db):
    """Three close-talk microphones: each wearer speaks in turn (and two overlap once); every
    microphone hears the others `bleed_db` down, plus its own noise. Over the frames where one
    person speaks (WebRTC's most aggressive mode on each clean voice), the share where that
    person's microphone is the loudest of those flagged speaking, and the stricter share where it
    is the only one flagged (no bleed taken for speech)."""
    rng = np.random.default_rng(5)
    voices = [padded_speech(speech_files[i % len(speech_files)], 10 + i) for i in range(3)]
    gap = int(0.3 * RATE)
    starts, position = [], 0
    for voice in voices:
        starts.append(position)
        position += len(voice) + gap
    overlap = starts[1] + len(voices[1]) // 2  # voice 0 again, over voice 1
    length = position + RATE
    own = np.zeros((3, length), dtype=np.float64)
    for who, start in enumerate(starts):
        own[who, start:start + len(voices[who])] += voices[who]
    own[0, overlap:overlap + len(voices[0])] += voices[0][:length - overlap]
    bleed = 10 ** (bleed_db / 20)
    microphones = []
    for i in range(3):
        mix = own[i] + bleed * sum(own[j] for j in range(3) if j != i)
        mix += rng.normal(0, 10 ** (-58 / 20), length)
        microphones.append(write(work / f"crosstalk{bleed_db}-{i}.wav", mix))
    hops = tgm_features(binary, microphones)
    truth = [webrtc_speech(own[i].astype(np.float32), mode=3) for i in range(3)]
    frames = min(len(hops), len(truth[0]))
    loudest, alone, counted = 0, 0, 0
    for k in range(frames):
        speakers = [i for i in range(3) if truth[i][k]]
        if len(speakers) != 1:
            continue
        counted += 1
        flagged = [i for i in range(3) if hops[k]["speaking"][i]]
        if flagged:
            loudest += max(flagged, key=lambda i: hops[k]["energy"][i]) == speakers[0]
            alone += flagged == speakers
    return {"bleed_db": bleed_db, "frames": counted,
            "right_speaker": loudest / counted, "right_speaker_alone": alone / counted}


def main():
    binary, work = sys.argv[1], Path(sys.argv[2])
    arguments = sys.argv[3:]
    split = arguments.index("--synthetic")
    real = [Path(p) for p in arguments[1:split]]
    synthetic = [Path(p) for p in arguments[split + 1:]]
    assert arguments[0] == "--real" and real and synthetic
    work.mkdir(parents=True, exist_ok=True)
    results = {
        "real_speech": speech_figures(binary, work, real, 0),
        "synthetic_speech": speech_figures(binary, work, synthetic, 100),
    }

    # Known F0.
    samples, truth = glottal(6.0, 99)
    wav = write(work / "glottal.wav", samples)
    hops = tgm_features(binary, [wav])
    ours = [h["pitch"][0] for h in hops][:len(truth)]
    times = [h["time"] for h in hops][:len(truth)]
    results["glottal_vs_truth"] = figures(compare_f0(ours, truth))
    results["glottal_vs_praat"] = figures(compare_f0(ours, praat_f0(wav, times)))
    results["glottal_vs_pyin"] = figures(compare_f0(ours, pyin_f0(samples, times)))

    results["crosstalk"] = [crosstalk(binary, work, real, bleed) for bleed in (-16, -10)]
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
