//! A byte-level reader of the two high-rate schemas in the exact layout the simulator and
//! serde_json write: keys in schema order, no whitespace, no escapes, ASCII strings.
//!
//! It builds the same payload structs serde would and hands them to the same checks, so it only
//! has to agree with serde_json on *syntax*; anything it does not recognise (other layouts,
//! escapes, numbers outside the JSON grammar, non-finite values) is declined with `None` and left
//! to serde_json, which also produces the diagnostics. Numbers go through `str::parse::<f64>`,
//! which is correctly rounded, as serde_json is with its `float_roundtrip` feature.

use super::{AudioPayload, HeadPayload, HeadPosesPayload, Quaternion, Vector3};
use std::borrow::Cow;

/// The `tgm.AudioFeatures` payload, if it is in the canonical layout.
pub(super) fn audio(payload: &[u8]) -> Option<AudioPayload<'_>> {
    let mut cursor = Cursor::new(payload);
    cursor.literal(br#"{"participant":""#)?;
    let participant = cursor.string()?;
    cursor.literal(br#","energy":"#)?;
    let energy = cursor.number()?;
    cursor.literal(br#","pitch":"#)?;
    let pitch = if cursor.literal(b"null").is_some() {
        None
    } else {
        Some(cursor.number()?)
    };
    cursor.literal(br#","speaking":"#)?;
    let speaking = cursor.boolean()?;
    cursor.literal(b"}")?;
    cursor.end()?;
    Some(AudioPayload {
        participant: Cow::Borrowed(participant),
        energy,
        pitch,
        speaking,
    })
}

/// The `tgm.HeadPoses` payload, if it is in the canonical layout.
pub(super) fn head_poses(payload: &[u8]) -> Option<HeadPosesPayload<'_>> {
    let mut cursor = Cursor::new(payload);
    cursor.literal(br#"{"heads":["#)?;
    let mut heads = Vec::new();
    if cursor.literal(b"]").is_none() {
        loop {
            heads.push(head(&mut cursor)?);
            if cursor.literal(b",").is_none() {
                cursor.literal(b"]")?;
                break;
            }
        }
    }
    cursor.literal(b"}")?;
    cursor.end()?;
    Some(HeadPosesPayload { heads })
}

fn head<'a>(cursor: &mut Cursor<'a>) -> Option<HeadPayload<'a>> {
    cursor.literal(br#"{"participant":""#)?;
    let participant = cursor.string()?;
    cursor.literal(br#","position":{"x":"#)?;
    let x = cursor.number()?;
    cursor.literal(br#","y":"#)?;
    let y = cursor.number()?;
    cursor.literal(br#","z":"#)?;
    let z = cursor.number()?;
    let position = Vector3 { x, y, z };
    cursor.literal(br#"},"orientation":{"x":"#)?;
    let x = cursor.number()?;
    cursor.literal(br#","y":"#)?;
    let y = cursor.number()?;
    cursor.literal(br#","z":"#)?;
    let z = cursor.number()?;
    cursor.literal(br#","w":"#)?;
    let w = cursor.number()?;
    cursor.literal(b"}}")?;
    Some(HeadPayload {
        participant: Cow::Borrowed(participant),
        position,
        orientation: Quaternion { x, y, z, w },
    })
}

/// A read position in a payload; every step either matches and moves on, or gives up.
struct Cursor<'a> {
    bytes: &'a [u8],
    position: usize,
}

impl<'a> Cursor<'a> {
    fn new(bytes: &'a [u8]) -> Cursor<'a> {
        Cursor { bytes, position: 0 }
    }

    /// The literal's length is a constant, so the comparison compiles to a few loads.
    #[inline(always)]
    fn literal<const LENGTH: usize>(&mut self, expected: &[u8; LENGTH]) -> Option<()> {
        let end = self.position.checked_add(LENGTH)?;
        let found: &[u8; LENGTH] = self.bytes.get(self.position..end)?.try_into().ok()?;
        if found == expected {
            self.position = end;
            Some(())
        } else {
            None
        }
    }

    fn end(&self) -> Option<()> {
        (self.position == self.bytes.len()).then_some(())
    }

    /// The rest of a string whose opening quote was matched, and its closing quote. Only
    /// printable ASCII without escapes is taken: it is valid UTF-8 and means what it spells.
    #[inline(always)]
    fn string(&mut self) -> Option<&'a str> {
        let rest = self.bytes.get(self.position..)?;
        let length = rest.iter().position(|byte| *byte == b'"')?;
        let text = rest.get(..length)?;
        if !text
            .iter()
            .all(|byte| (b' '..=b'~').contains(byte) && *byte != b'\\')
        {
            return None;
        }
        self.position += length + 1;
        std::str::from_utf8(text).ok()
    }

    fn boolean(&mut self) -> Option<bool> {
        if self.literal(b"true").is_some() {
            Some(true)
        } else {
            self.literal(b"false").map(|()| false)
        }
    }

    /// A finite number in JSON's grammar, `-?(0|[1-9][0-9]*)(\.[0-9]+)?([eE][+-]?[0-9]+)?`.
    /// The caller's next literal rejects whatever follows a valid prefix (`01`, `1.2.3`).
    #[inline(always)]
    fn number(&mut self) -> Option<f64> {
        let rest = self.bytes.get(self.position..)?;
        // A NUL past the end is neither digit nor sign, so it ends every part of the token.
        let at = |index: usize| rest.get(index).copied().unwrap_or(0);
        let mut length = 0;
        let negative = at(length) == b'-';
        length += usize::from(negative);
        let mut significand: u64 = 0;
        let mut significand_digits = 0;
        match at(length) {
            b'0' => length += 1,
            b'1'..=b'9' => {
                while let digit @ b'0'..=b'9' = at(length) {
                    significand = significand
                        .wrapping_mul(10)
                        .wrapping_add(u64::from(digit - b'0'));
                    significand_digits += 1;
                    length += 1;
                }
            }
            _ => return None,
        }
        let mut fraction_digits: i64 = 0;
        if at(length) == b'.' {
            length += 1;
            while let digit @ b'0'..=b'9' = at(length) {
                significand = significand
                    .wrapping_mul(10)
                    .wrapping_add(u64::from(digit - b'0'));
                fraction_digits += 1;
                length += 1;
            }
            if fraction_digits == 0 {
                return None;
            }
        }
        let mut exponent: i64 = 0;
        let mut exponent_digits = 0;
        if matches!(at(length), b'e' | b'E') {
            length += 1;
            let exponent_negative = at(length) == b'-';
            length += usize::from(matches!(at(length), b'-' | b'+'));
            while let digit @ b'0'..=b'9' = at(length) {
                exponent = exponent
                    .wrapping_mul(10)
                    .wrapping_add(i64::from(digit - b'0'));
                exponent_digits += 1;
                length += 1;
            }
            if exponent_digits == 0 {
                return None;
            }
            if exponent_negative {
                exponent = -exponent;
            }
        }
        let token = rest.get(..length)?;
        self.position += length;
        if significand_digits + fraction_digits <= 15 && exponent_digits <= 4 {
            // Clinger's fast path: a significand below 10^15 and a power of ten up to 10^22
            // are exact in f64, so one IEEE multiplication or division rounds correctly, to
            // the same bits `str::parse` (and serde_json with `float_roundtrip`) give.
            let scale = exponent - fraction_digits;
            if let Some(power) = POWERS_OF_TEN.get(scale.unsigned_abs() as usize) {
                let magnitude = significand as f64;
                let value = if scale < 0 {
                    magnitude / power
                } else {
                    magnitude * power
                };
                return Some(if negative { -value } else { value });
            }
        }
        // Overflow to infinity is serde_json's "number out of range", diagnosed over there.
        std::str::from_utf8(token)
            .ok()?
            .parse::<f64>()
            .ok()
            .filter(|value: &f64| value.is_finite())
    }
}

/// The powers of ten that are exact in f64.
const POWERS_OF_TEN: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

#[cfg(test)]
mod tests {
    use super::super::{audio as check_audio, decode, head_poses as check_heads, parse};
    use super::super::{DecodeError, Decoded, SchemaKind};
    use super::*;
    use crate::model::{AudioFrame, EventKind, HeadPose, SessionInfo};
    use proptest::prelude::*;

    fn session(participants: &[&str]) -> SessionInfo {
        SessionInfo {
            session_id: "s".into(),
            participants: participants.iter().map(|id| id.to_string()).collect(),
            task: None,
            site: None,
        }
    }

    /// What `decode` gave before the fast path existed: serde_json, then the same checks.
    fn serde_only(
        kind: SchemaKind,
        payload: &[u8],
        session: &SessionInfo,
    ) -> Result<Decoded, DecodeError> {
        match kind {
            SchemaKind::AudioFeatures => check_audio(parse(payload)?, session).map(Decoded::plain),
            SchemaKind::HeadPoses => check_heads(parse(payload)?, session),
            other => panic!("no fast path for {other:?}"),
        }
    }

    /// `Debug` prints every finite `f64` so that it reads back to the same bits (and tells
    /// `-0.0` from `0.0`), so equal text is a bit-for-bit comparison of the outcomes.
    fn assert_agrees(kind: SchemaKind, payload: &[u8], session: &SessionInfo) {
        assert_eq!(
            format!("{:?}", decode(kind, payload, session)),
            format!("{:?}", serde_only(kind, payload, session)),
            "{}",
            String::from_utf8_lossy(payload)
        );
    }

    fn audio_with_energy(energy: &str) -> String {
        format!(r#"{{"participant":"p0","energy":{energy},"pitch":null,"speaking":false}}"#)
    }

    #[test]
    fn canonical_audio_is_read_field_by_field() {
        let roster = session(&["p0", "p1"]);
        let payload = br#"{"participant":"p1","energy":-65.75,"pitch":182.5,"speaking":true}"#;
        assert!(audio(payload).is_some());
        assert_eq!(
            decode(SchemaKind::AudioFeatures, payload, &roster).map(|decoded| decoded.kind),
            Ok(EventKind::Audio(AudioFrame {
                participant: 1,
                energy: -65.75,
                pitch: Some(182.5),
                speaking: true
            }))
        );
        let unvoiced = br#"{"participant":"p0","energy":-60,"pitch":null,"speaking":false}"#;
        let parsed = audio(unvoiced).expect("canonical");
        assert_eq!(
            (parsed.energy, parsed.pitch, parsed.speaking),
            (-60.0, None, false)
        );
    }

    #[test]
    fn canonical_head_poses_are_read_head_by_head() {
        let roster = session(&["p0", "p1"]);
        let payload = concat!(
            r#"{"heads":[{"participant":"p0","position":{"x":0.7668,"y":-0.3601,"z":1.1601},"#,
            r#""orientation":{"x":-0.01965,"y":0.01857,"z":0.99305,"w":0.11453}},"#,
            r#"{"participant":"p7","position":{"x":0,"y":0,"z":1},"#,
            r#""orientation":{"x":0,"y":0,"z":0,"w":1}}]}"#
        );
        assert!(head_poses(payload.as_bytes()).is_some());
        assert_eq!(
            decode(SchemaKind::HeadPoses, payload.as_bytes(), &roster),
            Ok(Decoded {
                unknown_heads: vec!["p7".into()],
                ..Decoded::plain(EventKind::HeadPoses(vec![HeadPose {
                    participant: 0,
                    position: [0.7668, -0.3601, 1.1601],
                    orientation: [-0.01965, 0.01857, 0.99305, 0.11453],
                }]))
            })
        );
        let empty = head_poses(br#"{"heads":[]}"#).expect("canonical");
        assert!(empty.heads.is_empty());
    }

    #[test]
    fn other_layouts_are_left_to_serde() {
        let roster = session(&["p0", "p1"]);
        let audio_variants = [
            r#"{"participant": "p0","energy":-30,"pitch":null,"speaking":false}"#,
            r#"{"participant":"p0","energy":-30,"pitch":null,"speaking":false} "#,
            " {\"participant\":\"p0\",\"energy\":-30,\"pitch\":null,\"speaking\":false}",
            r#"{"energy":-30,"participant":"p0","pitch":null,"speaking":false}"#,
            r#"{"participant":"p\u0031","energy":-30,"pitch":null,"speaking":false}"#,
            r#"{"participant":"p\"0","energy":-30,"pitch":null,"speaking":false}"#,
            "{\"participant\":\"p\t0\",\"energy\":-30,\"pitch\":null,\"speaking\":false}",
            "{\"participant\":\"p\u{e9}\",\"energy\":-30,\"pitch\":null,\"speaking\":false}",
            r#"{"participant":"p0","energy":-30,"pitch":null,"speaking":false,"x":1}"#,
            r#"{"participant":"p0","energy":-30,"pitch":null}"#,
            r#"{"participant":"p0","energy":-30,"pitch":null,"speaking":0}"#,
            r#"{"participant":"p0","energy":-30,"pitch":null,"speaking":false}}"#,
        ];
        for payload in audio_variants {
            assert!(audio(payload.as_bytes()).is_none(), "{payload}");
            assert_agrees(SchemaKind::AudioFeatures, payload.as_bytes(), &roster);
        }
        let head = r#"{"participant":"p0","position":{"x":0,"y":0,"z":1},"orientation":{"x":0,"y":0,"z":0,"w":1}}"#;
        let head_variants = [
            format!(r#"{{"heads":[{head},]}}"#),
            format!(r#"{{"heads":[{head} ]}}"#),
            format!(r#"{{"heads":[{head}],"extra":1}}"#),
            format!(
                r#"{{"heads":[{}]}}"#,
                head.replace(r#""x":0,"y""#, r#""y":0,"x""#)
            ),
            format!(r#"{{"heads":[{}]}}"#, head.replace(r#","w":1"#, "")),
            r#"{"heads":[]"#.to_string(),
        ];
        for payload in &head_variants {
            assert!(head_poses(payload.as_bytes()).is_none(), "{payload}");
            assert_agrees(SchemaKind::HeadPoses, payload.as_bytes(), &roster);
        }
    }

    #[test]
    fn numbers_outside_the_json_grammar_or_f64_are_declined() {
        let roster = session(&["p0"]);
        for number in [
            "1.",
            "01",
            "-01",
            "+1",
            ".5",
            "-",
            "1e",
            "1e+",
            "1.e5",
            "1e999",
            "-1e999",
            "NaN",
            "Infinity",
            "-Infinity",
            "0x10",
            "1.2.3",
            "1_0",
        ] {
            let payload = audio_with_energy(number);
            assert!(audio(payload.as_bytes()).is_none(), "{number}");
            assert_agrees(SchemaKind::AudioFeatures, payload.as_bytes(), &roster);
        }
        let overflow = audio_with_energy("1e999");
        assert!(matches!(
            decode(SchemaKind::AudioFeatures, overflow.as_bytes(), &roster),
            Err(DecodeError::NonFinite(_))
        ));
    }

    #[test]
    fn numbers_in_the_grammar_agree_with_serde_to_the_bit() {
        let roster = session(&["p0"]);
        let cases = [
            ("0", 0.0),
            ("-0", -0.0),
            ("-0.0", -0.0),
            ("12", 12.0),
            ("2.5e+3", 2500.0),
            ("1E-5", 1e-5),
            ("1e-400", 0.0),
            ("-1e-400", -0.0),
            ("18446744073709551616", 18446744073709551616.0),
            ("-9223372036854775809", -9223372036854775809.0),
            ("9007199254740993", 9007199254740992.0),
            ("0.1000000000000000055511151231257827", 0.1),
        ];
        for (number, expected) in cases {
            let payload = audio_with_energy(number);
            let parsed = audio(payload.as_bytes()).expect(number);
            assert_eq!(parsed.energy.to_bits(), f64::to_bits(expected), "{number}");
            assert_agrees(SchemaKind::AudioFeatures, payload.as_bytes(), &roster);
        }
    }

    /// Checks stay with the shared code: a canonical payload the schema forbids is diagnosed
    /// exactly as serde_json's reading of it would be.
    #[test]
    fn canonical_payloads_that_break_the_schema_get_the_same_errors() {
        let roster = session(&["p0", "p1"]);
        let audio_cases = [
            r#"{"participant":"p0","energy":-30,"pitch":0,"speaking":true}"#,
            r#"{"participant":"p9","energy":-30,"pitch":null,"speaking":true}"#,
        ];
        for payload in audio_cases {
            assert!(audio(payload.as_bytes()).is_some());
            assert_agrees(SchemaKind::AudioFeatures, payload.as_bytes(), &roster);
        }
        let head = |id: &str, w: &str| {
            format!(
                r#"{{"participant":"{id}","position":{{"x":0,"y":0,"z":1}},"orientation":{{"x":0,"y":0,"z":0,"w":{w}}}}}"#
            )
        };
        let head_cases = [
            format!(r#"{{"heads":[{},{}]}}"#, head("p1", "1"), head("p1", "1")),
            format!(r#"{{"heads":[{}]}}"#, head("p0", "1.5")),
            format!(r#"{{"heads":[{}]}}"#, head("p0", "0")),
            format!(r#"{{"heads":[{}]}}"#, head("stranger", "0")),
        ];
        for payload in &head_cases {
            assert!(head_poses(payload.as_bytes()).is_some());
            assert!(decode(SchemaKind::HeadPoses, payload.as_bytes(), &roster).is_err());
            assert_agrees(SchemaKind::HeadPoses, payload.as_bytes(), &roster);
        }
    }

    /// A finite `f64` of any magnitude, or one of the tracker's ordinary size.
    fn any_finite() -> impl Strategy<Value = f64> {
        prop_oneof![
            prop::num::f64::POSITIVE
                | prop::num::f64::NEGATIVE
                | prop::num::f64::NORMAL
                | prop::num::f64::SUBNORMAL
                | prop::num::f64::ZERO,
            -2.0..2.0f64,
            // The simulator's values: a few decimals, which take the exact path.
            (-2.0..2.0f64).prop_map(|value| (value * 1e4).round() / 1e4),
        ]
    }

    /// Printed the way Rust prints it, plainly (`{}`) or in scientific notation (`{:e}`).
    fn printed() -> impl Strategy<Value = String> {
        (any_finite(), any::<bool>()).prop_map(|(value, scientific)| {
            if scientific {
                format!("{value:e}")
            } else {
                format!("{value}")
            }
        })
    }

    fn participant_id() -> impl Strategy<Value = String> {
        "[a-zA-Z0-9_ .:-]{1,8}"
    }

    /// A roster, and an id that is in it or (one time in four) a stranger.
    fn roster_and_id() -> impl Strategy<Value = (Vec<String>, String)> {
        prop::collection::vec(participant_id(), 1..6).prop_flat_map(|roster| {
            let count = roster.len();
            (Just(roster), 0..count + count / 3 + 1, participant_id()).prop_map(
                |(roster, pick, stranger)| {
                    let id = roster.get(pick).cloned().unwrap_or(stranger);
                    (roster, id)
                },
            )
        })
    }

    fn audio_payload() -> impl Strategy<Value = (Vec<String>, String)> {
        (
            roster_and_id(),
            printed(),
            prop::option::of(printed()),
            any::<bool>(),
        )
            .prop_map(|((roster, id), energy, pitch, speaking)| {
                let pitch = pitch.unwrap_or_else(|| "null".into());
                let payload = format!(
                    r#"{{"participant":"{id}","energy":{energy},"pitch":{pitch},"speaking":{speaking}}}"#
                );
                (roster, payload)
            })
    }

    fn head_poses_payload() -> impl Strategy<Value = (Vec<String>, String)> {
        let component =
            || prop_oneof![3 => (-1.0..=1.0f64).prop_map(|c| format!("{c}")), 1 => printed()];
        let head = (
            participant_id(),
            prop::collection::vec(printed(), 3),
            prop::collection::vec(component(), 4),
        );
        (
            prop::collection::vec(participant_id(), 1..6),
            prop::collection::vec(head, 0..5),
            prop::collection::vec(any::<prop::sample::Index>(), 5),
        )
            .prop_map(|(roster, heads, picks)| {
                let heads: Vec<String> = heads
                    .into_iter()
                    .zip(picks)
                    .map(|((stranger, position, orientation), pick)| {
                        // Mostly roster members, so that the duplicate check is reached too.
                        let id = if pick.index(4) == 0 {
                            stranger
                        } else {
                            pick.get(&roster).clone()
                        };
                        format!(
                            r#"{{"participant":"{id}","position":{{"x":{},"y":{},"z":{}}},"orientation":{{"x":{},"y":{},"z":{},"w":{}}}}}"#,
                            position[0], position[1], position[2],
                            orientation[0], orientation[1], orientation[2], orientation[3]
                        )
                    })
                    .collect();
                (roster, format!(r#"{{"heads":[{}]}}"#, heads.join(",")))
            })
    }

    fn roster_session(roster: &[String]) -> SessionInfo {
        let ids: Vec<&str> = roster.iter().map(String::as_str).collect();
        session(&ids)
    }

    /// One byte deleted, or one inserted, at a place picked by `index`.
    fn mutated(payload: &str, index: prop::sample::Index, insert: Option<u8>) -> Vec<u8> {
        let mut bytes = payload.as_bytes().to_vec();
        match insert {
            Some(byte) => bytes.insert(index.index(bytes.len() + 1), byte),
            None => {
                bytes.remove(index.index(bytes.len()));
            }
        }
        bytes
    }

    /// Bytes worth inserting: JSON's punctuation, digits and letters, whitespace, escapes.
    fn inserted_byte() -> impl Strategy<Value = Option<u8>> {
        prop::option::of(prop_oneof![
            prop::sample::select(b"{}[]:,\"\\ \t\n.-+eE0123456789nultrfsaxyzwp".to_vec()),
            any::<u8>(),
        ])
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        #[test]
        fn canonical_audio_is_taken_and_agrees((roster, payload) in audio_payload()) {
            prop_assert!(audio(payload.as_bytes()).is_some(), "{}", payload);
            assert_agrees(SchemaKind::AudioFeatures, payload.as_bytes(), &roster_session(&roster));
        }

        #[test]
        fn canonical_head_poses_are_taken_and_agree((roster, payload) in head_poses_payload()) {
            prop_assert!(head_poses(payload.as_bytes()).is_some(), "{}", payload);
            assert_agrees(SchemaKind::HeadPoses, payload.as_bytes(), &roster_session(&roster));
        }

        #[test]
        fn mutated_audio_is_declined_or_agrees(
            (roster, payload) in audio_payload(),
            index in any::<prop::sample::Index>(),
            insert in inserted_byte(),
        ) {
            let bytes = mutated(&payload, index, insert);
            assert_agrees(SchemaKind::AudioFeatures, &bytes, &roster_session(&roster));
        }

        #[test]
        fn mutated_head_poses_are_declined_or_agree(
            (roster, payload) in head_poses_payload(),
            index in any::<prop::sample::Index>(),
            insert in inserted_byte(),
        ) {
            let bytes = mutated(&payload, index, insert);
            assert_agrees(SchemaKind::HeadPoses, &bytes, &roster_session(&roster));
        }

        /// Short decimals take Clinger's exact path; it must give `str::parse`'s bits.
        #[test]
        fn short_decimals_agree_with_str_parse(
            significand in 0u64..1_000_000_000_000_000,
            point in 0usize..16,
            exponent in prop::option::of(-40i32..40),
            negative in any::<bool>(),
        ) {
            let digits = significand.to_string();
            let point = point.min(digits.len());
            let (whole, fraction) = digits.split_at(digits.len() - point);
            let whole = if whole.is_empty() { "0" } else { whole };
            let mut text = if fraction.is_empty() {
                whole.to_string()
            } else {
                format!("{whole}.{fraction}")
            };
            if negative {
                text.insert(0, '-');
            }
            if let Some(exponent) = exponent {
                text.push_str(&format!("e{exponent}"));
            }
            let mut cursor = Cursor::new(text.as_bytes());
            let parsed = cursor.number().expect("in the grammar");
            prop_assert!(cursor.end().is_some());
            let expected: f64 = text.parse().expect("in the grammar");
            prop_assert_eq!(parsed.to_bits(), expected.to_bits(), "{}", text);
        }

        /// With `float_roundtrip`, serde_json rounds long decimals correctly, as `str::parse`
        /// does; without it, serde_json is off by an ulp on some of these.
        #[test]
        fn serde_json_rounds_long_decimals_as_str_parse_does(
            digits in "[1-9][0-9]{0,24}",
            fraction in "[0-9]{1,24}",
            exponent in -340i32..320,
        ) {
            let text = format!("{digits}.{fraction}e{exponent}");
            let expected: f64 = text.parse().expect("grammar");
            prop_assume!(expected.is_finite());
            let parsed: f64 = serde_json::from_str(&text).expect("finite");
            prop_assert_eq!(parsed.to_bits(), expected.to_bits(), "{}", text);
        }
    }
}
