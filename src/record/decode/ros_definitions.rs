//! ROS message definitions: the `.msg` text a ROS 2 (`ros2msg`) or ROS 1 (`ros1msg`) schema
//! record carries, parsed and resolved into a tree of types that [`super::ros_wire`] reads
//! payloads by.
//!
//! The schema data is the channel's own type followed by every type it uses, each after a line of
//! `=` and a `MSG: package/Type` line. Types are resolved from this text alone, never by name
//! from a built-in table, because two incompatible definitions exist under one name (the two
//! `audio_common_msgs/AudioData`). The only types supplied from outside are the ones a ROS
//! installation builds in and writers leave out: ROS 2's `builtin_interfaces/Time` and
//! `Duration`, and ROS 1's `time` and `duration`.
//!
//! Written here rather than taken from `mcapdecode-ros2msg` 0.9, the candidate the issue named:
//! that crate, the two it pins exactly (`mcapdecode-core`, `mcapdecode-ros2-common`) and
//! `re_ros_msg` need Rust 1.95, past this project's 1.88; the pipeline needs a handful of fields,
//! and the `.msg` language is small (this file and `ros_wire.rs` are a few hundred lines with
//! their tests).

use std::collections::HashMap;

/// Which ROS the text is written for: the primitive names and the implied `Header` differ.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dialect {
    Ros1,
    Ros2,
    /// Not ROS: a rig's own JSON Schema ([`super::json_schema`]).
    JsonSchema,
}

/// A primitive type, by its size and kind on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Primitive {
    Bool,
    Int8,
    UInt8,
    Int16,
    UInt16,
    Int32,
    UInt32,
    Int64,
    UInt64,
    Float32,
    Float64,
    String,
}

impl Primitive {
    /// Bytes on the wire, and the CDR alignment (strings: their `u32` length).
    pub fn size(self) -> usize {
        match self {
            Primitive::Bool | Primitive::Int8 | Primitive::UInt8 => 1,
            Primitive::Int16 | Primitive::UInt16 => 2,
            Primitive::Int32 | Primitive::UInt32 | Primitive::Float32 | Primitive::String => 4,
            Primitive::Int64 | Primitive::UInt64 | Primitive::Float64 => 8,
        }
    }

    /// The name a definition writes it by (ROS 2's; ROS 1's aliases are read, never written).
    pub fn name(self) -> &'static str {
        match self {
            Primitive::Bool => "bool",
            Primitive::Int8 => "int8",
            Primitive::UInt8 => "uint8",
            Primitive::Int16 => "int16",
            Primitive::UInt16 => "uint16",
            Primitive::Int32 => "int32",
            Primitive::UInt32 => "uint32",
            Primitive::Int64 => "int64",
            Primitive::UInt64 => "uint64",
            Primitive::Float32 => "float32",
            Primitive::Float64 => "float64",
            Primitive::String => "string",
        }
    }

    pub fn is_number(self) -> bool {
        !matches!(self, Primitive::Bool | Primitive::String)
    }

    fn from_name(name: &str, dialect: Dialect) -> Option<Primitive> {
        Some(match name {
            "bool" => Primitive::Bool,
            "int8" => Primitive::Int8,
            "uint8" => Primitive::UInt8,
            // ROS 1: `byte` is int8 and `char` uint8 (deprecated aliases); ROS 2: both octets.
            "byte" if dialect == Dialect::Ros1 => Primitive::Int8,
            "byte" | "char" => Primitive::UInt8,
            "int16" => Primitive::Int16,
            "uint16" => Primitive::UInt16,
            "int32" => Primitive::Int32,
            "uint32" => Primitive::UInt32,
            "int64" => Primitive::Int64,
            "uint64" => Primitive::UInt64,
            "float32" => Primitive::Float32,
            "float64" => Primitive::Float64,
            "string" => Primitive::String,
            _ => return None,
        })
    }
}

/// What a field holds, once.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldType {
    Primitive(Primitive),
    /// Index into [`Definitions::types`].
    Message(usize),
}

/// How many of the type a field holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Multiplicity {
    One,
    /// `T[N]`: N elements, no length on the wire.
    Fixed(usize),
    /// `T[]` or `T[<=N]`: a `u32` count, then the elements.
    Sequence {
        bound: Option<usize>,
    },
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    pub name: String,
    pub field_type: FieldType,
    pub multiplicity: Multiplicity,
    /// `string<=N`: the longest string allowed.
    pub string_bound: Option<usize>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MessageType {
    /// `package/Type`.
    pub name: String,
    pub fields: Vec<Field>,
}

/// A schema's types, resolved: the channel's own type is `types[0]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Definitions {
    pub types: Vec<MessageType>,
}

/// One type's text, before resolution.
struct Section<'a> {
    name: String,
    text: &'a str,
}

/// One field as written: its type name still relative to its package.
#[derive(PartialEq)]
struct RawField {
    name: String,
    base: String,
    string_bound: Option<usize>,
    multiplicity: Multiplicity,
}

/// Types nested deeper than this are refused (a definition that refers to itself never ends).
const MAX_DEPTH: usize = 32;

impl Definitions {
    /// Parses the schema data of schema `schema_name` and resolves every type the channel's type
    /// uses; `Err` says what is wrong with the text.
    pub fn parse(schema_name: &str, data: &[u8], dialect: Dialect) -> Result<Definitions, String> {
        if dialect == Dialect::JsonSchema {
            return super::json_schema::definitions(schema_name, data);
        }
        let text = std::str::from_utf8(data).map_err(|_| "the schema is not UTF-8".to_string())?;
        let root = normalise(schema_name);
        if !root.contains('/') {
            return Err(format!(
                "schema name {schema_name:?} has no package (package/Type)"
            ));
        }
        let mut sections = vec![Section {
            name: root.clone(),
            text: "",
        }];
        let mut start = 0usize;
        let mut in_header = false;
        let mut offset = 0usize;
        for line in text.split_inclusive('\n') {
            let trimmed = line.trim();
            if trimmed.len() >= 3 && trimmed.bytes().all(|b| b == b'=') {
                let last = sections.last_mut().expect("the root section");
                last.text = &text[start..offset];
                in_header = true;
            } else if in_header && !trimmed.is_empty() {
                let Some(name) = trimmed.strip_prefix("MSG:") else {
                    return Err(format!(
                        "a section of the schema starts with {trimmed:?}, not MSG: (only .msg \
                         definitions are read, not IDL)"
                    ));
                };
                sections.push(Section {
                    name: normalise(name.trim()),
                    text: "",
                });
                in_header = false;
                start = offset + line.len();
            }
            offset += line.len();
        }
        sections.last_mut().expect("the root section").text = &text[start..];
        let mut raw: HashMap<String, Vec<RawField>> = HashMap::new();
        for section in &sections {
            let fields = parse_fields(section.text, dialect)
                .map_err(|problem| format!("in {}: {problem}", section.name))?;
            // A writer may bundle a type twice; two different definitions under one name
            // leave no way to tell which the messages were written with.
            match raw.get(&section.name) {
                Some(known) if *known != fields => {
                    return Err(format!(
                        "{} is defined twice, differently; the messages cannot be read by both",
                        section.name
                    ))
                }
                Some(_) => {}
                None => {
                    raw.insert(section.name.clone(), fields);
                }
            }
        }
        add_builtins(&mut raw, dialect);
        let mut resolver = Resolver {
            raw: &raw,
            dialect,
            types: Vec::new(),
            index: HashMap::new(),
        };
        resolver.resolve(&root, 0)?;
        Ok(Definitions {
            types: resolver.types,
        })
    }

    /// The channel's own type.
    pub fn root(&self) -> &MessageType {
        &self.types[0]
    }
}

/// `pkg/msg/Type` (ROS 2's full name) as `pkg/Type`.
fn normalise(name: &str) -> String {
    match name.split('/').collect::<Vec<_>>().as_slice() {
        [package, "msg", type_name] => format!("{package}/{type_name}"),
        _ => name.to_string(),
    }
}

fn parse_fields(text: &str, dialect: Dialect) -> Result<Vec<RawField>, String> {
    let mut fields = Vec::new();
    for line in text.lines() {
        let code = line.split('#').next().unwrap_or("").trim();
        if code.is_empty() {
            continue;
        }
        let mut tokens = code.split_whitespace();
        let (Some(type_token), Some(name)) = (tokens.next(), tokens.next()) else {
            return Err(format!("{code:?} is not `type name`"));
        };
        // A constant (`int32 X=1`, `string S = "a"`) is not on the wire; ROS 2 defaults are
        // written without `=` (`int32 x 5`).
        if code[type_token.len()..].contains('=') {
            continue;
        }
        let (base_and_bound, multiplicity) = match type_token.find('[') {
            None => (type_token, Multiplicity::One),
            Some(open) => {
                let inside = type_token[open + 1..]
                    .strip_suffix(']')
                    .ok_or_else(|| format!("{type_token:?}: an unclosed ["))?;
                let multiplicity = if inside.is_empty() {
                    Multiplicity::Sequence { bound: None }
                } else if let Some(bound) = inside.strip_prefix("<=") {
                    Multiplicity::Sequence {
                        bound: Some(parse_count(bound, type_token)?),
                    }
                } else {
                    Multiplicity::Fixed(parse_count(inside, type_token)?)
                };
                (&type_token[..open], multiplicity)
            }
        };
        let (base, string_bound) = match base_and_bound.split_once("<=") {
            Some((base, bound)) => (base, Some(parse_count(bound, type_token)?)),
            None => (base_and_bound, None),
        };
        if base == "wstring" {
            return Err(format!(
                "field {name}: wstring is not decoded (its width differs between middlewares)"
            ));
        }
        if string_bound.is_some() && base != "string" {
            return Err(format!("{type_token:?}: only strings have a <= bound"));
        }
        if dialect == Dialect::Ros1 && string_bound.is_some() {
            return Err(format!("{type_token:?}: ROS 1 has no bounded strings"));
        }
        fields.push(RawField {
            name: name.to_string(),
            base: base.to_string(),
            string_bound,
            multiplicity,
        });
    }
    Ok(fields)
}

fn parse_count(text: &str, type_token: &str) -> Result<usize, String> {
    text.parse()
        .map_err(|_| format!("{type_token:?}: {text:?} is not a count"))
}

/// The types a ROS installation builds in, unless the schema defines them itself.
fn add_builtins(raw: &mut HashMap<String, Vec<RawField>>, dialect: Dialect) {
    let field = |name: &str, base: &str| RawField {
        name: name.to_string(),
        base: base.to_string(),
        string_bound: None,
        multiplicity: Multiplicity::One,
    };
    match dialect {
        Dialect::Ros2 => {
            for name in ["builtin_interfaces/Time", "builtin_interfaces/Duration"] {
                raw.entry(name.to_string())
                    .or_insert_with(|| vec![field("sec", "int32"), field("nanosec", "uint32")]);
            }
        }
        Dialect::Ros1 => {
            raw.entry("time".to_string())
                .or_insert_with(|| vec![field("secs", "uint32"), field("nsecs", "uint32")]);
            raw.entry("duration".to_string())
                .or_insert_with(|| vec![field("secs", "int32"), field("nsecs", "int32")]);
        }
        Dialect::JsonSchema => {}
    }
}

struct Resolver<'a> {
    raw: &'a HashMap<String, Vec<RawField>>,
    dialect: Dialect,
    types: Vec<MessageType>,
    index: HashMap<String, usize>,
}

impl Resolver<'_> {
    fn resolve(&mut self, name: &str, depth: usize) -> Result<usize, String> {
        if let Some(&known) = self.index.get(name) {
            if self.types[known].fields.is_empty() && !self.raw[name].is_empty() {
                return Err(format!("type {name} contains itself"));
            }
            return Ok(known);
        }
        if depth > MAX_DEPTH {
            return Err(format!("types are nested more than {MAX_DEPTH} deep"));
        }
        let Some(raw_fields) = self.raw.get(name) else {
            return Err(format!(
                "type {name} is used but the schema does not define it"
            ));
        };
        let position = self.types.len();
        self.types.push(MessageType {
            name: name.to_string(),
            fields: Vec::new(),
        });
        self.index.insert(name.to_string(), position);
        let package = name.split('/').next().unwrap_or("");
        let mut fields = Vec::with_capacity(raw_fields.len());
        for raw in raw_fields {
            let field_type = match Primitive::from_name(&raw.base, self.dialect) {
                Some(primitive) => FieldType::Primitive(primitive),
                None => {
                    let full = self.full_name(&raw.base, package);
                    FieldType::Message(self.resolve(&full, depth + 1)?)
                }
            };
            fields.push(Field {
                name: raw.name.clone(),
                field_type,
                multiplicity: raw.multiplicity,
                string_bound: raw.string_bound,
            });
        }
        self.types[position].fields = fields;
        Ok(position)
    }

    /// A type name as a field writes it, made absolute.
    fn full_name(&self, base: &str, package: &str) -> String {
        let base = normalise(base);
        if base.contains('/') {
            return base;
        }
        match (self.dialect, base.as_str()) {
            (Dialect::Ros1, "time" | "duration") => base,
            (Dialect::Ros1, "Header") => "std_msgs/Header".to_string(),
            _ => format!("{package}/{base}"),
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// geometry_msgs/PoseStamped as rosbag2 stores it (the layout of `ros2 bag record`).
    pub(crate) const POSE_STAMPED: &str = "std_msgs/Header header\ngeometry_msgs/Pose pose\n\
        ================================================================================\n\
        MSG: std_msgs/Header\n# comment\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
        ================================================================================\n\
        MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n\
        ================================================================================\n\
        MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n\
        ================================================================================\n\
        MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";

    #[test]
    fn a_bundle_resolves_relative_names_and_the_builtin_time() {
        let definitions = Definitions::parse(
            "geometry_msgs/msg/PoseStamped",
            POSE_STAMPED.as_bytes(),
            Dialect::Ros2,
        )
        .unwrap();
        let names: Vec<&str> = definitions.types.iter().map(|t| t.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "geometry_msgs/PoseStamped",
                "std_msgs/Header",
                "builtin_interfaces/Time",
                "geometry_msgs/Pose",
                "geometry_msgs/Point",
                "geometry_msgs/Quaternion"
            ]
        );
        let quaternion = &definitions.types[5];
        assert_eq!(quaternion.fields.len(), 4, "defaults are not fields");
        assert_eq!(quaternion.fields[3].name, "w");
        let time = &definitions.types[2];
        assert_eq!(
            time.fields[0].field_type,
            FieldType::Primitive(Primitive::Int32)
        );
        assert_eq!(
            time.fields[1].field_type,
            FieldType::Primitive(Primitive::UInt32)
        );
    }

    #[test]
    fn constants_arrays_and_bounds_are_told_apart() {
        let text = "uint8 LOOK=1\nstring NAME = \"a#b\"\nstring<=8 who\nfloat32[3] xyz\n\
                    int16[<=4] few\nstring[] words\n";
        let definitions = Definitions::parse("rig/Act", text.as_bytes(), Dialect::Ros2).unwrap();
        let fields = &definitions.root().fields;
        let summary: Vec<(&str, Multiplicity, Option<usize>)> = fields
            .iter()
            .map(|f| (f.name.as_str(), f.multiplicity, f.string_bound))
            .collect();
        assert_eq!(
            summary,
            [
                ("who", Multiplicity::One, Some(8)),
                ("xyz", Multiplicity::Fixed(3), None),
                ("few", Multiplicity::Sequence { bound: Some(4) }, None),
                ("words", Multiplicity::Sequence { bound: None }, None),
            ]
        );
    }

    #[test]
    fn ros1_header_and_time_are_implied() {
        let text = "Header header\ntime t\n\
                    ================================================================================\n\
                    MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n";
        let definitions =
            Definitions::parse("rig/Stamped", text.as_bytes(), Dialect::Ros1).unwrap();
        let names: Vec<&str> = definitions.types.iter().map(|t| t.name.as_str()).collect();
        assert_eq!(names, ["rig/Stamped", "std_msgs/Header", "time"]);
    }

    #[test]
    fn a_type_bundled_twice_is_read_only_if_both_say_the_same() {
        let twice = |second: &str| {
            let text =
                format!("rig/B b\n=====\nMSG: rig/B\nint32 x\n=====\nMSG: rig/B\n{second}\n");
            Definitions::parse("rig/A", text.as_bytes(), Dialect::Ros2)
        };
        assert!(twice("int32 x # the same, commented").is_ok());
        let error = twice("float64 x").unwrap_err();
        assert!(
            error.contains("rig/B is defined twice, differently"),
            "{error}"
        );
    }

    #[test]
    fn missing_recursive_and_idl_types_are_refused() {
        let missing = Definitions::parse("rig/A", b"rig/B b\n", Dialect::Ros2).unwrap_err();
        assert!(missing.contains("rig/B"), "{missing}");
        let recursive = "B b\n========\nMSG: rig/B\nA a\n";
        let error = Definitions::parse("rig/A", recursive.as_bytes(), Dialect::Ros2).unwrap_err();
        assert!(error.contains("contains itself"), "{error}");
        let idl = "B b\n========\nIDL: rig/B\nmodule rig {};\n";
        let error = Definitions::parse("rig/A", idl.as_bytes(), Dialect::Ros2).unwrap_err();
        assert!(error.contains("IDL"), "{error}");
    }
}
