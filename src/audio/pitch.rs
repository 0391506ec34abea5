//! F0 by YIN (de Cheveigné & Kawahara 2002, "YIN, a fundamental frequency estimator for speech
//! and music", JASA 111(4)), the estimator behind the paper's teenager dataset.
//!
//! For one analysis window the estimator computes, for every lag τ up to the longest period
//! allowed (`sample_rate / f0_min`):
//!
//! 1. the difference function d(τ) = Σ_{j<W} (x_j − x_{j+τ})², with W the integration window
//!    (at least the longest period);
//! 2. its cumulative mean normalised form d'(τ) = d(τ) / ((1/τ) Σ_{k=1..τ} d(k)), d'(0) = 1, which
//!    removes YIN's bias towards τ = 0 and puts the voicing threshold on a fixed scale;
//! 3. the first lag in the allowed range whose d' dips below the threshold, followed down to its
//!    local minimum (taking the *first* dip is what keeps YIN off sub-harmonics); when no dip
//!    is that deep, the deepest local minimum if it is below the voicing threshold (the paper's
//!    fallback to the global minimum, bounded so that noise stays unvoiced: breathy and mixed
//!    excitation, voiced consonants, is periodic but less so than a vowel);
//! 4. a parabola through d' at that lag and its neighbours, for a lag finer than one sample.
//!
//! A window with no local minimum below the voicing threshold is unvoiced. d is computed from an autocorrelation by
//! FFT (d(τ) = e₀ + e_τ − 2r(τ), with e the energies of the W samples from 0 and from τ): the
//! direct sum costs W·τ_max products per hop (some 71,000 at 16 kHz, 640,000 at 48 kHz), the FFT
//! a few thousand operations, so that one core extracts several hundred times faster than real
//! time at 16 kHz (BENCHMARKS.md).

use realfft::{num_complex::Complex, ComplexToReal, RealFftPlanner, RealToComplex};
use std::sync::Arc;

/// A YIN estimator for one sample rate and F0 range, with its FFT plans and scratch buffers
/// (reused from window to window, so estimating allocates nothing).
pub struct Yin {
    sample_rate: f64,
    f0_min: f64,
    f0_max: f64,
    threshold: f64,
    voicing_threshold: f64,
    /// Shortest and longest lag searched, in samples.
    lag_min: usize,
    lag_max: usize,
    /// W, the integration window, in samples.
    integration: usize,
    forward: Arc<dyn RealToComplex<f64>>,
    inverse: Arc<dyn ComplexToReal<f64>>,
    window: Vec<f64>,
    /// The FFT's input, overwritten by it: a copy of `window`.
    scratch: Vec<f64>,
    /// The first W samples of the window, zero-padded (also overwritten by the FFT).
    head: Vec<f64>,
    window_spectrum: Vec<Complex<f64>>,
    head_spectrum: Vec<Complex<f64>>,
    correlation: Vec<f64>,
    normalised: Vec<f64>,
}

/// One window's estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PitchEstimate {
    /// F0 in Hz; `None` when the window is unvoiced.
    pub f0: Option<f64>,
    /// d' at the chosen lag (0 = perfectly periodic, ≥ the threshold = unvoiced): YIN's
    /// aperiodicity, kept for diagnostics and tuning.
    pub aperiodicity: f64,
}

impl Yin {
    /// `threshold` is YIN's absolute threshold on d' (the paper uses 0.1; close-talk speech with
    /// breath and room noise wants more: the default, 0.3, is the one whose voicing agrees best
    /// with Praat's and pYIN's, README.md "tgm audio").
    ///
    /// `voicing_threshold` bounds the fallback to the deepest minimum (at most `threshold`
    /// turns it off); `integration` is W in seconds, lengthened to the longest period if shorter.
    pub fn new(
        sample_rate: f64,
        f0_min: f64,
        f0_max: f64,
        threshold: f64,
        voicing_threshold: f64,
        integration: f64,
    ) -> Yin {
        let lag_min = ((sample_rate / f0_max).floor() as usize).max(2);
        let lag_max = ((sample_rate / f0_min).ceil() as usize).max(lag_min + 1);
        let integration = ((integration * sample_rate).round() as usize).max(lag_max);
        let length = integration + lag_max + 2;
        let fft_length = length.next_power_of_two();
        let mut planner = RealFftPlanner::<f64>::new();
        let forward = planner.plan_fft_forward(fft_length);
        let inverse = planner.plan_fft_inverse(fft_length);
        let window_spectrum = forward.make_output_vec();
        let head_spectrum = forward.make_output_vec();
        Yin {
            sample_rate,
            f0_min,
            f0_max,
            threshold,
            voicing_threshold,
            lag_min,
            lag_max,
            integration,
            window: vec![0.0; fft_length],
            scratch: vec![0.0; fft_length],
            head: vec![0.0; fft_length],
            window_spectrum,
            head_spectrum,
            correlation: vec![0.0; fft_length],
            normalised: vec![0.0; lag_max + 2],
            forward,
            inverse,
        }
    }

    /// How many samples [`Yin::estimate`] reads, the analysis window: the integration window W
    /// plus every lag up to one past the longest (for the parabola's right-hand neighbour).
    pub fn window_length(&self) -> usize {
        self.integration + self.lag_max + 2
    }

    /// Estimates F0 over `samples`, which must hold [`Yin::window_length`] samples (a shorter
    /// slice is padded with silence, a longer one is cut).
    pub fn estimate(&mut self, samples: &[f32]) -> PitchEstimate {
        if self.normalise(samples) {
            self.pick()
        } else {
            PitchEstimate {
                f0: None,
                aperiodicity: 1.0,
            }
        }
    }

    /// Fills `normalised` with d'(τ) for τ in 0..=lag_max + 1. False only if the FFT refused its
    /// buffers, which are sized once in [`Yin::new`] for its plans: it cannot happen, and a
    /// window without d' is unvoiced rather than a panic.
    fn normalise(&mut self, samples: &[f32]) -> bool {
        let integration = self.integration;
        let length = self.window_length();
        let lags = self.lag_max + 2;
        for (slot, i) in self.window.iter_mut().zip(0..) {
            *slot = if i < length {
                samples.get(i).map_or(0.0, |&x| f64::from(x))
            } else {
                0.0
            };
        }
        for (slot, i) in self.head.iter_mut().zip(0..) {
            *slot = if i < integration { self.window[i] } else { 0.0 };
        }
        self.scratch.copy_from_slice(&self.window);
        // r(τ) = Σ_{j<W} x_j·x_{j+τ}: the cross-correlation of the first W samples with the whole
        // window. No circular wrap reaches τ < lags, since j + τ < W + lags ≤ the FFT length.
        let scale = 1.0 / self.window.len() as f64;
        if self
            .forward
            .process(&mut self.scratch, &mut self.window_spectrum)
            .is_err()
            || self
                .forward
                .process(&mut self.head, &mut self.head_spectrum)
                .is_err()
        {
            return false;
        }
        for (w, h) in self.window_spectrum.iter_mut().zip(&self.head_spectrum) {
            *w *= h.conj();
        }
        // The inverse of a real signal's spectrum: the first and last bins' imaginary parts are
        // zero in exact arithmetic; rounding leaves a trace that realfft refuses.
        if let Some(first) = self.window_spectrum.first_mut() {
            first.im = 0.0;
        }
        if let Some(last) = self.window_spectrum.last_mut() {
            last.im = 0.0;
        }
        if self
            .inverse
            .process(&mut self.window_spectrum, &mut self.correlation)
            .is_err()
        {
            return false;
        }
        let x = &self.window[..length];
        let energy_head: f64 = x[..integration].iter().map(|v| v * v).sum();
        let mut energy_lagged = energy_head;
        let mut running_sum = 0.0;
        self.normalised[0] = 1.0;
        for lag in 1..lags {
            energy_lagged +=
                x[lag + integration - 1] * x[lag + integration - 1] - x[lag - 1] * x[lag - 1];
            let difference =
                (energy_head + energy_lagged - 2.0 * self.correlation[lag] * scale).max(0.0);
            running_sum += difference;
            self.normalised[lag] = if running_sum > 0.0 {
                difference * lag as f64 / running_sum
            } else {
                1.0
            };
        }
        true
    }

    fn pick(&self) -> PitchEstimate {
        let d = &self.normalised;
        let mut chosen = None;
        let mut lag = self.lag_min;
        while lag <= self.lag_max {
            if d[lag] < self.threshold {
                while lag < self.lag_max && d[lag + 1] < d[lag] {
                    lag += 1;
                }
                chosen = Some(lag);
                break;
            }
            lag += 1;
        }
        // No dip below the threshold: the deepest local minimum, if deep enough to be a voice.
        let deepest = (self.lag_min..=self.lag_max)
            .filter(|&lag| d[lag] <= d[lag - 1] && d[lag] <= d[lag + 1])
            .min_by(|&a, &b| d[a].total_cmp(&d[b]));
        let chosen = chosen.or(deepest.filter(|&lag| d[lag] < self.voicing_threshold));
        let Some(lag) = chosen else {
            let aperiodicity = d[self.lag_min..=self.lag_max]
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
            return PitchEstimate {
                f0: None,
                aperiodicity,
            };
        };
        let (left, centre, right) = (d[lag - 1], d[lag], d[lag + 1]);
        let curvature = left - 2.0 * centre + right;
        let shift = if curvature > 0.0 {
            (0.5 * (left - right) / curvature).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        let f0 = self.sample_rate / (lag as f64 + shift);
        let in_range = (self.f0_min..=self.f0_max).contains(&f0);
        PitchEstimate {
            f0: in_range.then_some(f0),
            aperiodicity: centre,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// A glottal-pulse-like signal: a pulse train at `f0` (each pulse a decaying two-formant
    /// resonance), the shape whose F0 is known exactly by construction.
    pub(crate) fn voiced(f0: f64, sample_rate: f64, samples: usize) -> Vec<f32> {
        let period = sample_rate / f0;
        (0..samples)
            .map(|i| {
                let t = i as f64;
                let phase = t % period;
                let decay = (-phase / (0.004 * sample_rate)).exp();
                let formants = (2.0 * PI * 700.0 * phase / sample_rate).sin()
                    + 0.5 * (2.0 * PI * 1200.0 * phase / sample_rate).sin();
                (0.3 * decay * formants) as f32
            })
            .collect()
    }

    fn estimate_of(signal: &[f32], sample_rate: f64) -> PitchEstimate {
        let mut yin = Yin::new(sample_rate, 60.0, 500.0, 0.15, 0.15, 0.0);
        let length = yin.window_length();
        yin.estimate(&signal[..length])
    }

    #[test]
    fn a_pure_tone_reads_its_frequency() {
        let rate = 16_000.0;
        for f0 in [80.0, 123.4, 200.0, 333.0, 480.0] {
            let tone: Vec<f32> = (0..2000)
                .map(|i| (0.5 * (2.0 * PI * f0 * i as f64 / rate).sin()) as f32)
                .collect();
            let estimate = estimate_of(&tone, rate).f0.expect("a tone is voiced");
            assert!((estimate - f0).abs() < 0.5, "{f0} Hz read as {estimate}");
        }
    }

    #[test]
    fn a_pulse_train_reads_its_f0_not_a_formant_or_subharmonic() {
        let rate = 16_000.0;
        for f0 in [65.0, 110.0, 180.0, 250.0, 400.0] {
            let signal = voiced(f0, rate, 3000);
            let estimate = estimate_of(&signal, rate).f0.expect("voiced");
            assert!(
                (estimate - f0).abs() / f0 < 0.01,
                "{f0} Hz read as {estimate}"
            );
        }
    }

    #[test]
    fn noise_and_silence_are_unvoiced() {
        let rate = 16_000.0;
        let mut state = 12_345u64;
        let noise: Vec<f32> = (0..2000)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state as f64 / u64::MAX as f64 - 0.5) as f32
            })
            .collect();
        assert_eq!(estimate_of(&noise, rate).f0, None);
        assert_eq!(estimate_of(&[0.0; 2000], rate).f0, None);
    }

    #[test]
    fn the_normalised_difference_is_the_direct_sum_of_its_definition() {
        // d(τ) = Σ_{j<W} (x_j − x_{j+τ})² summed term by term, then d'(τ) = d(τ)·τ / Σ_{k≤τ} d(k),
        // against the FFT route, on a voiced signal with noise and on one cut short (padded).
        let rate = 16_000.0;
        let mut yin = Yin::new(rate, 60.0, 500.0, 0.3, 0.5, 0.025);
        let mut state = 99u64;
        let signal: Vec<f32> = voiced(137.0, rate, 600)
            .iter()
            .map(|&x| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                x + 0.05 * (state as f64 / u64::MAX as f64 - 0.5) as f32
            })
            .collect();
        for samples in [&signal[..], &signal[..300]] {
            let mut x = vec![0.0f64; yin.window_length()];
            for (slot, &sample) in x.iter_mut().zip(samples) {
                *slot = f64::from(sample);
            }
            let width = yin.integration;
            let mut running = 0.0;
            let mut expected = vec![1.0];
            for lag in 1..yin.lag_max + 2 {
                let d: f64 = (0..width).map(|j| (x[j] - x[j + lag]).powi(2)).sum();
                running += d;
                expected.push(d * lag as f64 / running);
            }
            assert!(yin.normalise(samples));
            for (lag, (&got, &want)) in yin.normalised.iter().zip(&expected).enumerate() {
                assert!((got - want).abs() < 1e-9, "τ = {lag}: {got} against {want}");
            }
        }
    }

    #[test]
    fn the_window_is_the_integration_window_and_every_lag() {
        // ⌈16000/60⌉ = 267 samples: lags up to 268. W = 32 ms = 512 samples, or at least 267.
        let yin = Yin::new(16_000.0, 60.0, 500.0, 0.1, 0.1, 0.032);
        assert_eq!(yin.window_length(), 512 + 267 + 2);
        let short = Yin::new(16_000.0, 60.0, 500.0, 0.1, 0.1, 0.005);
        assert_eq!(short.window_length(), 267 + 267 + 2);
    }
}
