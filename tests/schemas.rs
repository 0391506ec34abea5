//! Every message of every fixture, and of a fresh `tgm simulate` run, validated against the JSON
//! Schemas in `schemas/` with a real validator (`jsonschema`, draft 2020-12).

use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

const MESSAGE_SCHEMAS: [&str; 6] = [
    "tgm.AudioFeatures",
    "tgm.HeadPoses",
    "tgm.RobotGaze",
    "tgm.DecisionPoint",
    "tgm.RobotAction",
    "tgm.Topic",
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn load_schema(name: &str) -> Value {
    let path = root().join("schemas").join(format!("{name}.json"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

struct Validators {
    messages: BTreeMap<&'static str, jsonschema::Validator>,
    session: jsonschema::Validator,
}

fn validators() -> Validators {
    let compile = |name: &str| {
        let schema = load_schema(name);
        jsonschema::draft202012::meta::validate(&schema)
            .unwrap_or_else(|e| panic!("{name} is not a valid 2020-12 schema: {e}"));
        jsonschema::draft202012::new(&schema).unwrap_or_else(|e| panic!("{name}: {e}"))
    };
    Validators {
        messages: MESSAGE_SCHEMAS.iter().map(|n| (*n, compile(n))).collect(),
        session: compile("tgm.session"),
    }
}

/// What a file held: messages per schema name, payloads that are not JSON, schema violations.
#[derive(Debug, Default)]
struct Checked {
    per_schema: BTreeMap<String, u64>,
    not_json: Vec<(String, u64, String)>,
    invalid: Vec<String>,
    session_records: usize,
}

fn check_file(path: &Path, validators: &Validators) -> Checked {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut checked = Checked::default();
    for message in mcap::MessageStream::new(&bytes).expect("readable MCAP") {
        let message = message.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let schema = message
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        assert_eq!(schema.encoding, "jsonschema", "{}", path.display());
        assert_eq!(
            message.channel.message_encoding,
            "json",
            "{}",
            path.display()
        );
        *checked.per_schema.entry(schema.name.clone()).or_insert(0) += 1;
        let Some(validator) = validators.messages.get(schema.name.as_str()) else {
            continue;
        };
        // The schema record carries the text of `schemas/` itself.
        assert_eq!(
            serde_json::from_slice::<Value>(&schema.data).expect("schema record is JSON"),
            load_schema(&schema.name),
            "{}: embedded {} differs from schemas/",
            path.display(),
            schema.name
        );
        let text = String::from_utf8_lossy(&message.data).into_owned();
        match serde_json::from_str::<Value>(&text) {
            Err(_) => checked
                .not_json
                .push((schema.name.clone(), message.log_time, text)),
            Ok(payload) => {
                if let Some(error) = validator.iter_errors(&payload).next() {
                    checked.invalid.push(format!(
                        "{} {} at {}: {error}: {text}",
                        path.display(),
                        schema.name,
                        message.log_time
                    ));
                }
            }
        }
    }
    if let Some(summary) = mcap::Summary::read(&bytes).expect("summary readable") {
        for index in &summary.metadata_indexes {
            let metadata = mcap::read::metadata(&bytes, index).expect("metadata record");
            if metadata.name == "tgm.session" {
                checked.session_records += 1;
                let map: serde_json::Map<String, Value> = metadata
                    .metadata
                    .into_iter()
                    .map(|(k, v)| (k, Value::String(v)))
                    .collect();
                let value = Value::Object(map);
                assert!(
                    validators.session.is_valid(&value),
                    "{}: tgm.session {value} does not match schemas/tgm.session.json",
                    path.display()
                );
            }
        }
    }
    checked
}

fn assert_fully_valid(path: &Path, validators: &Validators) -> Checked {
    let checked = check_file(path, validators);
    assert!(
        checked.not_json.is_empty(),
        "{}: {:?}",
        path.display(),
        checked.not_json
    );
    assert!(
        checked.invalid.is_empty(),
        "{}: {:?}",
        path.display(),
        checked.invalid
    );
    assert_eq!(checked.session_records, 1, "{}", path.display());
    for name in MESSAGE_SCHEMAS {
        assert!(
            checked.per_schema.get(name).copied().unwrap_or(0) > 0,
            "{}: no {name} messages",
            path.display()
        );
    }
    checked
}

#[test]
fn the_schemas_reject_what_the_contract_forbids() {
    let v = validators();
    let audio = &v.messages["tgm.AudioFeatures"];
    let good: Value =
        serde_json::json!({"participant": "p0", "energy": -32.5, "pitch": 182.0, "speaking": true});
    assert!(audio.is_valid(&good));
    assert!(audio.is_valid(
        &serde_json::json!({"participant": "p0", "energy": -61.0, "pitch": null, "speaking": false})
    ));
    assert!(!audio.is_valid(&serde_json::json!({"participant": "p0", "energy": "loud", "pitch": null, "speaking": false})));
    assert!(!audio
        .is_valid(&serde_json::json!({"participant": "p0", "energy": -30.0, "speaking": true})));
    assert!(!audio.is_valid(
        &serde_json::json!({"participant": "p0", "energy": -30.0, "pitch": 0.0, "speaking": true})
    ));
    let decision = &v.messages["tgm.DecisionPoint"];
    assert!(decision.is_valid(&serde_json::json!({"reason": "robot_turn"})));
    assert!(!decision.is_valid(&serde_json::json!({"reason": "timeout"})));
    let action = &v.messages["tgm.RobotAction"];
    assert!(
        action.is_valid(&serde_json::json!({"who": "group", "what": "topic", "utterance": "Why?"}))
    );
    assert!(action.is_valid(&serde_json::json!({"who": "p1", "what": "look", "utterance": null})));
    assert!(!action.is_valid(&serde_json::json!({"who": "p1", "what": "wave", "utterance": null})));
    let heads = &v.messages["tgm.HeadPoses"];
    assert!(heads.is_valid(&serde_json::json!({"heads": []})));
    assert!(!heads.is_valid(&serde_json::json!({"heads": [{"participant": "p0", "position": {"x": 1, "y": 0}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}]})));
    let topic = &v.messages["tgm.Topic"];
    assert!(!topic.is_valid(&serde_json::json!({"index": 1.5, "question": "?"})));
    assert!(v
        .session
        .is_valid(&serde_json::json!({"session_id": "s", "participants": "p0,p1"})));
    assert!(!v
        .session
        .is_valid(&serde_json::json!({"session_id": "s", "participants": "p0, p1"})));
    assert!(!v
        .session
        .is_valid(&serde_json::json!({"participants": "p0"})));
}

#[test]
fn every_message_of_the_good_fixtures_is_valid() {
    let v = validators();
    for stem in ["dyad", "triad", "group4"] {
        assert_fully_valid(&root().join("fixtures").join(format!("{stem}.mcap")), &v);
    }
}

#[test]
fn broken_fixtures_break_only_where_they_mean_to() {
    let v = validators();
    let broken = root().join("fixtures/broken");

    // These are whole files whose payloads all match the schemas; what is wrong with them is
    // elsewhere (roster, metadata, order, extra schemas).
    for stem in ["unknown_participant", "non_monotonic", "extra_topic"] {
        let checked = check_file(&broken.join(format!("{stem}.mcap")), &v);
        assert!(
            checked.invalid.is_empty() && checked.not_json.is_empty(),
            "{stem}: {checked:?}"
        );
        assert_eq!(checked.session_records, 1, "{stem}");
    }
    let no_session = check_file(&broken.join("no_session.mcap"), &v);
    assert!(no_session.invalid.is_empty() && no_session.not_json.is_empty());
    assert_eq!(no_session.session_records, 0);

    // extra_topic: 8 foxglove.Log and 3 tgm.Unknown messages besides the contract's.
    let extra = check_file(&broken.join("extra_topic.mcap"), &v);
    assert_eq!(extra.per_schema.get("foxglove.Log"), Some(&8));
    assert_eq!(extra.per_schema.get("tgm.Unknown"), Some(&3));

    // nan_energy: exactly the three injected payloads are not JSON (NaN, NaN, 1e999).
    let nan = check_file(&broken.join("nan_energy.mcap"), &v);
    assert!(nan.invalid.is_empty(), "{:?}", nan.invalid);
    let bad: Vec<&str> = nan
        .not_json
        .iter()
        .map(|(_, _, text)| text.as_str())
        .collect();
    assert_eq!(bad.len(), 3, "{bad:?}");
    assert_eq!(
        bad.iter().filter(|t| t.contains(r#""energy":NaN"#)).count(),
        2
    );
    assert_eq!(
        bad.iter()
            .filter(|t| t.contains(r#""energy":1e999"#))
            .count(),
        1
    );
    assert!(nan
        .not_json
        .iter()
        .all(|(schema, _, _)| schema == "tgm.AudioFeatures"));
}

#[test]
fn fresh_simulator_output_is_valid() {
    let out = tempfile::tempdir().expect("tempdir");
    let status = Command::new(env!("CARGO_BIN_EXE_tgm"))
        .args([
            "simulate",
            "--groups",
            "2,3,4",
            "--minutes",
            "1.5",
            "--seed",
            "31",
            "--out",
        ])
        .arg(out.path())
        .status()
        .expect("run tgm simulate");
    assert!(status.success());
    let v = validators();
    for size in [2, 3, 4] {
        let checked = assert_fully_valid(&out.path().join(format!("sim-s31-g{size}.mcap")), &v);
        // 1.5 minutes of 100 Hz audio per participant.
        assert_eq!(checked.per_schema["tgm.AudioFeatures"], 9000 * size as u64);
    }
}
