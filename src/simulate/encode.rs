//! Typed events to the JSON payloads of contract section 1 (node indices back to participant ids).

use crate::model::{Addressee, DecisionReason, Event, EventKind};
use crate::record::schema;
use anyhow::{anyhow, Result};
use serde::Serialize;

#[derive(Serialize)]
struct AudioPayload<'a> {
    participant: &'a str,
    energy: f64,
    pitch: Option<f64>,
    speaking: bool,
}

#[derive(Serialize)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Serialize)]
struct HeadPayload<'a> {
    participant: &'a str,
    position: Vector3,
    orientation: Quaternion,
}

#[derive(Serialize)]
struct HeadPosesPayload<'a> {
    heads: Vec<HeadPayload<'a>>,
}

#[derive(Serialize)]
struct GazePayload<'a> {
    target: Option<&'a str>,
}

#[derive(Serialize)]
struct DecisionPayload {
    reason: DecisionReason,
}

#[derive(Serialize)]
struct ActionPayload<'a> {
    who: &'a str,
    what: &'a str,
    utterance: Option<&'a str>,
}

#[derive(Serialize)]
struct TopicPayload<'a> {
    index: i64,
    question: &'a str,
}

/// The schema name and JSON payload of `event`, with node indices resolved against
/// `participants` (the roster in seat order).
pub fn encode(event: &Event, participants: &[String]) -> Result<(&'static str, Vec<u8>)> {
    let id = |index: usize| -> Result<&str> {
        participants.get(index).map(String::as_str).ok_or_else(|| {
            anyhow!(
                "node index {index} is not in the roster of {} participants",
                participants.len()
            )
        })
    };
    let encoded = match &event.kind {
        EventKind::Audio(frame) => (
            schema::AUDIO_FEATURES,
            serde_json::to_vec(&AudioPayload {
                participant: id(frame.participant)?,
                energy: frame.energy,
                pitch: frame.pitch,
                speaking: frame.speaking,
            })?,
        ),
        EventKind::HeadPoses(poses) => {
            let heads = poses
                .iter()
                .map(|pose| {
                    let [x, y, z] = pose.position;
                    let [qx, qy, qz, qw] = pose.orientation;
                    Ok(HeadPayload {
                        participant: id(pose.participant)?,
                        position: Vector3 { x, y, z },
                        orientation: Quaternion {
                            x: qx,
                            y: qy,
                            z: qz,
                            w: qw,
                        },
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            (
                schema::HEAD_POSES,
                serde_json::to_vec(&HeadPosesPayload { heads })?,
            )
        }
        EventKind::RobotGaze { target } => {
            let target = target.map(id).transpose()?;
            (
                schema::ROBOT_GAZE,
                serde_json::to_vec(&GazePayload { target })?,
            )
        }
        EventKind::DecisionPoint { reason } => (
            schema::DECISION_POINT,
            serde_json::to_vec(&DecisionPayload { reason: *reason })?,
        ),
        EventKind::RobotAction(action) => {
            let who = match action.who {
                Addressee::Participant(index) => id(index)?,
                Addressee::Group => "group",
            };
            (
                schema::ROBOT_ACTION,
                serde_json::to_vec(&ActionPayload {
                    who,
                    what: action.what.name(),
                    utterance: action.utterance.as_deref(),
                })?,
            )
        }
        EventKind::Topic { index, question } => (
            schema::TOPIC,
            serde_json::to_vec(&TopicPayload {
                index: *index,
                question,
            })?,
        ),
    };
    Ok(encoded)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{ActionKind, AudioFrame, RobotAction};

    fn roster() -> Vec<String> {
        vec!["p0".into(), "p1".into()]
    }

    #[test]
    fn audio_payload_matches_the_contract_example() {
        let event = Event {
            log_time: 1,
            kind: EventKind::Audio(AudioFrame {
                participant: 0,
                energy: -32.5,
                pitch: Some(182.0),
                speaking: true,
            }),
        };
        let (schema_name, payload) = encode(&event, &roster()).unwrap();
        assert_eq!(schema_name, "tgm.AudioFeatures");
        assert_eq!(
            String::from_utf8(payload).unwrap(),
            r#"{"participant":"p0","energy":-32.5,"pitch":182.0,"speaking":true}"#
        );
    }

    #[test]
    fn group_action_and_null_gaze() {
        let action = Event {
            log_time: 1,
            kind: EventKind::RobotAction(RobotAction {
                who: Addressee::Group,
                what: ActionKind::Topic,
                utterance: Some("Why?".into()),
            }),
        };
        let (_, payload) = encode(&action, &roster()).unwrap();
        assert_eq!(
            payload,
            br#"{"who":"group","what":"topic","utterance":"Why?"}"#
        );
        let gaze = Event {
            log_time: 1,
            kind: EventKind::RobotGaze { target: None },
        };
        assert_eq!(encode(&gaze, &roster()).unwrap().1, br#"{"target":null}"#);
    }

    #[test]
    fn an_index_outside_the_roster_is_an_error() {
        let gaze = Event {
            log_time: 1,
            kind: EventKind::RobotGaze { target: Some(2) },
        };
        assert!(encode(&gaze, &roster()).is_err());
    }
}
