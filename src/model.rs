//! The domain vocabulary: what a session is, what happens in it, and what the robot decides and
//! does (contract sections 1 and 3).
//!
//! These types are the language every stage speaks, not a property of any one of them: the
//! `record` stage decodes MCAP messages into [`Event`]s, the simulator generates the same events,
//! the frame, turn and feature stages consume them, and the dataset stores the decision reasons and
//! robot actions. Keeping them here lets each of those depend on the vocabulary alone rather than
//! on the MCAP reader, so a second input format (another encoding, a topic map) produces the same
//! events without the rest of the pipeline noticing.

use serde::{Deserialize, Serialize};

/// Log time in nanoseconds (the MCAP `log_time`).
pub type LogTime = u64;

/// Session facts from the `tgm.session` metadata record.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SessionInfo {
    pub session_id: String,
    /// Participant ids in seat order: this order is the node order.
    pub participants: Vec<String>,
    pub task: Option<String>,
    pub site: Option<String>,
}

impl SessionInfo {
    pub fn group_size(&self) -> usize {
        self.participants.len()
    }

    /// Node index of a participant id, if it is in the roster.
    pub fn node_index(&self, participant: &str) -> Option<usize> {
        self.roster_entry(participant.as_bytes())
            .map(|(node, _)| node)
    }

    /// The node and the roster's text of an id given as bytes, if they are a roster entry's.
    /// A payload reader can take ids this way before any UTF-8 check: bytes equal to an entry's
    /// are that entry's text.
    pub fn roster_entry(&self, wanted: &[u8]) -> Option<(usize, &str)> {
        // Ids are a few bytes and this runs for every audio frame and head: comparing byte by
        // byte in line is cheaper than a call to memcmp for each roster entry.
        self.participants
            .iter()
            .enumerate()
            .find(|(_, p)| p.len() == wanted.len() && p.bytes().zip(wanted).all(|(a, b)| a == *b))
            .map(|(node, p)| (node, p.as_str()))
    }
}

/// One message of a section-1 schema, decoded and checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub log_time: LogTime,
    pub kind: EventKind,
}

#[derive(Debug, Clone, PartialEq)]
pub enum EventKind {
    Audio(AudioFrame),
    HeadPoses(Vec<HeadPose>),
    /// The robot's current gaze target; `None` = no participant.
    RobotGaze {
        target: Option<usize>,
    },
    DecisionPoint {
        reason: DecisionReason,
    },
    RobotAction(RobotAction),
    Topic {
        index: i64,
        question: String,
    },
}

/// The ranges no recording of people talking leaves, checked on every audio frame and head
/// pose as it is read (a value outside is the message's `bad_payload`). Beyond them a value is a
/// unit or scale gone wrong (a pitch in mHz, a rig's RMS scaled twice), and far beyond them the
/// features' sums of squares would overflow: a pitch of 1e200 Hz gave an infinite `pitch_std`.
/// Each is wide enough for any rig: 20 kHz is the top of hearing, above any voice's F0; ±1000 dB
/// spans float audio's whole range; 10^9 m holds any map frame on Earth (UTM, ECEF).
pub mod plausible {
    pub const PITCH_MAX_HZ: f64 = 20_000.0;
    pub const ENERGY_MAX_DBFS: f64 = 1000.0;
    pub const POSITION_MAX_M: f64 = 1e9;

    /// Why a frame's finite energy and positive pitch are no voice's, if they are not. In line,
    /// as it runs for every audio frame: the message is built out of line.
    #[inline]
    pub fn audio(energy: f64, pitch: Option<f64>) -> Result<(), String> {
        let pitch_fits = match pitch {
            Some(pitch) => pitch <= PITCH_MAX_HZ,
            None => true,
        };
        if energy.abs() <= ENERGY_MAX_DBFS && pitch_fits {
            Ok(())
        } else {
            Err(audio_problem(energy, pitch))
        }
    }

    #[cold]
    #[inline(never)]
    fn audio_problem(energy: f64, pitch: Option<f64>) -> String {
        match pitch {
            Some(pitch) if pitch > PITCH_MAX_HZ => format!(
                "pitch {} Hz is above {PITCH_MAX_HZ} Hz, no voice's (a unit or scale wrong?)",
                shown(pitch)
            ),
            _ => format!(
                "energy {} dBFS is beyond ±{ENERGY_MAX_DBFS} dBFS (a unit or scale wrong?)",
                shown(energy)
            ),
        }
    }

    /// Why a head's finite position is nowhere a head can be, if it is not.
    #[inline]
    pub fn position(position: [f64; 3]) -> Result<(), String> {
        if position.iter().all(|c| c.abs() <= POSITION_MAX_M) {
            Ok(())
        } else {
            Err(position_problem(position))
        }
    }

    #[cold]
    #[inline(never)]
    fn position_problem(position: [f64; 3]) -> String {
        let c = position
            .into_iter()
            .find(|c| c.abs() > POSITION_MAX_M)
            .unwrap_or(f64::NAN);
        format!(
            "position coordinate {} m is beyond ±{} m (a unit wrong?)",
            shown(c),
            shown(POSITION_MAX_M)
        )
    }

    /// A number as a person reads it: 1e200 rather than its two hundred digits.
    fn shown(number: f64) -> String {
        if number.abs() < 1e15 {
            number.to_string()
        } else {
            format!("{number:e}")
        }
    }
}

/// One participant's audio features for one audio frame (`tgm.AudioFeatures`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AudioFrame {
    /// Node index.
    pub participant: usize,
    /// dBFS; always finite (non-finite values are rejected by the reader).
    pub energy: f64,
    /// F0 in Hz; `None` when unvoiced.
    pub pitch: Option<f64>,
    /// The voice-activity decision of the participant's close-talk microphone.
    pub speaking: bool,
}

/// One tracked head of a `tgm.HeadPoses` frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadPose {
    /// Node index.
    pub participant: usize,
    /// Metres, one world frame.
    pub position: [f64; 3],
    /// Unit quaternion (x, y, z, w); the head's +x axis is its facing direction (REP 103).
    pub orientation: [f64; 4],
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DecisionReason {
    RobotTurn,
    ParticipantTurn,
}

/// Whom the robot addressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Addressee {
    Participant(usize),
    Group,
}

/// What the robot did; the released numbering is `number()`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionKind {
    Look,
    Opinion,
    Ideas,
    Concerns,
    Topic,
}

impl ActionKind {
    pub const ALL: [ActionKind; 5] = [
        ActionKind::Look,
        ActionKind::Opinion,
        ActionKind::Ideas,
        ActionKind::Concerns,
        ActionKind::Topic,
    ];

    /// The name used in `tgm.RobotAction` messages and in the dataset.
    pub fn name(self) -> &'static str {
        match self {
            ActionKind::Look => "look",
            ActionKind::Opinion => "opinion",
            ActionKind::Ideas => "ideas",
            ActionKind::Concerns => "concerns",
            ActionKind::Topic => "topic",
        }
    }

    pub fn from_name(name: &str) -> Option<ActionKind> {
        ActionKind::ALL.into_iter().find(|a| a.name() == name)
    }

    /// The released data's numbering: 1 look, 2 opinion, 3 ideas, 4 concerns, 5 topic question.
    pub fn number(self) -> u8 {
        match self {
            ActionKind::Look => 1,
            ActionKind::Opinion => 2,
            ActionKind::Ideas => 3,
            ActionKind::Concerns => 4,
            ActionKind::Topic => 5,
        }
    }

    pub fn from_number(number: i64) -> Option<ActionKind> {
        ActionKind::ALL
            .into_iter()
            .find(|a| i64::from(a.number()) == number)
    }
}

/// What the robot actually did after a decision point (`tgm.RobotAction`).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotAction {
    pub who: Addressee,
    pub what: ActionKind,
    pub utterance: Option<String>,
}
