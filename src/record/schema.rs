//! The section-1 schema names and their JSON Schemas, embedded from `schemas/` (the single source).

pub const AUDIO_FEATURES: &str = "tgm.AudioFeatures";
pub const HEAD_POSES: &str = "tgm.HeadPoses";
pub const ROBOT_GAZE: &str = "tgm.RobotGaze";
pub const DECISION_POINT: &str = "tgm.DecisionPoint";
pub const ROBOT_ACTION: &str = "tgm.RobotAction";
pub const TOPIC: &str = "tgm.Topic";
/// Name of the MCAP metadata record holding the session facts.
pub const SESSION_METADATA: &str = "tgm.session";

/// Every section-1 schema with its JSON Schema text.
pub const SCHEMAS: [(&str, &str); 6] = [
    (
        AUDIO_FEATURES,
        include_str!("../../schemas/tgm.AudioFeatures.json"),
    ),
    (HEAD_POSES, include_str!("../../schemas/tgm.HeadPoses.json")),
    (ROBOT_GAZE, include_str!("../../schemas/tgm.RobotGaze.json")),
    (
        DECISION_POINT,
        include_str!("../../schemas/tgm.DecisionPoint.json"),
    ),
    (
        ROBOT_ACTION,
        include_str!("../../schemas/tgm.RobotAction.json"),
    ),
    (TOPIC, include_str!("../../schemas/tgm.Topic.json")),
];

/// The JSON Schema text of a section-1 schema name.
pub fn schema_text(name: &str) -> Option<&'static str> {
    SCHEMAS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, text)| *text)
}

/// A schema name that is not ours but looks as if it meant to be (`tgm.` prefix): a typo or a
/// newer version of the contract, worth a diagnostic rather than silence.
pub fn looks_like_ours(name: &str) -> bool {
    name.starts_with("tgm.") && schema_text(name).is_none()
}
