//! The body tracker at 30 Hz: people seated around a table opposite the robot, heads turning
//! toward whoever holds the floor (or the robot, or the table), with small sway, tracking noise
//! and dropouts (a participant missing from a frame).
//!
//! World frame (REP 103): x forward from the robot toward the participants, y to the left, z up,
//! origin at the table centre on the floor. A head's +x axis is its facing direction.

use super::conversation::{Floor, FloorTurn};
use super::voice::round_to;
use crate::model::HeadPose;
use crate::rng::Rng;

/// The robot's head (it sits at the table's far end, facing +x).
pub const ROBOT_HEAD: [f64; 3] = [-0.9, 0.0, 1.15];
/// Where a person looks when looking down at the table (their notes, the middle).
const TABLE_POINT: [f64; 3] = [0.1, 0.0, 0.75];
/// Seats lie on this radius around the table centre, metres.
const SEAT_RADIUS: f64 = 0.85;
/// Seated head height, metres.
const HEAD_HEIGHT: f64 = 1.2;

/// Head positions (x, y, z) of `group_size` seats in seat order, spread over the side of the table
/// that faces the robot, p0 on the robot's right (negative y).
pub fn seats(group_size: usize) -> Vec<[f64; 3]> {
    let spacing = if group_size > 1 {
        (50f64).min(140.0 / (group_size - 1) as f64).to_radians()
    } else {
        0.0
    };
    (0..group_size)
        .map(|k| {
            let angle = (k as f64 - (group_size as f64 - 1.0) / 2.0) * spacing;
            [
                SEAT_RADIUS * angle.cos(),
                SEAT_RADIUS * angle.sin(),
                HEAD_HEIGHT,
            ]
        })
        .collect()
}

/// What a person is looking at.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Attention {
    Person(usize),
    Robot,
    Table,
}

#[derive(Debug, Clone)]
struct Head {
    seat: [f64; 3],
    /// This person's sitting height offset and slow sway, metres.
    height_offset: f64,
    sway: [f64; 3],
    yaw: f64,
    pitch: f64,
    attention: Attention,
    next_shift: f64,
    /// The floor holder this person last reacted to.
    seen_floor: Option<Floor>,
    /// Lost by the tracker until this time (seconds).
    lost_until: f64,
}

/// The tracker and the heads it tracks.
#[derive(Debug, Clone)]
pub struct Tracker {
    heads: Vec<Head>,
    floor_cursor: usize,
    rng: Rng,
    last_time: Option<f64>,
}

/// A person loses tracking about once every this many seconds.
const MEAN_SECONDS_BETWEEN_DROPOUTS: f64 = 40.0;
/// Head-turn time constant, seconds.
const TURN_TIME_CONSTANT: f64 = 0.12;

impl Tracker {
    pub fn new(group_size: usize, mut rng: Rng) -> Self {
        let heads = seats(group_size)
            .into_iter()
            .map(|seat| {
                let (yaw, pitch) = look_angles(seat, ROBOT_HEAD);
                Head {
                    seat,
                    height_offset: rng.gaussian(0.0, 0.04),
                    sway: [0.0; 3],
                    yaw,
                    pitch,
                    attention: Attention::Robot,
                    next_shift: rng.range(0.5, 2.0),
                    seen_floor: None,
                    lost_until: 0.0,
                }
            })
            .collect();
        Tracker {
            heads,
            floor_cursor: 0,
            rng,
            last_time: None,
        }
    }

    /// The tracker's frame at time `t` (seconds): every head it sees.
    pub fn frame(&mut self, t: f64, floor: &[FloorTurn]) -> Vec<HeadPose> {
        let dt = self
            .last_time
            .map_or(1.0 / 30.0, |last| (t - last).max(0.0));
        self.last_time = Some(t);
        while self.floor_cursor < floor.len() && floor[self.floor_cursor].end <= t {
            self.floor_cursor += 1;
        }
        // Overlapping turns: the one that started last holds the floor.
        let holder = floor[self.floor_cursor.min(floor.len())..]
            .iter()
            .take_while(|turn| turn.start <= t)
            .filter(|turn| t < turn.end)
            .last()
            .map(|turn| turn.holder);
        let seat_positions: Vec<[f64; 3]> = self.heads.iter().map(|h| h.seat).collect();
        let n = self.heads.len();
        let mut poses = Vec::with_capacity(n);
        for i in 0..n {
            let rng = &mut self.rng;
            let head = &mut self.heads[i];
            if holder != head.seen_floor {
                head.seen_floor = holder;
                // React to a new floor holder after a short latency.
                head.next_shift = head.next_shift.min(t + rng.range(0.15, 0.5));
            }
            if t >= head.next_shift {
                head.attention = choose_attention(rng, i, n, holder);
                head.next_shift = t + rng.range(1.0, 4.0);
            }
            let target = match head.attention {
                Attention::Person(j) => seat_positions[j],
                Attention::Robot => ROBOT_HEAD,
                Attention::Table => TABLE_POINT,
            };
            let position = [
                head.seat[0] + head.sway[0],
                head.seat[1] + head.sway[1],
                head.seat[2] + head.height_offset + head.sway[2],
            ];
            let (target_yaw, target_pitch) = look_angles(position, target);
            let follow = 1.0 - (-dt / TURN_TIME_CONSTANT).exp();
            head.yaw += wrap_angle(target_yaw - head.yaw) * follow;
            head.pitch += (target_pitch - head.pitch) * follow;
            for (axis, sway) in head.sway.iter_mut().enumerate() {
                let scale = if axis == 2 { 0.003 } else { 0.006 };
                *sway = 0.98 * *sway + rng.gaussian(0.0, scale);
            }

            // Dropouts: longer losses now and then, single missed frames more often.
            if t < head.lost_until {
                continue;
            }
            if rng.chance(dt / MEAN_SECONDS_BETWEEN_DROPOUTS) {
                head.lost_until = t + rng.log_normal(0.6, 0.8).clamp(0.07, 5.0);
                continue;
            }
            if rng.chance(0.004) {
                continue;
            }
            let measured = [
                round_to(position[0] + rng.gaussian(0.0, 0.004), 10_000.0),
                round_to(position[1] + rng.gaussian(0.0, 0.004), 10_000.0),
                round_to(position[2] + rng.gaussian(0.0, 0.004), 10_000.0),
            ];
            let yaw = head.yaw + rng.gaussian(0.0, 2.5f64.to_radians());
            let pitch = head.pitch + rng.gaussian(0.0, 2.0f64.to_radians());
            let roll = rng.gaussian(0.0, 1.5f64.to_radians());
            let q =
                quaternion_from_yaw_pitch_roll(yaw, pitch, roll).map(|c| round_to(c, 100_000.0));
            poses.push(HeadPose {
                participant: i,
                position: measured,
                orientation: q,
            });
        }
        poses
    }
}

fn choose_attention(rng: &mut Rng, me: usize, n: usize, holder: Option<Floor>) -> Attention {
    let others: Vec<usize> = (0..n).filter(|j| *j != me).collect();
    let random_other = |rng: &mut Rng| {
        if others.is_empty() {
            Attention::Table
        } else {
            Attention::Person(others[rng.below(others.len())])
        }
    };
    let draw = rng.uniform();
    match holder {
        Some(Floor::Participant(speaker)) if speaker != me => match draw {
            d if d < 0.75 => Attention::Person(speaker),
            d if d < 0.87 => Attention::Robot,
            d if d < 0.95 => random_other(rng),
            _ => Attention::Table,
        },
        Some(Floor::Participant(_)) => match draw {
            d if d < 0.55 => random_other(rng),
            d if d < 0.85 => Attention::Robot,
            _ => Attention::Table,
        },
        Some(Floor::Robot) => match draw {
            d if d < 0.8 => Attention::Robot,
            d if d < 0.9 => random_other(rng),
            _ => Attention::Table,
        },
        None => match draw {
            d if d < 0.35 => Attention::Robot,
            d if d < 0.75 => random_other(rng),
            _ => Attention::Table,
        },
    }
}

/// Yaw (about z) and pitch (about y, positive = looking down) that point +x from `from` to `to`.
pub fn look_angles(from: [f64; 3], to: [f64; 3]) -> (f64, f64) {
    let dx = to[0] - from[0];
    let dy = to[1] - from[1];
    let dz = to[2] - from[2];
    let yaw = dy.atan2(dx);
    let pitch = (-dz).atan2((dx * dx + dy * dy).sqrt());
    (yaw, pitch)
}

/// The quaternion (x, y, z, w) of the rotation yaw about z, then pitch about the new y, then roll
/// about the new x (intrinsic z-y-x, as ROS's `setRPY`).
pub fn quaternion_from_yaw_pitch_roll(yaw: f64, pitch: f64, roll: f64) -> [f64; 4] {
    let (sy, cy) = (yaw / 2.0).sin_cos();
    let (sp, cp) = (pitch / 2.0).sin_cos();
    let (sr, cr) = (roll / 2.0).sin_cos();
    [
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ]
}

fn wrap_angle(angle: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    (angle + std::f64::consts::PI).rem_euclid(tau) - std::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rotate +x by the quaternion: the facing direction.
    fn facing(q: [f64; 4]) -> [f64; 3] {
        let [x, y, z, w] = q;
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y + w * z),
            2.0 * (x * z - w * y),
        ]
    }

    #[test]
    fn yaw_of_ninety_degrees_faces_left() {
        let f = facing(quaternion_from_yaw_pitch_roll(
            std::f64::consts::FRAC_PI_2,
            0.0,
            0.0,
        ));
        assert!(f[0].abs() < 1e-12 && (f[1] - 1.0).abs() < 1e-12 && f[2].abs() < 1e-12);
    }

    #[test]
    fn look_angles_point_the_head_at_the_target() {
        // From (1, 0, 1.2) to the table point (0.1, 0, 0.75): dx = -0.9, dz = -0.45.
        let (yaw, pitch) = look_angles([1.0, 0.0, 1.2], TABLE_POINT);
        let f = facing(quaternion_from_yaw_pitch_roll(yaw, pitch, 0.3));
        let norm = (0.9f64 * 0.9 + 0.45 * 0.45).sqrt();
        assert!((f[0] - (-0.9 / norm)).abs() < 1e-12, "{f:?}");
        assert!(f[1].abs() < 1e-12);
        assert!((f[2] - (-0.45 / norm)).abs() < 1e-12);
    }

    #[test]
    fn seats_are_a_table_width_apart_and_at_head_height() {
        let four = seats(4);
        // 140° spread over three gaps: neighbours 2·0.85·sin(23.3°) ≈ 0.673 m apart.
        let gap = ((four[0][0] - four[1][0]).powi(2) + (four[0][1] - four[1][1]).powi(2)).sqrt();
        assert!(
            (gap - 2.0 * 0.85 * (70f64 / 3.0).to_radians().sin()).abs() < 1e-9,
            "{gap}"
        );
        assert!(four.iter().all(|s| s[2] == 1.2));
        assert!(four[0][1] < four[3][1], "p0 sits on the robot's right");
    }

    #[test]
    fn listeners_mostly_face_the_speaker_and_some_frames_are_missing() {
        let floor = vec![FloorTurn {
            start: 0.0,
            end: 600.0,
            holder: Floor::Participant(0),
        }];
        let mut tracker = Tracker::new(3, Rng::new(9));
        let seat = seats(3);
        let mut toward = 0usize;
        let mut seen = 0usize;
        let frames = 600 * 30;
        for k in 0..frames {
            for pose in tracker.frame(k as f64 / 30.0, &floor) {
                if pose.participant == 0 {
                    continue;
                }
                seen += 1;
                let f = facing(pose.orientation);
                let d = [
                    seat[0][0] - pose.position[0],
                    seat[0][1] - pose.position[1],
                    seat[0][2] - pose.position[2],
                ];
                let cos = (f[0] * d[0] + f[1] * d[1] + f[2] * d[2])
                    / (d.iter().map(|v| v * v).sum::<f64>().sqrt());
                if cos > 0.95 {
                    toward += 1;
                }
            }
        }
        let share = toward as f64 / seen as f64;
        assert!((0.55..0.9).contains(&share), "facing share {share}");
        let tracked = seen as f64 / (2 * frames) as f64;
        assert!((0.9..0.999).contains(&tracked), "tracked share {tracked}");
    }
}
