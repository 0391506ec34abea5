//! Head-facing cosine and distance between two people (contract section 4, edge features).

use super::EdgeFeatures;
use crate::model::HeadPose;
use crate::stats::RunningStats;

/// The head's facing direction: its +x axis (REP 103) rotated by the orientation quaternion
/// (x, y, z, w). Written for a quaternion of any length, the result is the rotated axis scaled by
/// |q|², which leaves every cosine unchanged, so trackers that send slightly denormalised
/// quaternions need no special care. A zero quaternion gives the zero vector.
pub fn facing_direction(orientation: [f64; 4]) -> [f64; 3] {
    let [x, y, z, w] = orientation;
    [
        w * w + x * x - y * y - z * z,
        2.0 * (x * y + z * w),
        2.0 * (x * z - y * w),
    ]
}

fn difference(to: [f64; 3], from: [f64; 3]) -> [f64; 3] {
    [to[0] - from[0], to[1] - from[1], to[2] - from[2]]
}

fn norm(vector: [f64; 3]) -> f64 {
    vector.iter().map(|c| c * c).sum::<f64>().sqrt()
}

/// Euclidean distance between two heads, metres.
pub fn head_distance(from: &HeadPose, to: &HeadPose) -> f64 {
    norm(difference(to.position, from.position))
}

/// Cosine of the angle between `from`'s facing direction and the vector from `from`'s head to
/// `to`'s head; `None` when either vector is zero (heads at the same point, or a zero quaternion),
/// where no angle exists.
pub fn facing_cosine(from: &HeadPose, to: &HeadPose) -> Option<f64> {
    let facing = facing_direction(from.orientation);
    let towards = difference(to.position, from.position);
    let lengths = norm(facing) * norm(towards);
    if lengths == 0.0 || !lengths.is_finite() {
        return None;
    }
    let dot: f64 = facing.iter().zip(towards).map(|(a, b)| a * b).sum();
    // Rounding can push |cos| a hair past 1 for collinear vectors.
    Some((dot / lengths).clamp(-1.0, 1.0))
}

/// One ordered pair's facing and distance over the frames of a turn where both heads are tracked.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EdgeAccumulator {
    facing: RunningStats,
    distance: RunningStats,
}

impl EdgeAccumulator {
    /// Fold in one frame in which both heads are tracked.
    pub fn push(&mut self, from: &HeadPose, to: &HeadPose) {
        if let Some(cosine) = facing_cosine(from, to) {
            self.facing.push(cosine);
        }
        self.distance.push(head_distance(from, to));
    }

    /// The edge's five features; null where no frame had both heads.
    pub fn features(&self, source: usize, target: usize) -> EdgeFeatures {
        let facing = self.facing.summary();
        EdgeFeatures {
            source,
            target,
            facing_mean: facing.map(|s| s.mean),
            facing_std: facing.map(|s| s.std),
            facing_min: facing.map(|s| s.min),
            facing_max: facing.map(|s| s.max),
            distance: self.distance.mean(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn head(position: [f64; 3], orientation: [f64; 4]) -> HeadPose {
        HeadPose {
            participant: 0,
            position,
            orientation,
        }
    }

    const IDENTITY: [f64; 4] = [0.0, 0.0, 0.0, 1.0];

    fn yaw(angle: f64) -> [f64; 4] {
        [0.0, 0.0, (angle / 2.0).sin(), (angle / 2.0).cos()]
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn facing_direction_is_the_rotated_x_axis() {
        assert_eq!(facing_direction(IDENTITY), [1.0, 0.0, 0.0]);
        // A 90° yaw about +z turns +x into +y.
        let turned = facing_direction(yaw(std::f64::consts::FRAC_PI_2));
        assert!(close(turned[0], 0.0) && close(turned[1], 1.0) && close(turned[2], 0.0));
        // A doubled quaternion gives the same direction, 4 times as long.
        let doubled = facing_direction([0.0, 0.0, 2.0 * 0.5f64.sqrt(), 2.0 * 0.5f64.sqrt()]);
        assert!(close(doubled[1], 4.0));
    }

    #[test]
    fn cosines_by_hand() {
        let origin_facing_x = head([0.0, 0.0, 0.0], IDENTITY);
        // Target at (1, 1, 0): 45° off the facing axis, cos = 1/√2.
        let diagonal = head([1.0, 1.0, 0.0], IDENTITY);
        let cosine = facing_cosine(&origin_facing_x, &diagonal).expect("distinct heads");
        assert!(close(cosine, 0.5f64.sqrt()));
        // Straight behind: −1. Straight ahead: 1.
        let behind = head([-2.0, 0.0, 0.0], IDENTITY);
        assert!(close(
            facing_cosine(&origin_facing_x, &behind).expect("distinct"),
            -1.0
        ));
        let ahead = head([3.0, 0.0, 0.0], IDENTITY);
        assert!(close(
            facing_cosine(&origin_facing_x, &ahead).expect("distinct"),
            1.0
        ));
        // Facing +y (90° yaw), a target on the −x side is perpendicular: 0.
        let facing_y = head([0.0, 0.0, 0.0], yaw(std::f64::consts::FRAC_PI_2));
        assert!(close(
            facing_cosine(&facing_y, &behind).expect("distinct"),
            0.0
        ));
        assert!(close(
            head_distance(&origin_facing_x, &diagonal),
            2f64.sqrt()
        ));
    }

    #[test]
    fn coincident_heads_have_no_angle() {
        let a = head([1.0, 2.0, 3.0], IDENTITY);
        assert_eq!(facing_cosine(&a, &a), None);
        assert_eq!(head_distance(&a, &a), 0.0);
    }

    #[test]
    fn edge_over_two_frames() {
        // Frame 1: j straight ahead at 2 m (cos 1); frame 2: j at (1, 1, 0), √2 m (cos 1/√2).
        // mean (1 + 1/√2)/2, population std (1 − 1/√2)/2, distance (2 + √2)/2.
        let from = head([0.0, 0.0, 0.0], IDENTITY);
        let mut edge = EdgeAccumulator::default();
        edge.push(&from, &head([2.0, 0.0, 0.0], IDENTITY));
        edge.push(&from, &head([1.0, 1.0, 0.0], IDENTITY));
        let features = edge.features(0, 1);
        let r = 0.5f64.sqrt();
        assert!(close(
            features.facing_mean.expect("two frames"),
            (1.0 + r) / 2.0
        ));
        assert!(close(
            features.facing_std.expect("two frames"),
            (1.0 - r) / 2.0
        ));
        assert!(close(features.facing_min.expect("two frames"), r));
        assert!(close(features.facing_max.expect("two frames"), 1.0));
        assert!(close(
            features.distance.expect("two frames"),
            (2.0 + 2f64.sqrt()) / 2.0
        ));
    }

    #[test]
    fn heads_never_tracked_gives_nulls() {
        let features = EdgeAccumulator::default().features(1, 0);
        assert_eq!((features.source, features.target), (1, 0));
        assert_eq!(features.values(), [None; 5]);
    }
}
