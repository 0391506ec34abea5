//! A byte-level reader of the two high-rate schemas, for payloads in any JSON layout: any
//! whitespace between tokens, object members in any order.
//!
//! It builds the same payload structs serde would and hands them to the same checks, so it only
//! has to agree with serde_json on *syntax*; anything it does not recognise (escapes in strings,
//! control characters, a missing, repeated or unknown member, numbers outside the JSON grammar,
//! non-finite values, anything but an object where the schema has one) is declined with `None`
//! and left to serde_json, which also produces the diagnostics. Numbers with few digits are
//! converted exactly (Clinger's fast path), the rest by `str::parse::<f64>`; both are correctly
//! rounded, as serde_json is with its `float_roundtrip` feature.

use super::{AudioPayload, HeadPayload, HeadPosesPayload, Quaternion, Vector3};
use crate::model::SessionInfo;
use std::borrow::Cow;

/// Whether a channel's payloads are in another layout than the compact one: once one was read
/// by the schema-order reader, that reader (which takes the compact layout too) is tried first.
/// A channel's payloads come from one writer, so nearly all are in one layout, and the compact
/// reader costs some 70 instructions to decline a payload, a sixth of an audio frame's whole
/// reading.
#[derive(Debug, Default, Clone, Copy)]
pub(super) struct Layout {
    spaced: bool,
}

/// The `tgm.AudioFeatures` payload, if the fast path reads it.
///
/// Three readers, each declining what it does not know: the layout tgm's simulator and
/// serde_json write (members in schema order, no whitespace), matched by its literal
/// punctuation; members in schema order with any whitespace (Python's `json.dumps` writes them
/// so); and any layout. Each is cheaper than the next on what it takes (the general reader costs
/// some 800 more instructions per message than the first, BENCHMARKS.md), and nearly every
/// message of a recording is in one of the first two layouts, which `layout` tells apart.
/// Participant ids are looked up in `session`'s roster as they are read ([`Cursor::participant`]).
///
/// Kept out of line: inlined into the decoder's dispatch, the readers lost registers to the
/// other schemas' paths (callgrind: some 11 M more instructions for a 20-minute session).
#[inline(never)]
pub(super) fn audio<'a>(
    payload: &'a [u8],
    session: &'a SessionInfo,
    layout: &mut Layout,
) -> Option<AudioPayload<'a>> {
    if !layout.spaced {
        if let Some(read) = canonical_audio(payload, session) {
            return Some(read);
        }
    }
    if let Some(read) = schema_order_audio(payload, session) {
        layout.spaced = true;
        return Some(read);
    }
    any_layout_audio(payload, session)
}

#[inline(always)]
fn canonical_audio<'a>(payload: &'a [u8], session: &'a SessionInfo) -> Option<AudioPayload<'a>> {
    let mut cursor = Cursor::new(payload);
    cursor.literal(br#"{"participant":"#)?;
    // A payload in another layout is declined before its id is looked up.
    if cursor.peek() != b'"' {
        return None;
    }
    let (participant, node) = cursor.participant(session)?;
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
        participant,
        node,
        energy,
        pitch,
        speaking,
    })
}

/// The members in schema order, with any whitespace between tokens ([`Cursor::member`]).
#[inline(never)]
fn schema_order_audio<'a>(payload: &'a [u8], session: &'a SessionInfo) -> Option<AudioPayload<'a>> {
    let mut cursor = Cursor::new(payload);
    cursor.member(br#"{"participant":"#, br#"{"participant": "#)?;
    let (participant, node) = cursor.participant(session)?;
    cursor.member(br#","energy":"#, br#", "energy": "#)?;
    let energy = cursor.number()?;
    cursor.member(br#","pitch":"#, br#", "pitch": "#)?;
    let pitch = if cursor.null() {
        None
    } else {
        Some(cursor.number()?)
    };
    cursor.member(br#","speaking":"#, br#", "speaking": "#)?;
    let speaking = cursor.boolean()?;
    cursor.punctuation(b'}')?;
    cursor.end()?;
    Some(AudioPayload {
        participant,
        node,
        energy,
        pitch,
        speaking,
    })
}

#[inline(never)]
fn any_layout_audio<'a>(payload: &'a [u8], session: &'a SessionInfo) -> Option<AudioPayload<'a>> {
    let mut cursor = Cursor::new(payload);
    let mut participant = None;
    let mut energy = None;
    let mut pitch = None;
    let mut speaking = None;
    const KEYS: &[&[u8]] = &[b"participant", b"energy", b"pitch", b"speaking"];
    cursor.object(KEYS, |cursor, key| {
        if is(key, b"participant") {
            once(&mut participant, cursor.participant(session)?)
        } else if is(key, b"energy") {
            once(&mut energy, cursor.number()?)
        } else if is(key, b"pitch") {
            let value = if cursor.null() {
                None
            } else {
                Some(cursor.number()?)
            };
            once(&mut pitch, value)
        } else if is(key, b"speaking") {
            once(&mut speaking, cursor.boolean()?)
        } else {
            None
        }
    })?;
    cursor.end()?;
    let (participant, node) = participant?;
    Some(AudioPayload {
        participant,
        node,
        energy: energy?,
        pitch: pitch?,
        speaking: speaking?,
    })
}

/// The `tgm.HeadPoses` payload, if the fast path reads it; by the same three readers as
/// [`audio`], and out of line for the same reason.
#[inline(never)]
pub(super) fn head_poses<'a>(
    payload: &'a [u8],
    session: &'a SessionInfo,
    layout: &mut Layout,
) -> Option<HeadPosesPayload<'a>> {
    if !layout.spaced {
        if let Some(read) = canonical_head_poses(payload, session) {
            return Some(read);
        }
    }
    if let Some(read) = schema_order_head_poses(payload, session) {
        layout.spaced = true;
        return Some(read);
    }
    any_layout_head_poses(payload, session)
}

#[inline(always)]
fn canonical_head_poses<'a>(
    payload: &'a [u8],
    session: &'a SessionInfo,
) -> Option<HeadPosesPayload<'a>> {
    let mut cursor = Cursor::new(payload);
    cursor.literal(br#"{"heads":["#)?;
    let mut heads = Vec::new();
    if cursor.literal(b"]").is_none() {
        loop {
            heads.push(canonical_head(&mut cursor, session)?);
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

fn canonical_head<'a>(
    cursor: &mut Cursor<'a>,
    session: &'a SessionInfo,
) -> Option<HeadPayload<'a>> {
    cursor.literal(br#"{"participant":"#)?;
    let (participant, node) = cursor.participant(session)?;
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
        participant,
        node,
        position,
        orientation: Quaternion { x, y, z, w },
    })
}

#[inline(never)]
fn schema_order_head_poses<'a>(
    payload: &'a [u8],
    session: &'a SessionInfo,
) -> Option<HeadPosesPayload<'a>> {
    let mut cursor = Cursor::new(payload);
    cursor.member(br#"{"heads":"#, br#"{"heads": "#)?;
    let mut heads = Vec::new();
    cursor.array(|cursor| {
        heads.push(schema_order_head(cursor, session)?);
        Some(())
    })?;
    cursor.punctuation(b'}')?;
    cursor.end()?;
    Some(HeadPosesPayload { heads })
}

fn schema_order_head<'a>(
    cursor: &mut Cursor<'a>,
    session: &'a SessionInfo,
) -> Option<HeadPayload<'a>> {
    cursor.member(br#"{"participant":"#, br#"{"participant": "#)?;
    let (participant, node) = cursor.participant(session)?;
    cursor.member(br#","position":"#, br#", "position": "#)?;
    cursor.member(br#"{"x":"#, br#"{"x": "#)?;
    let x = cursor.number()?;
    cursor.member(br#","y":"#, br#", "y": "#)?;
    let y = cursor.number()?;
    cursor.member(br#","z":"#, br#", "z": "#)?;
    let z = cursor.number()?;
    let position = Vector3 { x, y, z };
    cursor.punctuation(b'}')?;
    cursor.member(br#","orientation":"#, br#", "orientation": "#)?;
    cursor.member(br#"{"x":"#, br#"{"x": "#)?;
    let x = cursor.number()?;
    cursor.member(br#","y":"#, br#", "y": "#)?;
    let y = cursor.number()?;
    cursor.member(br#","z":"#, br#", "z": "#)?;
    let z = cursor.number()?;
    cursor.member(br#","w":"#, br#", "w": "#)?;
    let w = cursor.number()?;
    cursor.punctuation(b'}')?;
    cursor.punctuation(b'}')?;
    Some(HeadPayload {
        participant,
        node,
        position,
        orientation: Quaternion { x, y, z, w },
    })
}

#[inline(never)]
fn any_layout_head_poses<'a>(
    payload: &'a [u8],
    session: &'a SessionInfo,
) -> Option<HeadPosesPayload<'a>> {
    let mut cursor = Cursor::new(payload);
    let mut heads = None;
    cursor.object(&[b"heads"], |cursor, key| {
        if !is(key, b"heads") {
            return None;
        }
        let mut list = Vec::new();
        cursor.array(|cursor| {
            list.push(head(cursor, session)?);
            Some(())
        })?;
        once(&mut heads, list)
    })?;
    cursor.end()?;
    Some(HeadPosesPayload { heads: heads? })
}

fn head<'a>(cursor: &mut Cursor<'a>, session: &'a SessionInfo) -> Option<HeadPayload<'a>> {
    let mut participant = None;
    let mut position = None;
    let mut orientation = None;
    const KEYS: &[&[u8]] = &[b"participant", b"position", b"orientation"];
    cursor.object(KEYS, |cursor, key| {
        if is(key, b"participant") {
            once(&mut participant, cursor.participant(session)?)
        } else if is(key, b"position") {
            let [x, y, z] = cursor.components(*b"xyz")?;
            once(&mut position, Vector3 { x, y, z })
        } else if is(key, b"orientation") {
            let [x, y, z, w] = cursor.components(*b"xyzw")?;
            once(&mut orientation, Quaternion { x, y, z, w })
        } else {
            None
        }
    })?;
    let (participant, node) = participant?;
    Some(HeadPayload {
        participant,
        node,
        position: position?,
        orientation: orientation?,
    })
}

/// Whether `key` is `name`; the name's length is a constant, so this is a few loads.
#[inline(always)]
fn is<const LENGTH: usize>(key: &[u8], name: &[u8; LENGTH]) -> bool {
    <&[u8; LENGTH]>::try_from(key).is_ok_and(|key| key == name)
}

/// Fills a member's slot; a member given twice is declined (serde_json reports it as a
/// duplicate field).
#[inline(always)]
fn once<T>(slot: &mut Option<T>, value: T) -> Option<()> {
    if slot.is_some() {
        return None;
    }
    *slot = Some(value);
    Some(())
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

    /// The byte at the read position; a NUL past the end, which no step accepts.
    #[inline(always)]
    fn peek(&self) -> u8 {
        self.bytes.get(self.position).copied().unwrap_or(0)
    }

    /// Skips JSON's four whitespace bytes, as serde_json does between any two tokens.
    #[inline(always)]
    fn whitespace(&mut self) {
        // One comparison when no whitespace follows, the common case: every byte JSON calls
        // whitespace is at most a space.
        while self.peek() <= b' ' && matches!(self.peek(), b' ' | b'\n' | b'\t' | b'\r') {
            self.position += 1;
        }
    }

    /// The byte `expected`, after any whitespace.
    ///
    /// Whitespace is looked for only where the expected byte is not, here and before values, so
    /// that a payload without whitespace costs no comparison for it.
    #[inline(always)]
    fn punctuation(&mut self, expected: u8) -> Option<()> {
        if self.peek() != expected {
            self.whitespace();
        }
        if self.peek() == expected {
            self.position += 1;
            Some(())
        } else {
            None
        }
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

    /// The punctuation before a member's value, given as its compact text (`,"energy":`: the
    /// byte before the key, the quoted key, the colon) and as Python's `json.dumps` writes it by
    /// default (`, "energy": `), with any whitespace between the tokens. Each text is compared in
    /// one go (a few loads) before the tokens are taken one by one. A key has no escape or
    /// control character, so its bytes are what a string scan would give. Whitespace after the
    /// colon is left to the value's reader.
    #[inline(always)]
    fn member<const COMPACT: usize, const SPACED: usize>(
        &mut self,
        compact: &[u8; COMPACT],
        spaced: &[u8; SPACED],
    ) -> Option<()> {
        if self.literal(compact).is_some() || self.literal(spaced).is_some() {
            return Some(());
        }
        self.member_tokens(compact)
    }

    /// [`Self::member`] in any other layout: `compact` is one punctuation byte, the quoted key
    /// and a colon.
    #[inline(always)]
    fn member_tokens<const LENGTH: usize>(&mut self, compact: &[u8; LENGTH]) -> Option<()> {
        let (&before, rest) = compact.split_first()?;
        let (&colon, key) = rest.split_last()?;
        self.punctuation(before)?;
        self.whitespace();
        let end = self.position.checked_add(key.len())?;
        if self.bytes.get(self.position..end)? != key {
            return None;
        }
        self.position = end;
        self.punctuation(colon)
    }

    /// Nothing but whitespace is left.
    fn end(&mut self) -> Option<()> {
        if self.position != self.bytes.len() {
            self.whitespace();
        }
        (self.position == self.bytes.len()).then_some(())
    }

    /// An object, its members handed one by one to `member` as the key's bytes with the cursor
    /// on the value; `member` reads the value or declines. An empty object is declined: every
    /// object of these schemas has required members.
    ///
    /// `keys` are the schema's member names in schema order: each key is first compared with
    /// the name expected next and its closing quote (a few loads), and scanned byte by byte
    /// only when that fails (some 9 instructions a byte). A name has no escape or control
    /// character, so a match is the bytes the scan would give.
    #[inline(always)]
    fn object(
        &mut self,
        keys: &[&'static [u8]],
        mut member: impl FnMut(&mut Self, &'a [u8]) -> Option<()>,
    ) -> Option<()> {
        self.punctuation(b'{')?;
        let mut expected = 0;
        loop {
            self.punctuation(b'"')?;
            let key = match self.name(keys, expected) {
                Some(found) => {
                    expected = found + 1;
                    keys[found]
                }
                None => self.raw_string()?,
            };
            self.punctuation(b':')?;
            self.whitespace();
            member(self, key)?;
            self.whitespace();
            match self.peek() {
                b',' => self.position += 1,
                b'}' => {
                    self.position += 1;
                    return Some(());
                }
                _ => return None,
            }
        }
    }

    /// An array, each element read by `element` (which starts at the element's first byte).
    #[inline(always)]
    fn array(&mut self, mut element: impl FnMut(&mut Self) -> Option<()>) -> Option<()> {
        self.punctuation(b'[')?;
        self.whitespace();
        if self.peek() == b']' {
            self.position += 1;
            return Some(());
        }
        loop {
            element(self)?;
            self.whitespace();
            match self.peek() {
                b',' => {
                    self.position += 1;
                    self.whitespace();
                }
                b']' => {
                    self.position += 1;
                    return Some(());
                }
                _ => return None,
            }
        }
    }

    /// An object of numbers whose keys are the single letters of `names`, each exactly once,
    /// in any order; the values in the order of `names`.
    #[inline(always)]
    fn components<const COUNT: usize>(&mut self, names: [u8; COUNT]) -> Option<[f64; COUNT]> {
        let mut values = [None; COUNT];
        // One-letter keys: the byte scan is as quick as a comparison.
        self.object(&[], |cursor, key| {
            let &[name] = key else { return None };
            let slot = names.iter().position(|candidate| *candidate == name)?;
            once(&mut values[slot], cursor.number()?)
        })?;
        let mut components = [0.0; COUNT];
        for (component, value) in components.iter_mut().zip(values) {
            *component = value?;
        }
        Some(components)
    }

    /// Which of `keys` (tried from `expected` on, then from the start) the string after the
    /// opening quote is, with its closing quote; the cursor past it.
    #[inline(always)]
    fn name(&mut self, keys: &[&'static [u8]], expected: usize) -> Option<usize> {
        let rest = self.bytes.get(self.position..)?;
        let found = (expected..keys.len())
            .chain(0..expected.min(keys.len()))
            .find(|&index| {
                let key = keys[index];
                rest.len() > key.len() && rest[key.len()] == b'"' && &rest[..key.len()] == key
            })?;
        self.position += keys[found].len() + 1;
        Some(found)
    }

    /// The rest of a string whose opening quote was matched, as raw bytes, and its closing
    /// quote. A backslash (an escape, which would change what the bytes mean) or a control
    /// character (which JSON forbids in strings) declines.
    #[inline(always)]
    fn raw_string(&mut self) -> Option<&'a [u8]> {
        let rest = self.bytes.get(self.position..)?;
        let length = rest
            .iter()
            .position(|&byte| matches!(byte, b'"' | b'\\' | 0..=0x1f))?;
        if rest[length] != b'"' {
            return None;
        }
        self.position += length + 1;
        Some(&rest[..length])
    }

    /// A participant id (a string value), and its node if the roster has it. Without escapes
    /// its bytes are its text; bytes equal to a roster entry's are that entry's text, so only
    /// an id the roster lacks is checked for UTF-8 here (a call that cost some 50 instructions
    /// per message), and the checks after the fast path need not look the id up again.
    #[inline(always)]
    fn participant(&mut self, session: &'a SessionInfo) -> Option<(Cow<'a, str>, Option<usize>)> {
        self.punctuation(b'"')?;
        let raw = self.raw_string()?;
        Some(match session.roster_entry(raw) {
            Some((node, text)) => (Cow::Borrowed(text), Some(node)),
            None => (Cow::Borrowed(std::str::from_utf8(raw).ok()?), None),
        })
    }

    /// `true` or `false`, after any whitespace.
    #[inline(always)]
    fn boolean(&mut self) -> Option<bool> {
        if !matches!(self.peek(), b't' | b'f') {
            self.whitespace();
        }
        if self.literal(b"true").is_some() {
            Some(true)
        } else {
            self.literal(b"false").map(|()| false)
        }
    }

    /// Whether `null` is next (after any whitespace); the cursor past it if so.
    #[inline(always)]
    fn null(&mut self) -> bool {
        if self.peek() != b'n' {
            self.whitespace();
        }
        self.literal(b"null").is_some()
    }

    /// A finite number in JSON's grammar, `-?(0|[1-9][0-9]*)(\.[0-9]+)?([eE][+-]?[0-9]+)?`,
    /// after any whitespace.
    /// The caller checks that punctuation or whitespace follows, which declines a valid prefix
    /// of a longer token (`01`, `1.2.3`).
    #[inline(always)]
    fn number(&mut self) -> Option<f64> {
        if !matches!(self.peek(), b'-' | b'0'..=b'9') {
            self.whitespace();
        }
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
    use super::super::{audio as check_audio, decode, decode_in, head_poses as check_heads, parse};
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

    /// Both states a channel's [`Layout`] can be in.
    fn layouts() -> [Layout; 2] {
        [Layout { spaced: false }, Layout { spaced: true }]
    }

    /// `Debug` prints every finite `f64` so that it reads back to the same bits (and tells
    /// `-0.0` from `0.0`), so equal text is a bit-for-bit comparison of the outcomes; whichever
    /// layout the channel's latest payload was in.
    fn assert_agrees(kind: SchemaKind, payload: &[u8], session: &SessionInfo) {
        let expected = format!("{:?}", serde_only(kind, payload, session));
        for mut layout in layouts() {
            assert_eq!(
                format!("{:?}", decode_in(kind, payload, session, &mut layout)),
                expected,
                "{} after {layout:?}",
                String::from_utf8_lossy(payload)
            );
        }
    }

    /// The fast path's reading of an audio payload, the same whichever layout came before.
    fn audio<'a>(payload: &'a [u8], session: &'a SessionInfo) -> Option<AudioPayload<'a>> {
        let [mut compact, mut spaced] = layouts();
        let read = super::audio(payload, session, &mut compact);
        let again = super::audio(payload, session, &mut spaced);
        assert_eq!(format!("{read:?}"), format!("{again:?}"));
        read
    }

    /// As [`audio`], for head poses.
    fn head_poses<'a>(payload: &'a [u8], session: &'a SessionInfo) -> Option<HeadPosesPayload<'a>> {
        let [mut compact, mut spaced] = layouts();
        let read = super::head_poses(payload, session, &mut compact);
        let again = super::head_poses(payload, session, &mut spaced);
        assert_eq!(format!("{read:?}"), format!("{again:?}"));
        read
    }

    fn audio_with_energy(energy: &str) -> String {
        format!(r#"{{"participant":"p0","energy":{energy},"pitch":null,"speaking":false}}"#)
    }

    #[test]
    fn canonical_audio_is_read_field_by_field() {
        let roster = session(&["p0", "p1"]);
        let payload = br#"{"participant":"p1","energy":-65.75,"pitch":182.5,"speaking":true}"#;
        assert!(audio(payload, &roster).is_some());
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
        let parsed = audio(unvoiced, &roster).expect("canonical");
        assert_eq!(
            (parsed.energy, parsed.pitch, parsed.speaking),
            (-60.0, None, false)
        );
        // p0 is the roster's first entry; a stranger's id is kept as text, to be reported.
        assert_eq!(parsed.node, Some(0));
        let stranger = br#"{"participant":"p9","energy":-60,"pitch":null,"speaking":false}"#;
        let parsed = audio(stranger, &roster).expect("canonical");
        assert_eq!((parsed.participant.as_ref(), parsed.node), ("p9", None));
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
        assert!(head_poses(payload.as_bytes(), &roster).is_some());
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
        let empty = head_poses(br#"{"heads":[]}"#, &roster).expect("canonical");
        assert!(empty.heads.is_empty());
    }

    /// Python's `json.dumps` default layout, members in another order, every kind of JSON
    /// whitespace, and ids that are not ASCII: all read by the fast path, to the same values.
    #[test]
    fn any_layout_and_member_order_is_read() {
        let roster = session(&["p0", "pé"]);
        let expected = (1, -65.75, Some(182.5), true);
        for payload in [
            r#"{"participant": "pé", "energy": -65.75, "pitch": 182.5, "speaking": true}"#,
            r#"{"speaking":true,"pitch":182.5,"participant":"pé","energy":-65.75}"#,
            " \r\n{\t\"energy\" :-65.75 ,\n  \"speaking\":\rtrue,\"pitch\"\n:\n1825e-1,\"participant\":\"p\u{e9}\"}\n ",
        ] {
            assert!(audio(payload.as_bytes(), &roster).is_some(), "{payload}");
            let Ok(Decoded {
                kind: EventKind::Audio(frame),
                ..
            }) = decode(SchemaKind::AudioFeatures, payload.as_bytes(), &roster)
            else {
                panic!("{payload} did not decode");
            };
            assert_eq!(
                (frame.participant, frame.energy, frame.pitch, frame.speaking),
                expected,
                "{payload}"
            );
            assert_agrees(SchemaKind::AudioFeatures, payload.as_bytes(), &roster);
        }
        let spaced = concat!(
            r#"{"heads": [{"participant": "p0", "position": {"x": 0.7668, "y": -0.3601, "z": 1.1601}, "#,
            r#""orientation": {"x": -0.01965, "y": 0.01857, "z": 0.99305, "w": 0.11453}}]}"#
        );
        let shuffled = concat!(
            "{ \"heads\" : [ { \"orientation\" : { \"w\" : 0.11453 , \"z\":0.99305,\"y\":0.01857,",
            "\"x\":-0.01965}, \"position\":{\"z\":1.1601,\"x\":0.7668,\"y\":-0.3601},\n",
            "\"participant\":\"p0\" } ] }"
        );
        for payload in [spaced, shuffled] {
            assert!(
                head_poses(payload.as_bytes(), &roster).is_some(),
                "{payload}"
            );
            assert_eq!(
                decode(SchemaKind::HeadPoses, payload.as_bytes(), &roster),
                Ok(Decoded::plain(EventKind::HeadPoses(vec![HeadPose {
                    participant: 0,
                    position: [0.7668, -0.3601, 1.1601],
                    orientation: [-0.01965, 0.01857, 0.99305, 0.11453],
                }]))),
                "{payload}"
            );
        }
        assert!(head_poses(b" {\"heads\" : [ \n ] } ", &roster).is_some_and(|p| p.heads.is_empty()));
    }

    /// The layout of Python's `json.dumps` and whitespace anywhere JSON allows it, members in
    /// schema order: the schema-order reader's, to values worked out by hand.
    #[test]
    fn schema_order_in_any_whitespace_is_read() {
        let roster = session(&["p0", "p1"]);
        let python =
            br#"{"participant": "p1", "energy": -65.75, "pitch": 182.5, "speaking": true}"#;
        assert!(canonical_audio(python, &roster).is_none());
        let parsed = schema_order_audio(python, &roster).expect("schema order");
        assert_eq!(
            (parsed.node, parsed.energy, parsed.pitch, parsed.speaking),
            (Some(1), -65.75, Some(182.5), true)
        );
        let compact = br#"{"participant":"p0","energy":-60,"pitch":null,"speaking":false}"#;
        let parsed = schema_order_audio(compact, &roster).expect("compact is in schema order");
        assert_eq!(
            (parsed.node, parsed.energy, parsed.pitch, parsed.speaking),
            (Some(0), -60.0, None, false)
        );
        let everywhere = " \t{\r\n\"participant\"\n:\t\"p0\" ,\"energy\" : -0 , \"pitch\" :null\n,\
                          \"speaking\":false } \n";
        let parsed = schema_order_audio(everywhere.as_bytes(), &roster).expect("any whitespace");
        assert_eq!(parsed.energy.to_bits(), (-0.0f64).to_bits());
        assert_eq!((parsed.pitch, parsed.speaking), (None, false));
        for payload in [&python[..], compact, everywhere.as_bytes()] {
            assert_agrees(SchemaKind::AudioFeatures, payload, &roster);
        }

        let heads = concat!(
            r#"{"heads": [{"participant": "p0", "position": {"x": 0.5, "y": -1e-05, "z": 1.2E+1}, "#,
            r#""orientation": {"x": 0, "y": -0.0, "z": 0.6, "w": 0.8}}, "#,
            r#"{"participant": "p9", "position": {"x": 1, "y": 2, "z": 3}, "#,
            r#""orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}]}"#
        );
        assert!(canonical_head_poses(heads.as_bytes(), &roster).is_none());
        let parsed = schema_order_head_poses(heads.as_bytes(), &roster).expect("schema order");
        let [first, stranger] = &parsed.heads[..] else {
            panic!("two heads");
        };
        assert_eq!((first.node, stranger.node), (Some(0), None));
        assert_eq!(stranger.participant, "p9");
        let position = &first.position;
        assert_eq!((position.x, position.y, position.z), (0.5, -0.00001, 12.0));
        let orientation = &first.orientation;
        assert_eq!(orientation.y.to_bits(), (-0.0f64).to_bits());
        assert_eq!((orientation.z, orientation.w), (0.6, 0.8));
        let spread =
            "\n{ \"heads\" :\t[\r\n{ \"participant\" : \"p1\" , \"position\" : { \"x\" : 1 \
                      , \"y\" : 2 , \"z\" : 3 } , \"orientation\" : { \"x\" : 0 , \"y\" : 0 , \
                      \"z\" : 0 , \"w\" : 1 } } ] } ";
        let parsed = schema_order_head_poses(spread.as_bytes(), &roster).expect("any whitespace");
        assert_eq!(parsed.heads.len(), 1);
        assert_eq!(parsed.heads[0].orientation.w, 1.0);
        let empty = schema_order_head_poses(b"{ \"heads\" : [ ] }", &roster).expect("no heads");
        assert!(empty.heads.is_empty());
        for payload in [heads, spread, "{ \"heads\" : [ ] }"] {
            assert_agrees(SchemaKind::HeadPoses, payload.as_bytes(), &roster);
        }
    }

    /// What the schema-order reader must not take, in Python's layout: escapes, repeated or
    /// unknown keys, bytes JSON does not call whitespace, numbers outside f64, a cut or a tail.
    #[test]
    fn the_schema_order_reader_declines_what_it_does_not_know() {
        let roster = session(&["p0", "p1"]);
        let python = |energy: &str| {
            format!(
                r#"{{"participant": "p0", "energy": {energy}, "pitch": null, "speaking": true}}"#
            )
        };
        let declined = [
            r#"{"p\u0061rticipant": "p0", "energy": -30, "pitch": null, "speaking": true}"#.into(),
            r#"{"participant": "p\u0030", "energy": -30, "pitch": null, "speaking": true}"#.into(),
            r#"{"participant": "p0", "participant": "p0", "energy": -30, "pitch": null, "speaking": true}"#.into(),
            r#"{"participant": "p0", "energy": -30, "pitch": null, "speaking": true, "pitch": null}"#.into(),
            r#"{"participant": "p0", "energy": -30, "pitch": null, "speaking": true, "x": 1}"#.into(),
            r#"{" participant": "p0", "energy": -30, "pitch": null, "speaking": true}"#.into(),
            r#"{"participant" "p0", "energy": -30, "pitch": null, "speaking": true}"#.into(),
            r#"{"participant": "p0" "energy": -30, "pitch": null, "speaking": true}"#.into(),
            r#"{"participant": "p0", "energy": -30, "pitch": nul, "speaking": true}"#.into(),
            r#"{"participant": "p0", "energy": -30, "pitch": null, "speaking": True}"#.into(),
            "{\"participant\":\u{b}\"p0\", \"energy\": -30, \"pitch\": null, \"speaking\": true}".into(),
            "{\"participant\": \"p0\",\u{c}\"energy\": -30, \"pitch\": null, \"speaking\": true}".into(),
            "{\"participant\": \"p0\", \"energy\":\u{a0}-30, \"pitch\": null, \"speaking\": true}".into(),
            format!("{} x", python("-30")),
            format!("{}}}", python("-30")),
            python("1e400"),
            python("- 30"),
            python("-030"),
            python("30."),
        ];
        for payload in &declined {
            assert!(
                schema_order_audio(payload.as_bytes(), &roster).is_none(),
                "{payload}"
            );
            assert!(audio(payload.as_bytes(), &roster).is_none(), "{payload}");
            assert_agrees(SchemaKind::AudioFeatures, payload.as_bytes(), &roster);
        }
        assert!(matches!(
            decode(
                SchemaKind::AudioFeatures,
                python("1e400").as_bytes(),
                &roster
            ),
            Err(DecodeError::NonFinite(_))
        ));
        // Not in schema order: the general reader's, to the same values.
        let shuffled = r#"{"energy": -30, "participant": "p0", "pitch": null, "speaking": true}"#;
        assert!(schema_order_audio(shuffled.as_bytes(), &roster).is_none());
        assert!(audio(shuffled.as_bytes(), &roster).is_some());
        assert_agrees(SchemaKind::AudioFeatures, shuffled.as_bytes(), &roster);
        // Numbers far from the simulator's, in the grammar: read, to serde_json's bits.
        for energy in [
            "-0",
            "1E+2",
            "2.5e-3",
            "123456789012345678901234567890",
            "-1e-400",
        ] {
            let payload = python(energy);
            assert!(
                schema_order_audio(payload.as_bytes(), &roster).is_some(),
                "{energy}"
            );
            assert_agrees(SchemaKind::AudioFeatures, payload.as_bytes(), &roster);
        }
        // Cut anywhere before the closing brace.
        let whole = python("-30");
        for end in 0..whole.len() {
            let cut = &whole.as_bytes()[..end];
            assert!(audio(cut, &roster).is_none(), "{}", &whole[..end]);
            assert_agrees(SchemaKind::AudioFeatures, cut, &roster);
        }
        let head = r#"{"participant": "p0", "position": {"x": 0, "y": 0, "z": 1}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}"#;
        let heads = format!(r#"{{"heads": [{head}, {head}]}}"#);
        for end in 0..heads.len() {
            let cut = &heads.as_bytes()[..end];
            assert!(head_poses(cut, &roster).is_none(), "{}", &heads[..end]);
            assert_agrees(SchemaKind::HeadPoses, cut, &roster);
        }
        for payload in [
            format!(r#"{{"heads": [{head}, ]}}"#),
            format!(
                r#"{{"heads": [{}]}}"#,
                head.replace(r#""y": 0, "z": 1"#, r#""z": 1, "y": 0"#)
            ),
            format!(
                r#"{{"heads": [{}]}}"#,
                head.replace(r#""w": 1"#, r#""w": 1, "w": 1"#)
            ),
        ] {
            assert!(
                schema_order_head_poses(payload.as_bytes(), &roster).is_none(),
                "{payload}"
            );
            assert_agrees(SchemaKind::HeadPoses, payload.as_bytes(), &roster);
        }
    }

    /// A channel's layout is the one its latest payload was read in; either reader first, a
    /// payload gets the same reading.
    #[test]
    fn a_channel_remembers_its_layout() {
        let roster = session(&["p0"]);
        let python = br#"{"participant": "p0", "energy": -30, "pitch": null, "speaking": true}"#;
        let compact = br#"{"participant":"p0","energy":-30,"pitch":null,"speaking":true}"#;
        let shuffled = br#"{"speaking": true, "participant": "p0", "energy": -30, "pitch": null}"#;
        let mut layout = Layout::default();
        assert!(super::audio(compact, &roster, &mut layout).is_some());
        assert!(!layout.spaced);
        assert!(super::audio(python, &roster, &mut layout).is_some());
        assert!(layout.spaced);
        // The schema-order reader takes the compact layout too: no reason to switch back.
        assert!(super::audio(compact, &roster, &mut layout).is_some());
        assert!(layout.spaced);
        // Only the general reader takes this one; it tells nothing of the next.
        assert!(super::audio(shuffled, &roster, &mut layout).is_some());
        assert!(layout.spaced);
        assert!(super::audio(b"{}", &roster, &mut layout).is_none());
        assert!(layout.spaced);
    }

    #[test]
    fn escapes_and_what_the_schema_forbids_are_left_to_serde() {
        let roster = session(&["p0", "p1"]);
        let audio_variants = [
            r#"{"participant":"p\u0031","energy":-30,"pitch":null,"speaking":false}"#,
            r#"{"p\u0061rticipant":"p1","energy":-30,"pitch":null,"speaking":false}"#,
            r#"{"participant":"p\"0","energy":-30,"pitch":null,"speaking":false}"#,
            r#"{"participant":"p\/0","energy":-30,"pitch":null,"speaking":false}"#,
            "{\"participant\":\"p\t0\",\"energy\":-30,\"pitch\":null,\"speaking\":false}",
            "{\"participant\":\"p\u{0}\",\"energy\":-30,\"pitch\":null,\"speaking\":false}",
            r#"{"participant":"p0","energy":-30,"pitch":null,"speaking":false,"x":1}"#,
            r#"{"participant":"p0","energy":-30,"pitch":null}"#,
            r#"{"participant":"p0","energy":-30,"speaking":false,"pitch":null,"energy":-30}"#,
            r#"{"participant":"p0","energy":-30,"pitch":null,"speaking":0}"#,
            r#"{"participant":"p0","energy":"-30","pitch":null,"speaking":false}"#,
            r#"{"participant":p0,"energy":-30,"pitch":null,"speaking":false}"#,
            r#"{"participant":"p0","energy":-30,"pitch":null,"speaking":false}}"#,
            r#"{"participant":"p0","energy":-30,"pitch":null,"speaking":false,}"#,
            r#"{"participant":"p0","energy":-30 "pitch":null,"speaking":false}"#,
            r#"{"participant":"p0","energy":-30,"pitch":null,"speaking":false"#,
            r#"["p0",-30,null,false]"#,
            "{}",
            "",
            "\u{feff}{\"participant\":\"p0\",\"energy\":-30,\"pitch\":null,\"speaking\":false}",
            "{\"participant\":\"p0\",\"energy\":-30,\"pitch\":null,\"speaking\":false}\u{b}",
        ];
        for payload in audio_variants {
            assert!(audio(payload.as_bytes(), &roster).is_none(), "{payload}");
            assert_agrees(SchemaKind::AudioFeatures, payload.as_bytes(), &roster);
        }
        let invalid_utf8 =
            b"{\"participant\":\"p\xff\",\"energy\":-30,\"pitch\":null,\"speaking\":false}";
        assert!(audio(invalid_utf8, &roster).is_none());
        assert_agrees(SchemaKind::AudioFeatures, invalid_utf8, &roster);
        let head = r#"{"participant":"p0","position":{"x":0,"y":0,"z":1},"orientation":{"x":0,"y":0,"z":0,"w":1}}"#;
        let head_variants = [
            format!(r#"{{"heads":[{head},]}}"#),
            format!(r#"{{"heads":[,{head}]}}"#),
            format!(r#"{{"heads":[{head}],"extra":1}}"#),
            format!(r#"{{"heads":[{head}],"heads":[{head}]}}"#),
            format!(
                r#"{{"heads":[{}]}}"#,
                head.replace(r#""x":0,"y""#, r#""x":0,"x""#)
            ),
            format!(
                r#"{{"heads":[{}]}}"#,
                head.replace(r#""x":0,"y""#, r#""xy":0,"y""#)
            ),
            format!(r#"{{"heads":[{}]}}"#, head.replace(r#","w":1"#, "")),
            format!(
                r#"{{"heads":[{}]}}"#,
                head.replace(r#""z":1}"#, r#""z":1,"w":1}"#)
            ),
            format!(
                r#"{{"heads":[{}]}}"#,
                head.replace(r#""p0""#, r#""p\u0030""#)
            ),
            format!(r#"{{"heads":{head}}}"#),
            r#"{"heads":[]"#.to_string(),
            r#"{"heads":null}"#.to_string(),
            r#"{}"#.to_string(),
        ];
        for payload in &head_variants {
            assert!(
                head_poses(payload.as_bytes(), &roster).is_none(),
                "{payload}"
            );
            assert_agrees(SchemaKind::HeadPoses, payload.as_bytes(), &roster);
        }
    }

    #[test]
    fn roster_entries_are_matched_whole_and_only_as_json_can_hold_them() {
        // "p1" is a prefix of "p10": each payload names the one it spells out.
        let roster = session(&["p1", "p10"]);
        for (id, node) in [("p1", 0), ("p10", 1)] {
            let payload =
                format!(r#"{{"participant":"{id}","energy":-30,"pitch":null,"speaking":false}}"#);
            let read = audio(payload.as_bytes(), &roster).expect("read");
            assert_eq!((read.participant.as_ref(), read.node), (id, Some(node)));
        }
        let stranger = r#"{"participant":"p","energy":-30,"pitch":null,"speaking":false}"#;
        let read = audio(stranger.as_bytes(), &roster).expect("read");
        assert_eq!((read.participant.as_ref(), read.node), ("p", None));
        // Entries with a control character, a backslash or a quote (which a roster may hold and
        // JSON only escaped): written raw, the payload is not JSON, and serde says so.
        let roster = session(&["p\u{1}", "p\\0", "p\"0"]);
        for id in &roster.participants {
            let payload =
                format!(r#"{{"participant":"{id}","energy":-30,"pitch":null,"speaking":false}}"#);
            assert!(audio(payload.as_bytes(), &roster).is_none(), "{payload:?}");
            assert_agrees(SchemaKind::AudioFeatures, payload.as_bytes(), &roster);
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
            "- 1",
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
            "1 2",
        ] {
            let payload = audio_with_energy(number);
            assert!(audio(payload.as_bytes(), &roster).is_none(), "{number}");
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
            ("-0e5", -0.0),
            ("12", 12.0),
            ("2.5e+3", 2500.0),
            ("1E-5", 1e-5),
            ("1e-05", 1e-5),
            ("1e-400", 0.0),
            ("-1e-400", -0.0),
            ("1e0000000000000000000001", 10.0),
            ("18446744073709551616", 18446744073709551616.0),
            ("-9223372036854775809", -9223372036854775809.0),
            ("9007199254740993", 9007199254740992.0),
            ("0.1000000000000000055511151231257827", 0.1),
        ];
        for (number, expected) in cases {
            let payload = audio_with_energy(number);
            let parsed = audio(payload.as_bytes(), &roster).expect(number);
            assert_eq!(parsed.energy.to_bits(), f64::to_bits(expected), "{number}");
            assert_agrees(SchemaKind::AudioFeatures, payload.as_bytes(), &roster);
        }
    }

    /// Checks stay with the shared code: a payload the schema forbids is diagnosed exactly as
    /// serde_json's reading of it would be.
    #[test]
    fn payloads_that_break_the_schema_get_the_same_errors() {
        let roster = session(&["p0", "p1"]);
        let audio_cases = [
            r#"{"participant":"p0","energy":-30,"pitch":0,"speaking":true}"#,
            r#"{"participant": "p9", "energy": -30, "pitch": null, "speaking": true}"#,
        ];
        for payload in audio_cases {
            assert!(audio(payload.as_bytes(), &roster).is_some());
            assert_agrees(SchemaKind::AudioFeatures, payload.as_bytes(), &roster);
        }
        let head = |id: &str, w: &str| {
            format!(
                r#"{{"participant": "{id}", "position": {{"x": 0, "y": 0, "z": 1}}, "orientation": {{"x": 0, "y": 0, "z": 0, "w": {w}}}}}"#
            )
        };
        let head_cases = [
            format!(r#"{{"heads":[{},{}]}}"#, head("p1", "1"), head("p1", "1")),
            format!(r#"{{"heads":[{}]}}"#, head("p0", "1.5")),
            format!(r#"{{"heads":[{}]}}"#, head("p0", "0")),
            format!(r#"{{"heads":[{}]}}"#, head("stranger", "0")),
        ];
        for payload in &head_cases {
            assert!(head_poses(payload.as_bytes(), &roster).is_some());
            assert!(decode(SchemaKind::HeadPoses, payload.as_bytes(), &roster).is_err());
            assert_agrees(SchemaKind::HeadPoses, payload.as_bytes(), &roster);
        }
    }

    /// A JSON value as the generators build it: a token written as it is, or an object or
    /// array of values.
    #[derive(Debug, Clone)]
    enum Json {
        Token(String),
        Object(Vec<(String, Json)>),
        Array(Vec<Json>),
    }

    fn token(text: impl Into<String>) -> Json {
        Json::Token(text.into())
    }

    fn quoted(text: &str) -> Json {
        Json::Token(format!("\"{text}\""))
    }

    fn object(members: Vec<(&str, Json)>) -> Json {
        Json::Object(
            members
                .into_iter()
                .map(|(key, value)| (key.to_string(), value))
                .collect(),
        )
    }

    /// How a payload is written: serde_json's (and the simulator's) compact form in schema order
    /// (no seed, not Python's); Python's `json.dumps` default, `", "` and `": "` in schema order
    /// (`python`); or, from a seed, whitespace picked before and after every token, and the
    /// members of every object in an order picked too when `shuffle` is set.
    #[derive(Debug, Clone)]
    struct Render {
        seed: Option<u64>,
        shuffle: bool,
        python: bool,
    }

    impl Render {
        /// Compact without a seed; with one, any whitespace and any member order.
        fn from(seed: Option<u64>) -> Render {
            Render {
                seed,
                shuffle: true,
                python: false,
            }
        }

        fn in_schema_order(&self) -> bool {
            self.seed.is_none() || !self.shuffle
        }

        /// splitmix64: a seed from proptest, expanded into as many choices as a payload needs.
        fn next(&mut self) -> Option<u64> {
            let state = self.seed.as_mut()?;
            *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut mixed = *state;
            mixed = (mixed ^ (mixed >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            mixed = (mixed ^ (mixed >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            Some(mixed ^ (mixed >> 31))
        }

        /// The whitespace at one place between tokens; `python` is what `json.dumps` puts there.
        fn gap(&mut self, python: &'static str) -> &'static str {
            if self.python {
                return python;
            }
            const CHOICES: [&str; 10] = ["", "", "", "", " ", " ", "\n", "\t", "\r\n", " \n\t\r "];
            self.next()
                .map_or("", |choice| CHOICES[choice as usize % CHOICES.len()])
        }

        fn render(&mut self, value: &Json) -> String {
            self.render_after(value, "")
        }

        /// `value`, after `python_lead` in Python's layout.
        fn render_after(&mut self, value: &Json, python_lead: &'static str) -> String {
            let separator = |index: usize| if index > 0 { " " } else { "" };
            let mut text = self.gap(python_lead).to_string();
            match value {
                Json::Token(token) => text.push_str(token),
                Json::Object(members) => {
                    let mut members: Vec<&(String, Json)> = members.iter().collect();
                    if self.shuffle {
                        for index in (1..members.len()).rev() {
                            if let Some(choice) = self.next() {
                                members.swap(index, choice as usize % (index + 1));
                            }
                        }
                    }
                    let members: Vec<String> = (members.into_iter().enumerate())
                        .map(|(index, (key, value))| {
                            let before = self.gap(separator(index));
                            let after = self.gap("");
                            let value = self.render_after(value, " ");
                            format!("{before}\"{key}\"{after}:{value}")
                        })
                        .collect();
                    text.push('{');
                    text.push_str(&members.join(","));
                    text.push_str(self.gap(""));
                    text.push('}');
                }
                Json::Array(elements) => {
                    let elements: Vec<String> = (elements.iter().enumerate())
                        .map(|(index, element)| self.render_after(element, separator(index)))
                        .collect();
                    text.push('[');
                    text.push_str(&elements.join(","));
                    text.push_str(self.gap(""));
                    text.push(']');
                }
            }
            text.push_str(self.gap(""));
            text
        }
    }

    /// Every way of writing a payload, in equal shares: compact, Python's, any whitespace in
    /// schema order, any whitespace in any order.
    fn render_style() -> impl Strategy<Value = Render> {
        prop_oneof![
            Just(Render::from(None)),
            Just(Render {
                seed: None,
                shuffle: false,
                python: true
            }),
            any::<u64>().prop_map(|seed| Render {
                seed: Some(seed),
                shuffle: false,
                python: false
            }),
            any::<u64>().prop_map(|seed| Render::from(Some(seed))),
        ]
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

    /// A number as some writer prints it: Rust plainly (`{}`) or in scientific notation, that
    /// notation with `E`, an explicit `+` and zero-padded exponents (Python prints `1e-05`),
    /// integers of any size, negative zeros, and decimals too long for the exact path.
    fn number_text() -> impl Strategy<Value = String> {
        let scientific = (any_finite(), any::<bool>(), any::<bool>(), 0usize..4).prop_map(
            |(value, capital, plus, padding)| {
                let text = format!("{value:e}");
                let (mantissa, exponent) = text.split_once('e').expect("{:e} has an e");
                let (sign, digits) = match exponent.strip_prefix('-') {
                    Some(digits) => ("-", digits),
                    None => (if plus { "+" } else { "" }, exponent),
                };
                let e = if capital { 'E' } else { 'e' };
                format!("{mantissa}{e}{sign}{digits:0>padding$}")
            },
        );
        prop_oneof![
            4 => any_finite().prop_map(|value| format!("{value}")),
            2 => scientific,
            1 => any::<i64>().prop_map(|value| value.to_string()),
            1 => "-?[1-9][0-9]{15,25}",
            1 => "-?[0-9]\\.[0-9]{15,30}",
            1 => prop::sample::select(vec!["-0", "-0.0", "-0e0", "0.0e-7", "-0.000"])
                .prop_map(String::from),
        ]
    }

    fn participant_id() -> impl Strategy<Value = String> {
        "[a-zA-Z0-9_ .:\u{e9}\u{4e2d}-]{1,8}"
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

    fn audio_payload() -> impl Strategy<Value = (Vec<String>, Json)> {
        (
            roster_and_id(),
            number_text(),
            prop::option::of(number_text()),
            any::<bool>(),
        )
            .prop_map(|((roster, id), energy, pitch, speaking)| {
                let payload = object(vec![
                    ("participant", quoted(&id)),
                    ("energy", token(energy)),
                    ("pitch", token(pitch.unwrap_or_else(|| "null".into()))),
                    ("speaking", token(speaking.to_string())),
                ]);
                (roster, payload)
            })
    }

    fn head_poses_payload() -> impl Strategy<Value = (Vec<String>, Json)> {
        let component =
            || prop_oneof![3 => (-1.0..=1.0f64).prop_map(|c| format!("{c}")), 1 => number_text()];
        let head = (
            participant_id(),
            prop::collection::vec(number_text(), 3),
            prop::collection::vec(component(), 4),
        );
        (
            prop::collection::vec(participant_id(), 1..6),
            prop::collection::vec(head, 0..5),
            prop::collection::vec(any::<prop::sample::Index>(), 5),
        )
            .prop_map(|(roster, heads, picks)| {
                let heads = heads
                    .into_iter()
                    .zip(picks)
                    .map(|((stranger, position, orientation), pick)| {
                        // Mostly roster members, so that the duplicate check is reached too.
                        let id = if pick.index(4) == 0 {
                            stranger
                        } else {
                            pick.get(&roster).clone()
                        };
                        let axes = |names: &[&'static str], values: Vec<String>| {
                            object(
                                names
                                    .iter()
                                    .copied()
                                    .zip(values.into_iter().map(token))
                                    .collect(),
                            )
                        };
                        object(vec![
                            ("participant", quoted(&id)),
                            ("position", axes(&["x", "y", "z"], position)),
                            ("orientation", axes(&["x", "y", "z", "w"], orientation)),
                        ])
                    })
                    .collect();
                (roster, object(vec![("heads", Json::Array(heads))]))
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
            prop::sample::select(b"{}[]:,\"\\ \t\n\r.-+eE0123456789nultrfsaxyzwp".to_vec()),
            any::<u8>(),
        ])
    }

    /// One character inside a string (a key or an id), picked by `index`, written as the
    /// escape `\uXXXX` instead, which means the same to JSON. Generated strings have no
    /// quotes or backslashes of their own, so every quote opens or closes one.
    fn escaped(payload: &str, index: prop::sample::Index) -> String {
        let mut inside = false;
        let mut candidates = Vec::new();
        for (position, character) in payload.char_indices() {
            if character == '"' {
                inside = !inside;
            } else if inside {
                candidates.push((position, character));
            }
        }
        let (position, character) = *index.get(&candidates);
        let escape = format!("\\u{:04x}", u32::from(character));
        let end = position + character.len_utf8();
        format!("{}{escape}{}", &payload[..position], &payload[end..])
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        #[test]
        fn audio_in_any_layout_is_taken_and_agrees(
            (roster, payload) in audio_payload(),
            style in render_style(),
        ) {
            let roster = roster_session(&roster);
            let payload = style.clone().render(&payload);
            prop_assert!(audio(payload.as_bytes(), &roster).is_some(), "{}", payload);
            // Members in schema order, in whatever whitespace, are the schema-order reader's.
            if style.in_schema_order() {
                prop_assert!(
                    schema_order_audio(payload.as_bytes(), &roster).is_some(),
                    "{}",
                    payload
                );
            }
            assert_agrees(SchemaKind::AudioFeatures, payload.as_bytes(), &roster);
        }

        #[test]
        fn head_poses_in_any_layout_are_taken_and_agree(
            (roster, payload) in head_poses_payload(),
            style in render_style(),
        ) {
            let roster = roster_session(&roster);
            let payload = style.clone().render(&payload);
            prop_assert!(head_poses(payload.as_bytes(), &roster).is_some(), "{}", payload);
            if style.in_schema_order() {
                prop_assert!(
                    schema_order_head_poses(payload.as_bytes(), &roster).is_some(),
                    "{}",
                    payload
                );
            }
            assert_agrees(SchemaKind::HeadPoses, payload.as_bytes(), &roster);
        }

        #[test]
        fn escaped_strings_are_left_to_serde(
            (roster, audio_payload) in audio_payload(),
            (_, heads_payload) in head_poses_payload(),
            style in render_style(),
            index in any::<prop::sample::Index>(),
        ) {
            let roster = roster_session(&roster);
            let payload = escaped(&style.clone().render(&audio_payload), index);
            prop_assert!(audio(payload.as_bytes(), &roster).is_none(), "{}", payload);
            assert_agrees(SchemaKind::AudioFeatures, payload.as_bytes(), &roster);
            let payload = escaped(&style.clone().render(&heads_payload), index);
            prop_assert!(head_poses(payload.as_bytes(), &roster).is_none(), "{}", payload);
            assert_agrees(SchemaKind::HeadPoses, payload.as_bytes(), &roster);
        }

        #[test]
        fn mutated_audio_is_declined_or_agrees(
            (roster, payload) in audio_payload(),
            style in render_style(),
            index in any::<prop::sample::Index>(),
            insert in inserted_byte(),
        ) {
            let bytes = mutated(&style.clone().render(&payload), index, insert);
            assert_agrees(SchemaKind::AudioFeatures, &bytes, &roster_session(&roster));
        }

        #[test]
        fn mutated_head_poses_are_declined_or_agree(
            (roster, payload) in head_poses_payload(),
            style in render_style(),
            index in any::<prop::sample::Index>(),
            insert in inserted_byte(),
        ) {
            let bytes = mutated(&style.clone().render(&payload), index, insert);
            assert_agrees(SchemaKind::HeadPoses, &bytes, &roster_session(&roster));
        }

        /// A payload cut anywhere before its closing brace is declined, in any layout.
        #[test]
        fn truncated_payloads_are_declined_and_agree(
            (roster, audio_payload) in audio_payload(),
            (_, heads_payload) in head_poses_payload(),
            style in render_style(),
            cut in any::<prop::sample::Index>(),
        ) {
            let roster = roster_session(&roster);
            for (kind, payload) in [
                (SchemaKind::AudioFeatures, style.clone().render(&audio_payload)),
                (SchemaKind::HeadPoses, style.clone().render(&heads_payload)),
            ] {
                let closing = payload.rfind('}').expect("an object");
                let bytes = &payload.as_bytes()[..cut.index(closing + 1)];
                let taken = match kind {
                    SchemaKind::AudioFeatures => audio(bytes, &roster).is_some(),
                    _ => head_poses(bytes, &roster).is_some(),
                };
                prop_assert!(!taken, "{}", String::from_utf8_lossy(bytes));
                assert_agrees(kind, bytes, &roster);
            }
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
