//! Running summary statistics (count, mean, population std, min, max) in constant memory.
//!
//! Turn features summarise every message or frame of a turn, but the pipeline must not keep the
//! turn's history, so each statistic is folded in as it arrives. The mean and the sum of squared
//! deviations use Welford's update (and Chan et al.'s formula to merge two partial summaries),
//! which stays accurate where the naive `Σx² − n·mean²` cancels catastrophically (dBFS energies
//! around −40 with a spread of a few dB).

/// Summary of a stream of finite values; empty until the first value.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunningStats {
    count: u64,
    mean: f64,
    /// Sum of squared deviations from the running mean (Welford's M2).
    squared_deviations: f64,
    min: f64,
    max: f64,
}

/// The four statistics the contract reports for a summarised quantity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    pub mean: f64,
    /// Population standard deviation (divides by n, not n − 1).
    pub std: f64,
    pub min: f64,
    pub max: f64,
}

impl RunningStats {
    /// Fold in one value.
    pub fn push(&mut self, value: f64) {
        if self.count == 0 {
            self.min = value;
            self.max = value;
        } else {
            self.min = self.min.min(value);
            self.max = self.max.max(value);
        }
        self.count += 1;
        let delta = value - self.mean;
        self.mean += delta / self.count as f64;
        self.squared_deviations += delta * (value - self.mean);
    }

    /// Fold in another summary, as if its values had been pushed here.
    pub fn merge(&mut self, other: &RunningStats) {
        if other.count == 0 {
            return;
        }
        if self.count == 0 {
            *self = *other;
            return;
        }
        let count = self.count + other.count;
        let delta = other.mean - self.mean;
        let other_weight = other.count as f64 / count as f64;
        self.mean += delta * other_weight;
        self.squared_deviations +=
            other.squared_deviations + delta * delta * self.count as f64 * other_weight;
        self.min = self.min.min(other.min);
        self.max = self.max.max(other.max);
        self.count = count;
    }

    /// Number of values folded in.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The mean, or `None` while empty.
    pub fn mean(&self) -> Option<f64> {
        (self.count > 0).then_some(self.mean)
    }

    /// Mean, population std, min and max, or `None` while empty.
    pub fn summary(&self) -> Option<Summary> {
        if self.count == 0 {
            return None;
        }
        // Rounding can leave M2 a hair below zero for constant input; the std is 0 then.
        let variance = (self.squared_deviations / self.count as f64).max(0.0);
        Some(Summary {
            mean: self.mean,
            std: variance.sqrt(),
            min: self.min,
            max: self.max,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
    }

    #[test]
    fn empty_has_no_summary() {
        let stats = RunningStats::default();
        assert_eq!(stats.count(), 0);
        assert_eq!(stats.mean(), None);
        assert_eq!(stats.summary(), None);
    }

    #[test]
    fn population_std_of_a_small_sample() {
        // 2, 4, 4, 4, 5, 5, 7, 9: mean 40/8 = 5; squared deviations 9+1+1+1+0+0+4+16 = 32;
        // population variance 32/8 = 4, std 2.
        let mut stats = RunningStats::default();
        for value in [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0] {
            stats.push(value);
        }
        let summary = stats.summary().expect("values were pushed");
        assert!(close(summary.mean, 5.0));
        assert!(close(summary.std, 2.0));
        assert_eq!(summary.min, 2.0);
        assert_eq!(summary.max, 9.0);
    }

    #[test]
    fn single_value_has_zero_std() {
        let mut stats = RunningStats::default();
        stats.push(-41.5);
        let summary = stats.summary().expect("one value");
        assert_eq!((summary.mean, summary.std), (-41.5, 0.0));
        assert_eq!((summary.min, summary.max), (-41.5, -41.5));
    }

    #[test]
    fn merge_equals_pushing_everything() {
        // {1, 2} and {3, 4, 10}: together mean 20/5 = 4, squared deviations 9+4+1+0+36 = 50,
        // variance 50/5 = 10.
        let mut left = RunningStats::default();
        let mut right = RunningStats::default();
        for value in [1.0, 2.0] {
            left.push(value);
        }
        for value in [3.0, 4.0, 10.0] {
            right.push(value);
        }
        left.merge(&right);
        let summary = left.summary().expect("values were merged");
        assert_eq!(left.count(), 5);
        assert!(close(summary.mean, 4.0));
        assert!(close(summary.std, 10f64.sqrt()));
        assert_eq!((summary.min, summary.max), (1.0, 10.0));

        let mut empty = RunningStats::default();
        empty.merge(&left);
        assert_eq!(empty, left);
        left.merge(&RunningStats::default());
        assert_eq!(empty, left);
    }

    #[test]
    fn large_offset_does_not_cancel() {
        // 1e9 + {0, 1, 2}: variance 2/3 whatever the offset.
        let mut stats = RunningStats::default();
        for value in [1e9, 1e9 + 1.0, 1e9 + 2.0] {
            stats.push(value);
        }
        let std = stats.summary().expect("values").std;
        assert!((std - (2.0f64 / 3.0).sqrt()).abs() < 1e-9);
    }
}
