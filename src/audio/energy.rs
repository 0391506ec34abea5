//! Frame energy in dBFS: the RMS of a window of samples, relative to a full-scale signal.
//!
//! Samples are floats with full scale at ±1.0, so a full-scale square wave reads 0 dBFS and a
//! full-scale sine −3.01 dBFS (its RMS is 1/√2). Digital silence has no logarithm; it reads
//! [`SILENCE_DBFS`], well below any real microphone's noise floor, so every value stays finite as
//! the contract requires.

/// The energy of a window with no signal at all (or one too quiet to tell from none).
pub const SILENCE_DBFS: f64 = -120.0;

/// RMS energy of `window` in dBFS, never below [`SILENCE_DBFS`]. An empty window is silence.
pub fn rms_dbfs(window: &[f32]) -> f64 {
    if window.is_empty() {
        return SILENCE_DBFS;
    }
    let sum_of_squares: f64 = window.iter().map(|&x| f64::from(x) * f64::from(x)).sum();
    let mean_square = sum_of_squares / window.len() as f64;
    // 10·log10 of the mean square is 20·log10 of the RMS, without the square root.
    let dbfs = 10.0 * mean_square.log10();
    if dbfs.is_finite() {
        dbfs.max(SILENCE_DBFS)
    } else {
        SILENCE_DBFS
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_scale_square_wave_is_zero_dbfs() {
        let square: Vec<f32> = (0..400)
            .map(|i| if i % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        assert!(rms_dbfs(&square).abs() < 1e-12);
    }

    #[test]
    fn full_scale_sine_is_minus_three_dbfs() {
        // 400 samples hold exactly 10 periods, so the mean square is exactly 1/2.
        let sine: Vec<f32> = (0..400)
            .map(|i| (2.0 * std::f64::consts::PI * i as f64 / 40.0).sin() as f32)
            .collect();
        let expected = 20.0 * (1.0 / 2f64.sqrt()).log10(); // −3.0103
        assert!((rms_dbfs(&sine) - expected).abs() < 1e-6);
    }

    #[test]
    fn a_tenth_of_full_scale_is_minus_twenty() {
        let dc = vec![0.1f32; 250];
        assert!((rms_dbfs(&dc) + 20.0).abs() < 1e-5);
    }

    #[test]
    fn silence_and_empty_windows_are_finite() {
        assert_eq!(rms_dbfs(&[0.0; 400]), SILENCE_DBFS);
        assert_eq!(rms_dbfs(&[]), SILENCE_DBFS);
        assert_eq!(rms_dbfs(&[1e-30; 10]), SILENCE_DBFS);
    }
}
