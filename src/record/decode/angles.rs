//! Head orientations given as angles (yaw, pitch, roll) instead of a quaternion, turned into the
//! quaternion the contract's head poses carry.
//!
//! The axes are REP 103's for a head: +x out of the face, +y to its left, +z up. Yaw turns about
//! z, pitch about y, roll about x, each by the right-hand rule (a positive yaw turns the face to
//! its left; a positive pitch turns +x towards −z, so the face looks down). The rotations are
//! intrinsic, applied in the map's `order`: the default `"zyx"` (yaw, then pitch about the turned
//! y, then roll) is ROS's roll-pitch-yaw (tf2's `setRPY`), and aerospace's yaw-pitch-roll.

use serde::Deserialize;

/// The unit of a map's angle fields.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AngleUnit {
    Radians,
    Degrees,
}

impl AngleUnit {
    pub fn to_radians(self, angle: f64) -> f64 {
        match self {
            AngleUnit::Radians => angle,
            AngleUnit::Degrees => angle.to_radians(),
        }
    }
}

/// One of the three axes of a head.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    X,
    Y,
    Z,
}

/// The order of the three intrinsic rotations, as the map writes it (`"zyx"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AxisOrder(pub [Axis; 3]);

impl AxisOrder {
    pub const YAW_PITCH_ROLL: AxisOrder = AxisOrder([Axis::Z, Axis::Y, Axis::X]);

    /// `"zyx"` or another order of the three letters, each once.
    pub fn parse(text: &str) -> Result<AxisOrder, String> {
        let axes: Vec<Axis> = text
            .chars()
            .map(|letter| match letter.to_ascii_lowercase() {
                'x' => Ok(Axis::X),
                'y' => Ok(Axis::Y),
                'z' => Ok(Axis::Z),
                _ => Err(()),
            })
            .collect::<Result<_, ()>>()
            .map_err(|()| format!("order {text:?}: the axes are x, y and z"))?;
        match axes.as_slice() {
            &[a, b, c] if a != b && b != c && a != c => Ok(AxisOrder([a, b, c])),
            _ => Err(format!(
                "order {text:?} names each of x, y and z once (\"zyx\": yaw, then pitch, then \
                 roll)"
            )),
        }
    }
}

/// The quaternion `[x, y, z, w]` of a head turned by `yaw`, `pitch` and `roll` (radians) about
/// z, y and x, composed intrinsically in `order`.
pub fn quaternion(order: AxisOrder, yaw: f64, pitch: f64, roll: f64) -> [f64; 4] {
    let about = |axis: Axis| {
        let angle = match axis {
            Axis::Z => yaw,
            Axis::Y => pitch,
            Axis::X => roll,
        };
        let (sin, cos) = (angle / 2.0).sin_cos();
        match axis {
            Axis::X => [sin, 0.0, 0.0, cos],
            Axis::Y => [0.0, sin, 0.0, cos],
            Axis::Z => [0.0, 0.0, sin, cos],
        }
    };
    let [first, second, third] = order.0;
    multiply(multiply(about(first), about(second)), about(third))
}

/// The Hamilton product `a b` of quaternions `[x, y, z, w]`: the rotation `b`, then `a`, seen
/// from outside; or intrinsically `a` first, then `b` about the turned axes.
fn multiply(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

    fn close(a: [f64; 4], b: [f64; 4]) -> bool {
        // q and −q are one rotation.
        let same = a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-12);
        let opposite = a.iter().zip(&b).all(|(x, y)| (x + y).abs() < 1e-12);
        same || opposite
    }

    /// Where the rotation `q` takes the vector `v`: q v q*.
    fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
        let conjugate = [-q[0], -q[1], -q[2], q[3]];
        let turned = multiply(multiply(q, [v[0], v[1], v[2], 0.0]), conjugate);
        [turned[0], turned[1], turned[2]]
    }

    #[test]
    fn one_angle_is_a_half_angle_quaternion_about_its_axis() {
        let half = FRAC_PI_4.sin();
        let order = AxisOrder::YAW_PITCH_ROLL;
        assert!(close(
            quaternion(order, FRAC_PI_2, 0.0, 0.0),
            [0.0, 0.0, half, half]
        ));
        assert!(close(
            quaternion(order, 0.0, FRAC_PI_2, 0.0),
            [0.0, half, 0.0, half]
        ));
        assert!(close(
            quaternion(order, 0.0, 0.0, FRAC_PI_2),
            [half, 0.0, 0.0, half]
        ));
    }

    #[test]
    fn yaw_turns_the_face_left_and_pitch_turns_it_down() {
        let face = |yaw: f64, pitch: f64| {
            rotate(
                quaternion(AxisOrder::YAW_PITCH_ROLL, yaw, pitch, 0.0),
                [1.0, 0.0, 0.0],
            )
        };
        let left = face(FRAC_PI_2, 0.0);
        assert!((left[1] - 1.0).abs() < 1e-12, "{left:?}");
        let down = face(0.0, FRAC_PI_2);
        assert!((down[2] + 1.0).abs() < 1e-12, "{down:?}");
        // Yaw 90° then pitch 90° about the turned y (which now points to −x): the face, turned
        // to +y, is tipped down to −z. Worked by hand: qz(90)·qy(90) = (−½, ½, ½, ½).
        let both = quaternion(AxisOrder::YAW_PITCH_ROLL, FRAC_PI_2, FRAC_PI_2, 0.0);
        assert!(close(both, [-0.5, 0.5, 0.5, 0.5]), "{both:?}");
        let looked = rotate(both, [1.0, 0.0, 0.0]);
        assert!((looked[2] + 1.0).abs() < 1e-12, "{looked:?}");
    }

    #[test]
    fn the_order_matters_and_is_checked() {
        let zyx = quaternion(AxisOrder::parse("zyx").unwrap(), FRAC_PI_2, FRAC_PI_2, 0.0);
        let yzx = quaternion(AxisOrder::parse("YZX").unwrap(), FRAC_PI_2, FRAC_PI_2, 0.0);
        // Pitch first, then yaw about the turned z: qy(90)·qz(90) = (½, ½, ½, ½).
        assert!(close(yzx, [0.5, 0.5, 0.5, 0.5]), "{yzx:?}");
        assert!(!close(zyx, yzx));
        for bad in ["zy", "zzx", "zya", ""] {
            assert!(AxisOrder::parse(bad).is_err(), "{bad}");
        }
        assert!((AngleUnit::Degrees.to_radians(180.0) - std::f64::consts::PI).abs() < 1e-15);
    }
}
