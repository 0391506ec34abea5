//! ROS payloads read by their [`Definitions`]: ROS 2's CDR (`cdr`) and ROS 1's serialization
//! (`ros1`), into a [`Value`] tree the topic map picks fields from.
//!
//! CDR (OMG XCDR version 1, what rosbag2 records): a 4-byte encapsulation header whose second
//! byte says the byte order (0 big-endian, 1 little-endian), then the fields in order, each
//! primitive aligned to its own size (8 at most) counted from the end of that header; a string is
//! a `u32` length that includes the terminating NUL, then the bytes; a sequence is a `u32` count,
//! then the elements. ROS 1: the same order, little-endian, nothing aligned, strings without NUL.
//!
//! Every length is checked against the bytes that remain before anything is allocated, so a
//! corrupt count costs its message, never the process's memory.

use super::ros_definitions::{Definitions, Field, FieldType, Multiplicity, Primitive};

/// How the payload's bytes are laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wire {
    Cdr,
    Ros1,
    /// A rig's own JSON ([`super::json_schema`]).
    Json,
}

/// One decoded field.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// A JSON property left out or null (the ROS wire formats have no null).
    Null,
    Bool(bool),
    Int(i64),
    UInt(u64),
    Float(f64),
    String(String),
    /// A `uint8`/`int8`/`byte`/`char` array or sequence, kept as bytes.
    Bytes(Vec<u8>),
    List(Vec<Value>),
    /// A message's fields, in definition order.
    Message(Vec<Value>),
}

impl Value {
    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Value::Int(value) => Some(value as f64),
            Value::UInt(value) => Some(value as f64),
            Value::Float(value) => Some(value),
            _ => None,
        }
    }
}

/// Which fields of each type a decode reads into the [`Value`] tree, by type index and field
/// index; the others are stepped over ([`Value::Null`] in their place), their lengths checked
/// but nothing of them allocated: a map reads a handful of a message's fields.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Needed {
    fields: Vec<Vec<bool>>,
    /// The fewest bytes a value of each type takes ([`least_sizes`]).
    least: Vec<usize>,
}

impl Needed {
    /// Every field of every type.
    pub fn all(definitions: &Definitions) -> Needed {
        let fields = (definitions.types.iter())
            .map(|message| vec![true; message.fields.len()])
            .collect();
        let least = least_sizes(definitions);
        Needed { fields, least }
    }

    /// No field yet: [`Needed::mark`] adds them.
    pub fn none(definitions: &Definitions) -> Needed {
        let fields = (definitions.types.iter())
            .map(|message| vec![false; message.fields.len()])
            .collect();
        let least = least_sizes(definitions);
        Needed { fields, least }
    }

    /// Marks field `field` of type `type_index`.
    pub fn mark(&mut self, type_index: usize, field: usize) {
        if let Some(needed) = self
            .fields
            .get_mut(type_index)
            .and_then(|f| f.get_mut(field))
        {
            *needed = true;
        }
    }

    fn has(&self, type_index: usize, field: usize) -> bool {
        self.fields[type_index][field]
    }
}

/// Decodes one payload of the root type of `definitions`, every field.
pub fn decode(definitions: &Definitions, wire: Wire, payload: &[u8]) -> Result<Value, String> {
    decode_needed(definitions, wire, payload, &Needed::all(definitions))
}

/// Decodes one payload of the root type of `definitions`, reading only the `needed` fields.
pub fn decode_needed(
    definitions: &Definitions,
    wire: Wire,
    payload: &[u8],
    needed: &Needed,
) -> Result<Value, String> {
    let mut value = Value::Null;
    decode_needed_into(definitions, wire, payload, needed, &mut value)?;
    Ok(value)
}

/// [`decode_needed`] into `tree`, reusing the allocations it has: a channel keeps the tree of
/// its previous message, and the next one has the same shape. After an error the tree holds
/// part of the message and must not be read.
pub fn decode_needed_into(
    definitions: &Definitions,
    wire: Wire,
    payload: &[u8],
    needed: &Needed,
    tree: &mut Value,
) -> Result<(), String> {
    if wire == Wire::Json {
        *tree = super::json_schema::decode(definitions, payload)?;
        return Ok(());
    }
    // Trailing bytes are allowed: CDR pads messages to 4 bytes, and writers may append.
    Reader::new(wire, payload, &needed.least)?.message_into(definitions, 0, needed, tree)
}

/// A decode compiled for the leaves one channel's rules read, when each is a single primitive
/// reached through single fields (`.data`, `.header.stamp.sec`, `.pose.position.x`), or one such
/// leaf of each element of one list of messages (each transform's `.child_frame_id` in
/// `tf2_msgs/TFMessage`'s `.transforms`): each leaf is read straight into its slot and every
/// other field stepped over, so a message costs no tree and no allocation. Other paths through
/// lists are read by [`decode_needed`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Plan {
    steps: Vec<PlanStep>,
    slots: usize,
    list: Option<ListPlan>,
    /// The fewest bytes a value of each type takes ([`least_sizes`]).
    least: Vec<usize>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
struct PlanStep {
    /// The field, as `(type index, field index)` in the definitions.
    field: (usize, usize),
    /// The slot a leaf is read into, and the leaf's primitive; `None` steps over the field.
    leaf: Option<(usize, Primitive)>,
    /// The field's path in the message (`header: stamp: sec`), for errors.
    path: String,
}

/// How a [`Plan`] reads the elements of its list. It is kept apart from the plan's steps so
/// that a plan without one steps through its fields as it would if lists were never planned.
#[derive(Debug, Clone, PartialEq, Eq)]
struct ListPlan {
    /// The list is read after the plan's first `at` steps.
    at: usize,
    /// The list's field, as `(type index, field index)`, and its path, for errors.
    field: (usize, usize),
    path: String,
    /// The steps of one element, and the slots each element's leaves take.
    steps: Vec<PlanStep>,
    slots: usize,
}

/// The leaves of each element of one list, for [`Plan::compile`]: the list's field indices from
/// the root type, and each leaf's from the list's element type.
#[derive(Debug, Clone, Copy)]
pub struct ListLeaves<'a> {
    pub list: &'a [usize],
    pub leaves: &'a [Vec<usize>],
}

/// What a [`Plan`] read from one payload: each leaf at its slot, and each element's leaves at
/// theirs. A channel keeps it from message to message, so its strings keep their allocations.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Slots {
    leaves: Vec<Value>,
    /// The elements' leaves, `per_element` slots each; those past `count` elements are an
    /// earlier message's, kept for their allocations.
    elements: Vec<Value>,
    per_element: usize,
    count: usize,
}

impl Slots {
    /// The leaves of single fields, each at its slot.
    pub fn leaves(&self) -> &[Value] {
        &self.leaves
    }

    /// The elements of the list, each as its leaves at their slots.
    pub fn elements(&self) -> impl ExactSizeIterator<Item = &[Value]> {
        let per_element = self.per_element;
        (0..self.count).map(move |element| &self.elements[element * per_element..][..per_element])
    }
}

impl Plan {
    /// The plan that reads each of `leaves` (field indices from the root type, each leaf once)
    /// into the slot of its position, and each of `list`'s leaves likewise in each element;
    /// `None` when a leaf is not a single primitive reached through single fields, or the list
    /// not a list of messages reached through single fields.
    pub fn compile(
        definitions: &Definitions,
        leaves: &[Vec<usize>],
        list: Option<ListLeaves>,
    ) -> Option<Plan> {
        let mut chosen: Vec<(&[usize], Target)> = (leaves.iter().enumerate())
            .map(|(slot, leaf)| (leaf.as_slice(), Target::Slot(slot)))
            .collect();
        let mut elements = None;
        if let Some(list) = list {
            chosen.push((list.list, Target::Elements));
            let (type_index, prefix) = list_element(definitions, list.list)?;
            let element_leaves: Vec<(&[usize], Target)> = (list.leaves.iter().enumerate())
                .map(|(slot, leaf)| (leaf.as_slice(), Target::Slot(slot)))
                .collect();
            let mut steps = Vec::new();
            compile_type(
                definitions,
                type_index,
                &element_leaves,
                &prefix,
                &mut steps,
                &mut None,
                0,
            )?;
            elements = Some((steps, list.leaves.len()));
        }
        let mut steps = Vec::new();
        let mut list = None;
        compile_type(definitions, 0, &chosen, "", &mut steps, &mut list, 0)?;
        if let Some(list) = &mut list {
            (list.steps, list.slots) = elements?;
        }
        Some(Plan {
            steps,
            slots: leaves.len(),
            list,
            least: least_sizes(definitions),
        })
    }

    /// Reads one payload's leaves into `slots`, a string slot's text into the allocation it
    /// already has.
    pub fn decode(
        &self,
        definitions: &Definitions,
        wire: Wire,
        payload: &[u8],
        slots: &mut Slots,
    ) -> Result<(), String> {
        if slots.leaves.len() != self.slots {
            slots.leaves.resize(self.slots, Value::Null);
        }
        let mut reader = Reader::new(wire, payload, &self.least)?;
        let Some(list) = &self.list else {
            return reader.steps(definitions, &self.steps, &mut slots.leaves);
        };
        let (before, after) = self.steps.split_at(list.at);
        reader.steps(definitions, before, &mut slots.leaves)?;
        list.read(definitions, &mut reader, slots)?;
        reader.steps(definitions, after, &mut slots.leaves)
    }
}

impl ListPlan {
    fn read(
        &self,
        definitions: &Definitions,
        reader: &mut Reader,
        slots: &mut Slots,
    ) -> Result<(), String> {
        slots.per_element = self.slots;
        slots.count = 0;
        let field = &definitions.types[self.field.0].fields[self.field.1];
        let count = (reader.count(field)).map_err(|problem| format!("{}: {problem}", self.path))?;
        // Each leaf of an element takes at least a byte of it, and `count` elements fit in what
        // remains of the payload: the slots are no more than its bytes.
        let used = count * self.slots;
        if slots.elements.len() < used {
            slots.elements.resize(used, Value::Null);
        }
        for element in 0..count {
            let element_slots = &mut slots.elements[element * self.slots..][..self.slots];
            reader.steps(definitions, &self.steps, element_slots)?;
        }
        slots.count = count;
        Ok(())
    }
}

/// What a leaf given to [`compile_type`] is read into.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Target {
    Slot(usize),
    /// The leaf is the plan's list, whose elements [`ListPlan`] reads.
    Elements,
}

/// The element type of the list of messages `list` (field indices from the root type) reaches
/// through single fields, and the list's path as its elements' errors begin (`transforms: `).
fn list_element(definitions: &Definitions, list: &[usize]) -> Option<(usize, String)> {
    let (&last, through) = list.split_last()?;
    let mut type_index = 0;
    let mut prefix = String::new();
    for &field in through {
        let field = definitions.types[type_index].fields.get(field)?;
        match (field.field_type, field.multiplicity) {
            (FieldType::Message(next), Multiplicity::One) => type_index = next,
            _ => return None,
        }
        prefix.push_str(&format!("{}: ", field.name));
    }
    let field = definitions.types[type_index].fields.get(last)?;
    match (field.field_type, field.multiplicity) {
        (FieldType::Message(element), Multiplicity::Fixed(_) | Multiplicity::Sequence { .. }) => {
            Some((element, format!("{prefix}{}: ", field.name)))
        }
        _ => None,
    }
}

/// A number or a bool as read, before it is put in a [`Value`].
#[derive(Debug, Clone, Copy)]
enum Scalar {
    Bool(bool),
    Int(i64),
    UInt(u64),
    Float(f64),
}

/// Writes a number or a bool into a slot. A slot holds the same kind of value from message to
/// message, so only the number is written: moving whole values through the stack and dropping
/// the old one cost more than the read itself.
#[inline(always)]
fn put(slot: &mut Value, scalar: Scalar) {
    match (slot, scalar) {
        (Value::Bool(kept), Scalar::Bool(value)) => *kept = value,
        (Value::Int(kept), Scalar::Int(value)) => *kept = value,
        (Value::UInt(kept), Scalar::UInt(value)) => *kept = value,
        (Value::Float(kept), Scalar::Float(value)) => *kept = value,
        (slot, scalar) => {
            *slot = match scalar {
                Scalar::Bool(value) => Value::Bool(value),
                Scalar::Int(value) => Value::Int(value),
                Scalar::UInt(value) => Value::UInt(value),
                Scalar::Float(value) => Value::Float(value),
            }
        }
    }
}

/// The steps of type `type_index`, whose fields `leaves` go through (each leaf's remaining
/// field indices, and what it is read into); the plan's list, where a leaf is, into `list`,
/// without its elements' steps.
fn compile_type(
    definitions: &Definitions,
    type_index: usize,
    leaves: &[(&[usize], Target)],
    prefix: &str,
    steps: &mut Vec<PlanStep>,
    list: &mut Option<ListPlan>,
    depth: usize,
) -> Option<()> {
    // Resolution refuses cycles; the guard keeps the recursion bounded regardless.
    if depth > 64 {
        return None;
    }
    for (field_index, field) in definitions.types[type_index].fields.iter().enumerate() {
        let path = format!("{prefix}{}", field.name);
        let through: Vec<(&[usize], Target)> = (leaves.iter())
            .filter(|(leaf, _)| leaf.first() == Some(&field_index))
            .map(|&(leaf, target)| (&leaf[1..], target))
            .collect();
        let single = field.multiplicity == Multiplicity::One;
        match (through.as_slice(), field.field_type) {
            ([], _) => steps.push(PlanStep {
                field: (type_index, field_index),
                leaf: None,
                path,
            }),
            (&[([], Target::Slot(slot))], FieldType::Primitive(primitive)) if single => {
                steps.push(PlanStep {
                    field: (type_index, field_index),
                    leaf: Some((slot, primitive)),
                    path,
                });
            }
            (&[([], Target::Elements)], FieldType::Message(_)) if !single => {
                *list = Some(ListPlan {
                    at: steps.len(),
                    field: (type_index, field_index),
                    path,
                    steps: Vec::new(),
                    slots: 0,
                });
            }
            (_, FieldType::Message(inner)) if single => {
                if through.iter().any(|(rest, _)| rest.is_empty()) {
                    return None;
                }
                compile_type(
                    definitions,
                    inner,
                    &through,
                    &format!("{path}: "),
                    steps,
                    list,
                    depth + 1,
                )?;
            }
            _ => return None,
        }
    }
    Some(())
}

/// A number as the wire lays it out: `SIZE` bytes (1, 2, 4 or 8), in the payload's byte order.
trait Number {
    const SIZE: usize;

    /// The number `bytes` (`SIZE` of them) hold. Read as an integer of the width and swapped
    /// or not: reversing the bytes as an array compiled to a byte-by-byte shuffle (some 40
    /// instructions per float64).
    fn from_wire(bytes: &[u8], little_endian: bool) -> Self;
}

macro_rules! numbers {
    ($($number:ty),*) => {$(
        impl Number for $number {
            const SIZE: usize = std::mem::size_of::<$number>();

            #[inline(always)]
            fn from_wire(bytes: &[u8], little_endian: bool) -> $number {
                let bytes = bytes.try_into().expect("SIZE bytes");
                match little_endian {
                    true => <$number>::from_le_bytes(bytes),
                    false => <$number>::from_be_bytes(bytes),
                }
            }
        }
    )*};
}

numbers!(u8, i8, u16, i16, u32, i32, u64, i64, f32, f64);

struct Reader<'a> {
    data: &'a [u8],
    position: usize,
    /// Where alignment is counted from: the end of the CDR encapsulation header.
    origin: usize,
    little_endian: bool,
    aligned: bool,
    /// The fewest bytes a value of each type takes, to check a count against what remains.
    least: &'a [usize],
}

impl<'a> Reader<'a> {
    /// A reader past the payload's encapsulation header (CDR), or at its start (ROS 1).
    fn new(wire: Wire, payload: &'a [u8], least: &'a [usize]) -> Result<Reader<'a>, String> {
        match wire {
            Wire::Cdr => {
                let Some(header) = payload.get(..4) else {
                    return Err(format!(
                        "{} bytes, shorter than the 4-byte CDR encapsulation header",
                        payload.len()
                    ));
                };
                let little_endian = match (header[0], header[1]) {
                    (0, 0) => false,
                    (0, 1) => true,
                    _ => {
                        return Err(format!(
                            "CDR encapsulation {:#04x}{:02x} is not plain CDR (big- or \
                             little-endian); parameter lists and XCDR2 are not decoded",
                            header[0], header[1]
                        ))
                    }
                };
                Ok(Reader {
                    data: payload,
                    position: 4,
                    origin: 4,
                    little_endian,
                    aligned: true,
                    least,
                })
            }
            Wire::Ros1 => Ok(Reader {
                data: payload,
                position: 0,
                origin: 0,
                little_endian: true,
                aligned: false,
                least,
            }),
            Wire::Json => Err("a JSON payload has no binary reader".into()),
        }
    }

    fn remaining(&self) -> usize {
        self.data.len() - self.position
    }

    /// Steps over the padding before a value of `size` bytes (1, 2, 4 or 8).
    #[inline]
    fn align(&mut self, size: usize) -> Result<(), String> {
        if self.aligned && size > 1 {
            let padding = (self.position - self.origin).wrapping_neg() & (size - 1);
            self.take(padding)?;
        }
        Ok(())
    }

    #[inline]
    fn take(&mut self, count: usize) -> Result<&'a [u8], String> {
        if count > self.remaining() {
            return Err(self.short(count));
        }
        let bytes = &self.data[self.position..self.position + count];
        self.position += count;
        Ok(bytes)
    }

    /// Kept out of the readers' line so the common case stays small.
    #[cold]
    fn short(&self, count: usize) -> String {
        format!(
            "the payload ends at byte {} where {count} more bytes are needed at byte {}",
            self.data.len(),
            self.position
        )
    }

    /// The next number, aligned to its size. The decoder's innermost step: one bounds check,
    /// and the error built out of line.
    #[inline(always)]
    fn number<N: Number>(&mut self) -> Result<N, String> {
        let padding = match self.aligned {
            true => (self.position - self.origin).wrapping_neg() & (N::SIZE - 1),
            false => 0,
        };
        let start = self.position + padding;
        let Some(bytes) = self.data.get(start..start + N::SIZE) else {
            return Err(self.short_of(padding, N::SIZE));
        };
        self.position = start + N::SIZE;
        Ok(N::from_wire(bytes, self.little_endian))
    }

    /// The error of a value of `count` bytes after `padding` that the payload cannot hold:
    /// the padding's own shortfall when it runs past the end, else the value's.
    #[cold]
    #[inline(never)]
    fn short_of(&mut self, padding: usize, count: usize) -> String {
        if padding > self.remaining() {
            return self.short(padding);
        }
        self.position += padding;
        self.short(count)
    }

    #[inline]
    fn u32(&mut self) -> Result<u32, String> {
        self.number()
    }

    /// Steps of a [`Plan`]: each leaf into its place in `slots`, the other fields stepped
    /// over.
    #[inline(always)]
    fn steps(
        &mut self,
        definitions: &Definitions,
        steps: &[PlanStep],
        slots: &mut [Value],
    ) -> Result<(), String> {
        for step in steps {
            let field = || &definitions.types[step.field.0].fields[step.field.1];
            let read = match step.leaf {
                // One number or bool, stepped over in line: through `skip_field` it was a call
                // and a count of one (some 90 instructions, a million times on the ROS4HRI
                // triad, whose audio features carry fields no rule reads).
                None => match field() {
                    Field {
                        multiplicity: Multiplicity::One,
                        field_type: FieldType::Primitive(primitive),
                        ..
                    } if *primitive != Primitive::String => (self.align(primitive.size()))
                        .and_then(|()| self.take(primitive.size()).map(drop)),
                    field => self.skip_field(definitions, field),
                },
                Some((slot, Primitive::String)) => {
                    self.string_into(field().string_bound, &mut slots[slot])
                }
                Some((slot, primitive)) => {
                    (self.primitive(primitive)).map(|value| put(&mut slots[slot], value))
                }
            };
            read.map_err(|problem| format!("{}: {problem}", step.path))?;
        }
        Ok(())
    }

    /// Message `index` into `into`, in the allocations `into` already has (the tree of the
    /// channel's previous message, which has the same shape but for lists' lengths).
    fn message_into(
        &mut self,
        definitions: &Definitions,
        index: usize,
        needed: &Needed,
        into: &mut Value,
    ) -> Result<(), String> {
        let fields = &definitions.types[index].fields;
        if !matches!(into, Value::Message(_)) {
            *into = Value::Message(Vec::with_capacity(fields.len()));
        }
        let Value::Message(values) = into else {
            unreachable!("made a message above")
        };
        // A kept tree has its message's fields already; `resize` is a call even when it
        // changes nothing (some 50 instructions a message, 3 % of a tf-heavy replay).
        if values.len() != fields.len() {
            values.resize(fields.len(), Value::Null);
        }
        for ((position, field), slot) in fields.iter().enumerate().zip(values) {
            let read = match needed.has(index, position) {
                true => self.field_into(definitions, field, needed, slot),
                false => self.skip_field(definitions, field).map(|()| {
                    if !matches!(slot, Value::Null) {
                        *slot = Value::Null;
                    }
                }),
            };
            read.map_err(|problem| format!("{}: {problem}", field.name))?;
        }
        Ok(())
    }

    /// The elements a field holds on the wire, its sequence count read and checked.
    fn count(&mut self, field: &Field) -> Result<usize, String> {
        let count = match field.multiplicity {
            Multiplicity::One => return Ok(1),
            Multiplicity::Fixed(count) => count,
            Multiplicity::Sequence { bound } => {
                let count = self.u32()? as usize;
                if let Some(bound) = bound.filter(|&bound| count > bound) {
                    return Err(format!("{count} elements in a sequence of at most {bound}"));
                }
                count
            }
        };
        let least = match field.field_type {
            FieldType::Primitive(primitive) => primitive.size(),
            FieldType::Message(index) => self.least[index],
        }
        .max(1);
        if count > self.remaining() / least {
            return Err(format!(
                "{count} elements of at least {least} bytes, but {} bytes remain",
                self.remaining()
            ));
        }
        Ok(count)
    }

    /// Steps over a field the decode does not read.
    fn skip_field(&mut self, definitions: &Definitions, field: &Field) -> Result<(), String> {
        let count = self.count(field)?;
        match field.field_type {
            FieldType::Primitive(Primitive::String) => {
                for _ in 0..count {
                    let length = self.u32()? as usize;
                    self.take(length)?;
                }
            }
            // Elements of one primitive follow each other aligned once aligned.
            FieldType::Primitive(primitive) if count > 0 => {
                self.align(primitive.size())?;
                self.take(count * primitive.size())?;
            }
            FieldType::Primitive(_) => {}
            FieldType::Message(index) => {
                for _ in 0..count {
                    for field in &definitions.types[index].fields {
                        self.skip_field(definitions, field)
                            .map_err(|problem| format!("{}: {problem}", field.name))?;
                    }
                }
            }
        }
        Ok(())
    }

    fn field_into(
        &mut self,
        definitions: &Definitions,
        field: &Field,
        needed: &Needed,
        into: &mut Value,
    ) -> Result<(), String> {
        if field.multiplicity == Multiplicity::One {
            return self.one_into(definitions, field, needed, into);
        }
        let count = self.count(field)?;
        if let FieldType::Primitive(Primitive::UInt8 | Primitive::Int8) = field.field_type {
            let bytes = self.take(count)?;
            match into {
                Value::Bytes(kept) => {
                    kept.clear();
                    kept.extend_from_slice(bytes);
                }
                _ => *into = Value::Bytes(bytes.to_vec()),
            }
            return Ok(());
        }
        if !matches!(into, Value::List(_)) {
            *into = Value::List(Vec::with_capacity(count));
        }
        let Value::List(elements) = into else {
            unreachable!("made a list above")
        };
        elements.truncate(count);
        for position in 0..count {
            if position == elements.len() {
                elements.push(Value::Null);
            }
            self.one_into(definitions, field, needed, &mut elements[position])?;
        }
        Ok(())
    }

    fn one_into(
        &mut self,
        definitions: &Definitions,
        field: &Field,
        needed: &Needed,
        into: &mut Value,
    ) -> Result<(), String> {
        match field.field_type {
            FieldType::Message(index) => self.message_into(definitions, index, needed, into),
            FieldType::Primitive(Primitive::String) => self.string_into(field.string_bound, into),
            FieldType::Primitive(primitive) => {
                put(into, self.primitive(primitive)?);
                Ok(())
            }
        }
    }

    /// One number or bool (strings are read into their slot by [`Reader::string_into`]).
    #[inline(always)]
    fn primitive(&mut self, primitive: Primitive) -> Result<Scalar, String> {
        Ok(match primitive {
            Primitive::Bool => Scalar::Bool(self.number::<u8>()? != 0),
            Primitive::Int8 => Scalar::Int(self.number::<i8>()?.into()),
            Primitive::UInt8 => Scalar::UInt(self.number::<u8>()?.into()),
            Primitive::Int16 => Scalar::Int(self.number::<i16>()?.into()),
            Primitive::UInt16 => Scalar::UInt(self.number::<u16>()?.into()),
            Primitive::Int32 => Scalar::Int(self.number::<i32>()?.into()),
            Primitive::UInt32 => Scalar::UInt(self.u32()?.into()),
            Primitive::Int64 => Scalar::Int(self.number()?),
            Primitive::UInt64 => Scalar::UInt(self.number()?),
            Primitive::Float32 => Scalar::Float(self.number::<f32>()?.into()),
            Primitive::Float64 => Scalar::Float(self.number()?),
            Primitive::String => unreachable!("strings are read by string_into"),
        })
    }

    /// A string into `slot`, in the allocation the slot's string already has.
    fn string_into(&mut self, bound: Option<usize>, slot: &mut Value) -> Result<(), String> {
        let text = self.text(bound)?;
        match slot {
            Value::String(string) => {
                string.clear();
                string.push_str(text);
            }
            _ => *slot = Value::String(text.to_owned()),
        }
        Ok(())
    }

    fn text(&mut self, bound: Option<usize>) -> Result<&'a str, String> {
        let length = self.u32()? as usize;
        let mut bytes = self.take(length)?;
        if self.aligned {
            // CDR counts the NUL; an empty string may be written with length 0 or 1.
            match bytes.split_last() {
                Some((0, text)) => bytes = text,
                Some(_) => return Err("a CDR string without its terminating NUL".into()),
                None => {}
            }
        }
        if let Some(bound) = bound.filter(|&bound| bytes.len() > bound) {
            return Err(format!(
                "a string of {} bytes, bounded to {bound}",
                bytes.len()
            ));
        }
        std::str::from_utf8(bytes).map_err(|_| "a string that is not UTF-8".into())
    }
}

/// The fewest bytes a value of each type of `definitions` takes, for checking a count against
/// what remains: computed once per channel, not per list read.
fn least_sizes(definitions: &Definitions) -> Vec<usize> {
    (0..definitions.types.len())
        .map(|index| least_size_at(definitions, FieldType::Message(index), 0))
        .collect()
}

fn least_size_at(definitions: &Definitions, field_type: FieldType, depth: usize) -> usize {
    match field_type {
        FieldType::Primitive(primitive) => primitive.size(),
        // Resolution refuses cycles, so the depth is bounded; the guard keeps it so regardless.
        FieldType::Message(_) if depth > 64 => 0,
        FieldType::Message(index) => definitions.types[index]
            .fields
            .iter()
            .map(|field| match field.multiplicity {
                Multiplicity::One => least_size_at(definitions, field.field_type, depth + 1),
                Multiplicity::Fixed(count) => {
                    count.saturating_mul(least_size_at(definitions, field.field_type, depth + 1))
                }
                Multiplicity::Sequence { .. } => 4,
            })
            .fold(0usize, usize::saturating_add),
    }
}

#[cfg(test)]
mod tests {
    use super::super::ros_definitions::tests::POSE_STAMPED;
    use super::super::ros_definitions::Dialect;
    use super::*;
    use proptest::prelude::*;

    fn pose_stamped() -> Definitions {
        Definitions::parse(
            "geometry_msgs/msg/PoseStamped",
            POSE_STAMPED.as_bytes(),
            Dialect::Ros2,
        )
        .unwrap()
    }

    /// A PoseStamped laid out by hand from the CDR rules: stamp (8), frame_id "w" (length 2 with
    /// the NUL, 2 bytes, then 2 bytes of padding so the first float64 sits at offset 16 of the
    /// body, a multiple of 8), then seven float64.
    fn pose_stamped_bytes(little: bool) -> Vec<u8> {
        let mut bytes = vec![0, u8::from(little), 0, 0];
        let int = |v: u32| {
            if little {
                v.to_le_bytes()
            } else {
                v.to_be_bytes()
            }
        };
        let float = |v: f64| {
            if little {
                v.to_le_bytes()
            } else {
                v.to_be_bytes()
            }
        };
        bytes.extend(int(12)); // sec
        bytes.extend(int(500)); // nanosec
        bytes.extend(int(2)); // frame_id length
        bytes.extend(b"w\0");
        bytes.extend([0; 2]); // body offset 14 → 16
        for v in [1.0, -2.0, 0.25, 0.0, 0.0, 0.5f64.sqrt(), 0.5f64.sqrt()] {
            bytes.extend(float(v));
        }
        bytes
    }

    #[test]
    fn pose_stamped_in_both_byte_orders_with_8_byte_alignment() {
        let definitions = pose_stamped();
        for little in [true, false] {
            let value = decode(&definitions, Wire::Cdr, &pose_stamped_bytes(little)).unwrap();
            let Value::Message(fields) = value else {
                panic!()
            };
            let Value::Message(header) = &fields[0] else {
                panic!()
            };
            assert_eq!(
                header[0],
                Value::Message(vec![Value::Int(12), Value::UInt(500)])
            );
            assert_eq!(header[1], Value::String("w".into()));
            let Value::Message(pose) = &fields[1] else {
                panic!()
            };
            let Value::Message(position) = &pose[0] else {
                panic!()
            };
            assert_eq!(
                position,
                &[Value::Float(1.0), Value::Float(-2.0), Value::Float(0.25)]
            );
        }
    }

    #[test]
    fn every_width_of_number_in_both_byte_orders() {
        let text = "bool b\nint8 i8\nuint8 u8\nint16 i16\nuint16 u16\nint32 i32\nuint32 u32\n\
            int64 i64\nuint64 u64\nfloat32 f32\nfloat64 f64\n";
        let definitions = Definitions::parse("rig/A", text.as_bytes(), Dialect::Ros2).unwrap();
        // Each field big-endian, worked by hand, at its offset from the end of the header:
        // true (0), -2 (1), 200 (2), a byte of padding, -300 = 0xfed4 (4..6), 0xabcd (6..8),
        // -70000 = 0xfffeee90 (8..12), 0x01020304 (12..16), -2 (16..24),
        // 0x0102030405060708 (24..32), 1.5f32 = 0x3fc00000 (32..36), 4 bytes of padding, and
        // -2.5 = 0xc004000000000000 (40..48). Little-endian, each field's bytes reversed.
        let fields: [&[u8]; 13] = [
            &[1],
            &[0xfe],
            &[200],
            &[0],
            &[0xfe, 0xd4],
            &[0xab, 0xcd],
            &[0xff, 0xfe, 0xee, 0x90],
            &[1, 2, 3, 4],
            &[0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xfe],
            &[1, 2, 3, 4, 5, 6, 7, 8],
            &[0x3f, 0xc0, 0, 0],
            &[0, 0, 0, 0],
            &[0xc0, 0x04, 0, 0, 0, 0, 0, 0],
        ];
        let expected = Value::Message(vec![
            Value::Bool(true),
            Value::Int(-2),
            Value::UInt(200),
            Value::Int(-300),
            Value::UInt(0xabcd),
            Value::Int(-70000),
            Value::UInt(0x0102_0304),
            Value::Int(-2),
            Value::UInt(0x0102_0304_0506_0708),
            Value::Float(1.5),
            Value::Float(-2.5),
        ]);
        for little in [false, true] {
            let mut bytes = vec![0, u8::from(little), 0, 0];
            for field in fields {
                match little {
                    true => bytes.extend(field.iter().rev()),
                    false => bytes.extend(field),
                }
            }
            assert_eq!(
                decode(&definitions, Wire::Cdr, &bytes),
                Ok(expected.clone())
            );
            // Without the float64's last byte: 4 bytes of padding fit, its 8 bytes do not.
            let problem = decode(&definitions, Wire::Cdr, &bytes[..51]).unwrap_err();
            assert_eq!(
                problem,
                "f64: the payload ends at byte 51 where 8 more bytes are needed at byte 44"
            );
        }
    }

    #[test]
    fn ros1_is_packed_little_endian_with_unterminated_strings() {
        let text = "time stamp\nstring who\nfloat32[] xs\n";
        let definitions = Definitions::parse("rig/A", text.as_bytes(), Dialect::Ros1).unwrap();
        let mut bytes = Vec::new();
        bytes.extend(7u32.to_le_bytes());
        bytes.extend(9u32.to_le_bytes());
        bytes.extend(3u32.to_le_bytes());
        bytes.extend(b"bob");
        bytes.extend(2u32.to_le_bytes());
        bytes.extend(1.5f32.to_le_bytes());
        bytes.extend((-4.0f32).to_le_bytes());
        let value = decode(&definitions, Wire::Ros1, &bytes).unwrap();
        assert_eq!(
            value,
            Value::Message(vec![
                Value::Message(vec![Value::UInt(7), Value::UInt(9)]),
                Value::String("bob".into()),
                Value::List(vec![Value::Float(1.5), Value::Float(-4.0)]),
            ])
        );
    }

    #[test]
    fn an_absurd_count_is_refused_before_allocating() {
        let definitions = Definitions::parse("rig/A", b"float64[] xs\n", Dialect::Ros2).unwrap();
        let mut bytes = vec![0, 1, 0, 0];
        bytes.extend(u32::MAX.to_le_bytes());
        let error = decode(&definitions, Wire::Cdr, &bytes).unwrap_err();
        assert!(error.contains("4294967295 elements"), "{error}");
    }

    #[test]
    fn bounds_and_terminators_are_checked() {
        let definitions = Definitions::parse("rig/A", b"string<=2 s\n", Dialect::Ros2).unwrap();
        let mut long = vec![0, 1, 0, 0];
        long.extend(4u32.to_le_bytes());
        long.extend(b"abc\0");
        assert!(decode(&definitions, Wire::Cdr, &long)
            .unwrap_err()
            .contains("bounded"));
        let mut unterminated = vec![0, 1, 0, 0];
        unterminated.extend(2u32.to_le_bytes());
        unterminated.extend(b"ab");
        assert!(decode(&definitions, Wire::Cdr, &unterminated).is_err());
        assert!(decode(&definitions, Wire::Cdr, &[0, 2, 0, 0, 1, 0, 0, 0, 0]).is_err());
    }

    /// The value at `path` (field indices) in a decoded tree.
    fn at_path<'v>(mut value: &'v Value, path: &[usize]) -> &'v Value {
        for &field in path {
            let Value::Message(fields) = value else {
                panic!("{path:?} goes through a leaf")
            };
            value = &fields[field];
        }
        value
    }

    #[test]
    fn a_kept_tree_shrinks_and_grows_its_lists() {
        let (definitions, one_of_each) = words_xs_bs();
        let needed = Needed::all(&definitions);
        let mut empty = vec![0, 1, 0, 0];
        for _ in 0..3 {
            empty.extend(0u32.to_le_bytes());
        }
        let mut kept = Value::Null;
        decode_needed_into(&definitions, Wire::Cdr, &one_of_each, &needed, &mut kept).unwrap();
        let element = Value::Message(vec![Value::UInt(7), Value::String(String::new())]);
        let full = Value::Message(vec![
            Value::List(vec![Value::String("hi".into())]),
            Value::List(vec![Value::Float(2.5)]),
            Value::List(vec![element]),
        ]);
        assert_eq!(kept, full);
        decode_needed_into(&definitions, Wire::Cdr, &empty, &needed, &mut kept).unwrap();
        let lists = vec![Value::List(Vec::new()); 3];
        assert_eq!(kept, Value::Message(lists));
        decode_needed_into(&definitions, Wire::Cdr, &one_of_each, &needed, &mut kept).unwrap();
        assert_eq!(kept, full);
    }

    #[test]
    fn a_plan_reads_its_leaves_and_steps_over_the_rest() {
        let definitions = pose_stamped();
        // header.stamp.nanosec, pose.orientation.w, header.frame_id, pose.position.x
        let leaves = [vec![0, 0, 1], vec![1, 1, 3], vec![0, 1], vec![1, 0, 0]];
        let plan = Plan::compile(&definitions, &leaves, None).unwrap();
        for little in [true, false] {
            let mut slots = Slots::default();
            let bytes = pose_stamped_bytes(little);
            plan.decode(&definitions, Wire::Cdr, &bytes, &mut slots)
                .unwrap();
            assert_eq!(
                slots.leaves(),
                [
                    Value::UInt(500),
                    Value::Float(0.5f64.sqrt()),
                    Value::String("w".into()),
                    Value::Float(1.0)
                ]
            );
            // The next message's string goes into the slot's allocation.
            plan.decode(&definitions, Wire::Cdr, &bytes, &mut slots)
                .unwrap();
            assert_eq!(slots.leaves()[2], Value::String("w".into()));
        }
        // x sits at bytes 20..28 and y at 28..36; the two bytes before x are padding (18..20).
        let bytes = pose_stamped_bytes(true);
        for (cut, expected) in [
            (30, "pose: position: y: the payload ends at byte 30 where 8 more bytes are needed at byte 28"),
            (19, "pose: position: x: the payload ends at byte 19 where 2 more bytes are needed at byte 18"),
            (24, "pose: position: x: the payload ends at byte 24 where 8 more bytes are needed at byte 20"),
        ] {
            let problem = plan
                .decode(&definitions, Wire::Cdr, &bytes[..cut], &mut Slots::default())
                .unwrap_err();
            assert_eq!(problem, expected);
        }
    }

    #[test]
    fn a_plan_reads_single_primitives_only() {
        let (definitions, _) = words_xs_bs();
        // `words` is a list, `bs[…].n` goes through one, and `bs` is not a primitive.
        for leaf in [vec![0], vec![2, 0], vec![2]] {
            assert_eq!(Plan::compile(&definitions, &[leaf], None), None);
        }
        let pose = pose_stamped();
        assert_eq!(
            Plan::compile(&pose, &[vec![1, 0]], None),
            None,
            "a Point is a message"
        );
        assert!(
            Plan::compile(&pose, &[], None).is_some(),
            "every field stepped over"
        );
    }

    /// tf2_msgs/msg/TFMessage as rosbag2 stores it.
    const TF_MESSAGE: &str = "geometry_msgs/TransformStamped[] transforms\n\
        ================================================================================\n\
        MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n\
        geometry_msgs/Transform transform\n\
        ================================================================================\n\
        MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
        ================================================================================\n\
        MSG: geometry_msgs/Transform\nVector3 translation\nQuaternion rotation\n\
        ================================================================================\n\
        MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n\
        ================================================================================\n\
        MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";

    fn tf_message() -> Definitions {
        Definitions::parse(
            "tf2_msgs/msg/TFMessage",
            TF_MESSAGE.as_bytes(),
            Dialect::Ros2,
        )
        .unwrap()
    }

    /// Two transforms laid out by hand from the CDR rules, offsets counted from the end of the
    /// encapsulation header: the count (0..4); the first transform's stamp 5 s 250 ns (4..12),
    /// frame_id "base" (length 5 with the NUL, 12..21), 3 bytes of padding, child_frame_id
    /// "face_a" (length 7, 24..35), 5 bytes of padding to offset 40, a multiple of 8, then
    /// translation (1, 2, 3) and rotation (0, 0, 0.6, 0.8) (40..96); the second's stamp 6 s 0 ns
    /// (96..104), frame_id "" (length 1: its NUL, 104..109), 3 bytes of padding, child_frame_id
    /// "b" (length 2, 112..118), 2 bytes of padding to 120, then translation (-1.5, 0, 0.25) and
    /// the identity rotation (120..176).
    fn tf_message_bytes(little: bool) -> Vec<u8> {
        let mut bytes = vec![0, u8::from(little), 0, 0];
        let int = |v: u32| match little {
            true => v.to_le_bytes(),
            false => v.to_be_bytes(),
        };
        let float = |v: f64| match little {
            true => v.to_le_bytes(),
            false => v.to_be_bytes(),
        };
        bytes.extend(int(2));
        bytes.extend(int(5));
        bytes.extend(int(250));
        bytes.extend(int(5));
        bytes.extend(b"base\0");
        bytes.extend([0; 3]);
        bytes.extend(int(7));
        bytes.extend(b"face_a\0");
        bytes.extend([0; 5]);
        for v in [1.0, 2.0, 3.0, 0.0, 0.0, 0.6, 0.8] {
            bytes.extend(float(v));
        }
        bytes.extend(int(6));
        bytes.extend(int(0));
        bytes.extend(int(1));
        bytes.push(0);
        bytes.extend([0; 3]);
        bytes.extend(int(2));
        bytes.extend(b"b\0");
        bytes.extend([0; 2]);
        for v in [-1.5, 0.0, 0.25, 0.0, 0.0, 0.0, 1.0] {
            bytes.extend(float(v));
        }
        assert_eq!(bytes.len(), 4 + 176);
        bytes
    }

    /// Each transform's child_frame_id, translation.x, header.stamp.sec, rotation.w and
    /// header.frame_id, as field indices from TransformStamped.
    fn tf_leaves() -> Vec<Vec<usize>> {
        vec![
            vec![1],
            vec![2, 0, 0],
            vec![0, 0, 0],
            vec![2, 1, 3],
            vec![0, 1],
        ]
    }

    fn tf_plan(definitions: &Definitions) -> Plan {
        let leaves = tf_leaves();
        let list = ListLeaves {
            list: &[0],
            leaves: &leaves,
        };
        Plan::compile(definitions, &[], Some(list)).unwrap()
    }

    #[test]
    fn a_plan_reads_each_element_of_a_list_into_its_slots() {
        let definitions = tf_message();
        let plan = tf_plan(&definitions);
        let string = |text: &str| Value::String(text.into());
        let first = [
            string("face_a"),
            Value::Float(1.0),
            Value::Int(5),
            Value::Float(0.8),
            string("base"),
        ];
        let second = [
            string("b"),
            Value::Float(-1.5),
            Value::Int(6),
            Value::Float(1.0),
            string(""),
        ];
        for little in [true, false] {
            let bytes = tf_message_bytes(little);
            let mut slots = Slots::default();
            plan.decode(&definitions, Wire::Cdr, &bytes, &mut slots)
                .unwrap();
            assert_eq!(slots.leaves(), []);
            let elements: Vec<&[Value]> = slots.elements().collect();
            assert_eq!(elements, [&first[..], &second[..]]);
            // A message with no transforms (count 0) leaves none of the previous one's.
            let mut empty = vec![0, u8::from(little), 0, 0];
            empty.extend(match little {
                true => 0u32.to_le_bytes(),
                false => 0u32.to_be_bytes(),
            });
            plan.decode(&definitions, Wire::Cdr, &empty, &mut slots)
                .unwrap();
            assert_eq!(slots.elements().len(), 0);
            plan.decode(&definitions, Wire::Cdr, &bytes, &mut slots)
                .unwrap();
            assert_eq!(slots.elements().nth(1), Some(&second[..]));
        }
    }

    #[test]
    fn a_short_list_is_refused_with_the_field_it_ends_in() {
        let definitions = tf_message();
        let plan = tf_plan(&definitions);
        // The second transform's rotation.x, stepped over, sits at payload bytes 148..156 (body
        // offset 144): cut at 152, the 144 bytes after the count still hold two transforms of
        // at least 72 bytes.
        let mut slots = Slots::default();
        for little in [true, false] {
            let bytes = tf_message_bytes(little);
            let problem = plan
                .decode(&definitions, Wire::Cdr, &bytes[..152], &mut slots)
                .unwrap_err();
            assert_eq!(
                problem,
                "transforms: transform: rotation: x: the payload ends at byte 152 where 8 more \
                 bytes are needed at byte 148"
            );
            // Cut at 128, 120 bytes cannot hold them.
            let problem = plan
                .decode(&definitions, Wire::Cdr, &bytes[..128], &mut slots)
                .unwrap_err();
            assert_eq!(
                problem,
                "transforms: 2 elements of at least 72 bytes, but 120 bytes remain"
            );
        }
        let bytes = tf_message_bytes(true);
        // Three transforms claimed: each takes at least 72 bytes (sec, nanosec, two string
        // lengths and seven float64), and 172 remain after the count.
        let mut three = bytes.clone();
        three[4..8].copy_from_slice(&3u32.to_le_bytes());
        let problem = plan
            .decode(&definitions, Wire::Cdr, &three, &mut slots)
            .unwrap_err();
        assert_eq!(
            problem,
            "transforms: 3 elements of at least 72 bytes, but 172 bytes remain"
        );
        // The first frame_id's length past the end of the payload.
        let mut long = bytes;
        long[16..20].copy_from_slice(&500u32.to_le_bytes());
        let problem = plan
            .decode(&definitions, Wire::Cdr, &long, &mut slots)
            .unwrap_err();
        assert_eq!(
            problem,
            "transforms: header: frame_id: the payload ends at byte 180 where 500 more bytes \
             are needed at byte 20"
        );
    }

    #[test]
    fn a_plan_reads_one_list_of_messages_through_single_fields() {
        let definitions = tf_message();
        let leaves = tf_leaves();
        let through_the_list = ListLeaves {
            list: &[0],
            leaves: &leaves,
        };
        // The transforms' stamp read as a single field of the root as well as through the list.
        assert_eq!(
            Plan::compile(&definitions, &[vec![0, 0, 0, 0]], Some(through_the_list)),
            None
        );
        let (words, _) = words_xs_bs();
        let n = [vec![0]];
        for list in [[0], [1]] {
            // `words` and `xs` are lists of primitives, not of messages.
            let list = ListLeaves {
                list: &list,
                leaves: &n,
            };
            assert_eq!(Plan::compile(&words, &[], Some(list)), None);
        }
        let bs = ListLeaves {
            list: &[2],
            leaves: &n,
        };
        assert!(
            Plan::compile(&words, &[vec![1]], Some(bs)).is_none(),
            "xs is a list"
        );
        assert!(Plan::compile(&words, &[], Some(bs)).is_some());
        let pose = pose_stamped();
        let header = ListLeaves {
            list: &[0],
            leaves: &n,
        };
        assert_eq!(
            Plan::compile(&pose, &[], Some(header)),
            None,
            "a single header"
        );
    }

    /// Marks every field on the way to each of `leaves` (field indices from type `type_index`)
    /// as needed, as a rule reading those leaves would.
    fn mark_leaves(
        definitions: &Definitions,
        needed: &mut Needed,
        type_index: usize,
        leaves: &[Vec<usize>],
    ) {
        for leaf in leaves {
            let mut type_index = type_index;
            for &field in leaf {
                needed.mark(type_index, field);
                if let FieldType::Message(next) =
                    definitions.types[type_index].fields[field].field_type
                {
                    type_index = next;
                }
            }
        }
    }

    /// `bytes` with each of `edits` made (a byte set at a place), then cut at `cut`.
    fn mutated(
        mut bytes: Vec<u8>,
        edits: &[(prop::sample::Index, u8)],
        cut: prop::sample::Index,
    ) -> Vec<u8> {
        for (place, byte) in edits {
            let at = place.index(bytes.len());
            bytes[at] = *byte;
        }
        bytes.truncate(cut.index(bytes.len() + 1));
        bytes
    }

    proptest! {
        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
            let definitions = pose_stamped();
            let _ = decode(&definitions, Wire::Cdr, &bytes);
            let _ = decode(&definitions, Wire::Ros1, &bytes);
        }

        #[test]
        fn mutations_of_a_valid_message_never_panic(
            edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
            cut in any::<prop::sample::Index>(),
            little in any::<bool>(),
        ) {
            let definitions = Definitions::parse(
                "rig/A",
                b"string[] words\nfloat64[<=3] xs\nrig/B[] bs\n===\nMSG: rig/B\nuint16 n\nstring s\n",
                Dialect::Ros2,
            ).unwrap();
            let mut bytes = vec![0, u8::from(little), 0, 0];
            let int = |v: u32| if little { v.to_le_bytes() } else { v.to_be_bytes() };
            bytes.extend(int(1));
            bytes.extend(int(3));
            bytes.extend(b"hi\0\0"); // "hi", NUL, padding
            bytes.extend(int(1));
            bytes.extend(if little { 2.5f64.to_le_bytes() } else { 2.5f64.to_be_bytes() });
            bytes.extend(int(1));
            bytes.extend(if little { 7u16.to_le_bytes() } else { 7u16.to_be_bytes() });
            bytes.extend([0, 0]);
            bytes.extend(int(1));
            bytes.push(0);
            prop_assert!(decode(&definitions, Wire::Cdr, &bytes).is_ok());
            let bytes = mutated(bytes, &edits, cut);
            let _ = decode(&definitions, Wire::Cdr, &bytes);
            for mask in 0..8u8 {
                let mut needed = Needed::none(&definitions);
                for field in 0..3 {
                    if mask & (1 << field) != 0 {
                        needed.mark(0, field);
                    }
                }
                needed.mark(1, 1);
                let _ = decode_needed(&definitions, Wire::Cdr, &bytes, &needed);
            }
        }
    }

    proptest! {
        /// A plan and the tree decode of the same fields agree on every mutation of a message:
        /// the same leaves, or the same error.
        #[test]
        fn a_plan_agrees_with_the_tree(
            edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..6),
            cut in any::<prop::sample::Index>(),
            little in any::<bool>(),
            mask in 1..16u8,
        ) {
            let definitions = pose_stamped();
            let choices = [vec![0, 0, 0], vec![0, 1], vec![1, 0, 2], vec![1, 1, 0]];
            let leaves: Vec<Vec<usize>> = (choices.iter().enumerate())
                .filter(|(bit, _)| mask & (1 << bit) != 0)
                .map(|(_, leaf)| leaf.clone())
                .collect();
            let plan = Plan::compile(&definitions, &leaves, None).unwrap();
            let mut needed = Needed::none(&definitions);
            mark_leaves(&definitions, &mut needed, 0, &leaves);
            let bytes = mutated(pose_stamped_bytes(little), &edits, cut);
            let mut slots = Slots::default();
            let planned = plan.decode(&definitions, Wire::Cdr, &bytes, &mut slots);
            match decode_needed(&definitions, Wire::Cdr, &bytes, &needed) {
                Ok(tree) => {
                    prop_assert_eq!(planned, Ok(()));
                    // By their Debug text, where a mutated float's NaN equals itself.
                    for (leaf, slot) in leaves.iter().zip(slots.leaves()) {
                        prop_assert_eq!(format!("{:?}", at_path(&tree, leaf)), format!("{slot:?}"));
                    }
                }
                Err(problem) => prop_assert_eq!(planned, Err(problem)),
            }
        }
    }

    proptest! {
        /// A plan through a list and the tree decode of the same fields agree on every mutation
        /// of a message, in either byte order: the same elements and leaves, or the same error.
        #[test]
        fn a_plan_through_a_list_agrees_with_the_tree(
            edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..6),
            cut in any::<prop::sample::Index>(),
            little in any::<bool>(),
            mask in 1..32u8,
        ) {
            let definitions = tf_message();
            let leaves: Vec<Vec<usize>> = (tf_leaves().into_iter().enumerate())
                .filter(|(bit, _)| mask & (1 << bit) != 0)
                .map(|(_, leaf)| leaf)
                .collect();
            let list = ListLeaves { list: &[0], leaves: &leaves };
            let plan = Plan::compile(&definitions, &[], Some(list)).unwrap();
            let mut needed = Needed::none(&definitions);
            needed.mark(0, 0);
            let FieldType::Message(element) = definitions.types[0].fields[0].field_type else {
                panic!("transforms is a list of messages")
            };
            mark_leaves(&definitions, &mut needed, element, &leaves);
            let bytes = mutated(tf_message_bytes(little), &edits, cut);
            let mut slots = Slots::default();
            let planned = plan.decode(&definitions, Wire::Cdr, &bytes, &mut slots);
            match decode_needed(&definitions, Wire::Cdr, &bytes, &needed) {
                Ok(tree) => {
                    prop_assert_eq!(planned, Ok(()));
                    let Value::List(elements) = at_path(&tree, &[0]) else {
                        panic!("transforms decode as a list")
                    };
                    prop_assert_eq!(elements.len(), slots.elements().len());
                    for (element, read) in elements.iter().zip(slots.elements()) {
                        for (leaf, slot) in leaves.iter().zip(read) {
                            prop_assert_eq!(
                                format!("{:?}", at_path(element, leaf)),
                                format!("{slot:?}")
                            );
                        }
                    }
                }
                Err(problem) => prop_assert_eq!(planned, Err(problem)),
            }
        }
    }

    proptest! {
        /// A tree kept from message to message reads each as a fresh tree would, whatever the
        /// lists' lengths and whatever an earlier message left after an error.
        #[test]
        fn a_kept_tree_reads_each_message_as_a_fresh_one(
            messages in proptest::collection::vec(
                (proptest::collection::vec(0..4usize, 3), proptest::collection::vec(
                    (any::<prop::sample::Index>(), any::<u8>()), 0..3)),
                1..6),
        ) {
            let definitions = Definitions::parse(
                "rig/A",
                b"string[] words\nfloat64[<=3] xs\nrig/B[] bs\nuint8[] raw\n===\nMSG: rig/B\nuint32 n\nstring s\n",
                Dialect::Ros2,
            ).unwrap();
            let needed = Needed::all(&definitions);
            let mut kept = Value::Null;
            for (lengths, edits) in messages {
                let mut bytes = vec![0, 1, 0, 0];
                bytes.extend((lengths[0] as u32).to_le_bytes());
                for word in 0..lengths[0] {
                    let text = format!("w{word}");
                    bytes.extend((text.len() as u32 + 1).to_le_bytes());
                    bytes.extend(text.as_bytes());
                    bytes.push(0);
                    while bytes.len() % 4 != 0 {
                        bytes.push(0);
                    }
                }
                bytes.extend((lengths[1].min(3) as u32).to_le_bytes());
                while lengths[1] > 0 && (bytes.len() - 4) % 8 != 0 {
                    bytes.push(0);
                }
                for x in 0..lengths[1].min(3) {
                    bytes.extend((x as f64 + 0.5).to_le_bytes());
                }
                bytes.extend((lengths[2] as u32).to_le_bytes());
                for n in 0..lengths[2] {
                    bytes.extend((n as u32).to_le_bytes());
                    bytes.extend(1u32.to_le_bytes());
                    bytes.extend([0, 0, 0, 0]); // "", its NUL and padding
                }
                bytes.extend((lengths[0] as u32).to_le_bytes());
                bytes.extend(vec![7; lengths[0]]);
                for (place, byte) in edits {
                    let at = place.index(bytes.len());
                    bytes[at] = byte;
                }
                let fresh = decode_needed(&definitions, Wire::Cdr, &bytes, &needed);
                let reused = decode_needed_into(&definitions, Wire::Cdr, &bytes, &needed, &mut kept);
                match fresh {
                    Ok(fresh) => {
                        prop_assert_eq!(reused, Ok(()));
                        prop_assert_eq!(format!("{fresh:?}"), format!("{kept:?}"));
                    }
                    Err(problem) => prop_assert_eq!(reused, Err(problem)),
                }
            }
        }
    }

    /// The message of the proptest above, laid out by hand: `words` ["hi"], `xs` [2.5], `bs`
    /// [{n: 7, s: ""}].
    fn words_xs_bs() -> (Definitions, Vec<u8>) {
        let definitions = Definitions::parse(
            "rig/A",
            b"string[] words\nfloat64[<=3] xs\nrig/B[] bs\n===\nMSG: rig/B\nuint16 n\nstring s\n",
            Dialect::Ros2,
        )
        .unwrap();
        let mut bytes = vec![0, 1, 0, 0];
        bytes.extend(1u32.to_le_bytes());
        bytes.extend(3u32.to_le_bytes());
        bytes.extend(b"hi\0\0");
        bytes.extend(1u32.to_le_bytes());
        bytes.extend(2.5f64.to_le_bytes());
        bytes.extend(1u32.to_le_bytes());
        bytes.extend(7u16.to_le_bytes());
        bytes.extend([0, 0]);
        bytes.extend(1u32.to_le_bytes());
        bytes.push(0);
        (definitions, bytes)
    }

    #[test]
    fn fields_not_needed_are_stepped_over_and_their_lengths_still_checked() {
        let (definitions, bytes) = words_xs_bs();
        let mut needed = Needed::none(&definitions);
        needed.mark(0, 2);
        needed.mark(1, 0);
        let value = decode_needed(&definitions, Wire::Cdr, &bytes, &needed).unwrap();
        let element = Value::Message(vec![Value::UInt(7), Value::Null]);
        assert_eq!(
            value,
            Value::Message(vec![Value::Null, Value::Null, Value::List(vec![element])])
        );
        let full = decode(&definitions, Wire::Cdr, &bytes).unwrap();
        let Value::Message(fields) = full else {
            panic!()
        };
        assert_eq!(fields[1], Value::List(vec![Value::Float(2.5)]));
        // A word's length past the end is an error whether or not the words are read.
        let mut cut = bytes.clone();
        cut[8..12].copy_from_slice(&300u32.to_le_bytes());
        assert!(decode_needed(&definitions, Wire::Cdr, &cut, &needed).is_err());
        assert!(decode(&definitions, Wire::Cdr, &cut).is_err());
    }
}
