//! A rig's own JSON (`jsonschema` schemas, `json` messages) under its own schema names, read
//! through a topic map as ROS messages are: the channel's JSON Schema becomes [`Definitions`]
//! (so the map's fields are checked against it before any work), and each payload a [`Value`]
//! tree in the same shape the ROS wire formats give.
//!
//! The schema is the subset a message log needs: `type` `object` with `properties`, `array`
//! with `items` (and `maxItems`), `string`, `number`, `integer`, `boolean`, each possibly
//! nullable (`["number", "null"]`). A property the payload leaves out or sets to null is
//! [`Value::Null`]: a message that needs it is a `bad_payload`, one that does not is used.

use super::ros_definitions::{Definitions, Field, FieldType, MessageType, Multiplicity, Primitive};
use super::ros_wire::Value;
use serde_json::Value as Json;

/// Objects nested deeper than this are refused (as deep as a ROS definition may go).
const MAX_DEPTH: usize = 32;

/// The types of the JSON Schema `data` of schema `schema_name`: its root object is `types[0]`.
pub fn definitions(schema_name: &str, data: &[u8]) -> Result<Definitions, String> {
    let schema: Json = serde_json::from_slice(data)
        .map_err(|error| format!("the JSON Schema of {schema_name} is not JSON: {error}"))?;
    let mut types = Vec::new();
    object_type(&schema, schema_name, &mut types, 0)?;
    Ok(Definitions { types })
}

/// Adds the object type `schema` (and every object it holds) to `types`; its index.
fn object_type(
    schema: &Json,
    name: &str,
    types: &mut Vec<MessageType>,
    depth: usize,
) -> Result<usize, String> {
    if depth > MAX_DEPTH {
        return Err(format!("{name}: objects nested more than {MAX_DEPTH} deep"));
    }
    let Some(properties) = schema.get("properties").and_then(Json::as_object) else {
        return Err(format!(
            "{name} is not an object with \"properties\" (a map reads the fields a JSON Schema \
             declares)"
        ));
    };
    let index = types.len();
    types.push(MessageType {
        name: name.to_string(),
        fields: Vec::new(),
    });
    let mut fields = Vec::with_capacity(properties.len());
    for (property, schema) in properties {
        let path = format!("{name}.{property}");
        let (field_type, multiplicity) = match single_type(schema, &path)? {
            "array" => {
                let items = schema
                    .get("items")
                    .ok_or_else(|| format!("{path}: an array without \"items\""))?;
                let bound = schema
                    .get("maxItems")
                    .and_then(Json::as_u64)
                    .map(|bound| bound as usize);
                let item_type = match single_type(items, &path)? {
                    "array" => return Err(format!("{path}: arrays of arrays are not read")),
                    kind => element_type(kind, items, &path, types, depth)?,
                };
                (item_type, Multiplicity::Sequence { bound })
            }
            kind => (
                element_type(kind, schema, &path, types, depth)?,
                Multiplicity::One,
            ),
        };
        fields.push(Field {
            name: property.clone(),
            field_type,
            multiplicity,
            string_bound: None,
        });
    }
    types[index].fields = fields;
    Ok(index)
}

fn element_type(
    kind: &str,
    schema: &Json,
    path: &str,
    types: &mut Vec<MessageType>,
    depth: usize,
) -> Result<FieldType, String> {
    Ok(FieldType::Primitive(match kind {
        "boolean" => Primitive::Bool,
        "integer" => Primitive::Int64,
        "number" => Primitive::Float64,
        "string" => Primitive::String,
        "object" => {
            return Ok(FieldType::Message(object_type(
                schema,
                path,
                types,
                depth + 1,
            )?))
        }
        other => return Err(format!("{path}: type {other:?} is not read")),
    }))
}

/// The one type of a property, null aside (`"number"`, `["number", "null"]`).
fn single_type<'s>(schema: &'s Json, path: &str) -> Result<&'s str, String> {
    let kinds: Vec<&str> = match schema.get("type") {
        Some(Json::String(kind)) => vec![kind.as_str()],
        Some(Json::Array(kinds)) => kinds.iter().filter_map(Json::as_str).collect(),
        _ => {
            return Err(format!(
                "{path} has no \"type\" (references and combinations are not read)"
            ))
        }
    };
    match kinds
        .iter()
        .filter(|&&kind| kind != "null")
        .collect::<Vec<_>>()[..]
    {
        [kind] => Ok(kind),
        _ => Err(format!(
            "{path}: type {kinds:?} is not one type (with null or not)"
        )),
    }
}

/// One payload of the root type of `definitions`.
pub fn decode(definitions: &Definitions, payload: &[u8]) -> Result<Value, String> {
    let json: Json =
        serde_json::from_slice(payload).map_err(|error| format!("not JSON: {error}"))?;
    message(definitions, 0, &json)
}

fn message(definitions: &Definitions, index: usize, json: &Json) -> Result<Value, String> {
    let Json::Object(object) = json else {
        return Err(format!(
            "{} is not a JSON object",
            definitions.types[index].name
        ));
    };
    let fields = &definitions.types[index].fields;
    let mut values = Vec::with_capacity(fields.len());
    for field in fields {
        let value = match object.get(&field.name) {
            None | Some(Json::Null) => Value::Null,
            Some(json) => match field.multiplicity {
                Multiplicity::One => one(definitions, field.field_type, json),
                _ => list(definitions, field, json),
            }
            .map_err(|problem| format!("{}: {problem}", field.name))?,
        };
        values.push(value);
    }
    Ok(Value::Message(values))
}

fn list(definitions: &Definitions, field: &Field, json: &Json) -> Result<Value, String> {
    let Json::Array(elements) = json else {
        return Err("not an array".into());
    };
    if let Multiplicity::Sequence { bound: Some(bound) } = field.multiplicity {
        if elements.len() > bound {
            return Err(format!(
                "{} elements in an array of at most {bound}",
                elements.len()
            ));
        }
    }
    let values = elements
        .iter()
        .map(|element| match element {
            Json::Null => Ok(Value::Null),
            element => one(definitions, field.field_type, element),
        })
        .collect::<Result<Vec<Value>, String>>()?;
    Ok(Value::List(values))
}

fn one(definitions: &Definitions, field_type: FieldType, json: &Json) -> Result<Value, String> {
    let primitive = match field_type {
        FieldType::Message(index) => return message(definitions, index, json),
        FieldType::Primitive(primitive) => primitive,
    };
    let wrong = |what: &str| Err(format!("{json} is not {what}"));
    match (primitive, json) {
        (Primitive::Bool, Json::Bool(flag)) => Ok(Value::Bool(*flag)),
        (Primitive::Bool, _) => wrong("a boolean"),
        (Primitive::String, Json::String(text)) => Ok(Value::String(text.clone())),
        (Primitive::String, _) => wrong("a string"),
        (_, Json::Number(number)) => Ok(match (number.as_i64(), number.as_u64()) {
            (Some(integer), _) => Value::Int(integer),
            (None, Some(integer)) => Value::UInt(integer),
            _ => Value::Float(number.as_f64().unwrap_or(f64::NAN)),
        }),
        _ => wrong("a number"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const VOICE: &str = r#"{"type": "object", "properties": {
        "stamp": {"type": "object", "properties": {"sec": {"type": "integer"},
                                                    "nanosec": {"type": "integer"}}},
        "rms": {"type": "number"},
        "pitch": {"type": ["number", "null"]},
        "who": {"type": "string"},
        "bands": {"type": "array", "items": {"type": "number"}, "maxItems": 3}}}"#;

    fn field<'v>(definitions: &Definitions, value: &'v Value, name: &str) -> &'v Value {
        let position = (definitions.types[0].fields.iter())
            .position(|field| field.name == name)
            .unwrap();
        let Value::Message(fields) = value else {
            panic!("{value:?}")
        };
        &fields[position]
    }

    #[test]
    fn a_json_schema_becomes_definitions_and_a_payload_their_value() {
        let voice = definitions("rig.Voice", VOICE.as_bytes()).unwrap();
        let root = voice.root();
        assert_eq!(root.name, "rig.Voice");
        let bands = root.fields.iter().find(|f| f.name == "bands").unwrap();
        assert_eq!(
            (bands.field_type, bands.multiplicity),
            (
                FieldType::Primitive(Primitive::Float64),
                Multiplicity::Sequence { bound: Some(3) }
            )
        );
        let payload = br#"{"stamp": {"sec": 12, "nanosec": 5}, "rms": 0.25, "pitch": null,
                           "who": "ann", "bands": [1, 2.5], "extra": true}"#;
        let value = decode(&voice, payload).unwrap();
        assert_eq!(field(&voice, &value, "rms"), &Value::Float(0.25));
        assert_eq!(field(&voice, &value, "pitch"), &Value::Null);
        assert_eq!(field(&voice, &value, "who"), &Value::String("ann".into()));
        assert_eq!(
            field(&voice, &value, "bands"),
            &Value::List(vec![Value::Int(1), Value::Float(2.5)])
        );
        let Value::Message(stamp) = field(&voice, &value, "stamp") else {
            panic!("{value:?}")
        };
        assert!(stamp.contains(&Value::Int(12)) && stamp.contains(&Value::Int(5)));
    }

    #[test]
    fn wrong_payloads_and_schemas_say_what_is_wrong() {
        let voice = definitions("rig.Voice", VOICE.as_bytes()).unwrap();
        let cases: [(&[u8], &str); 4] = [
            (b"[1]", "rig.Voice is not a JSON object"),
            (br#"{"rms": "loud"}"#, "rms: \"loud\" is not a number"),
            (
                br#"{"bands": [1, 2, 3, 4]}"#,
                "bands: 4 elements in an array of at most 3",
            ),
            (b"{\"rms\": 1", "not JSON"),
        ];
        for (payload, expected) in cases {
            let problem = decode(&voice, payload).unwrap_err();
            assert!(problem.starts_with(expected), "{expected}: {problem}");
        }
        let schemas = [
            (
                r#"{"type": "object"}"#,
                "rig.X is not an object with \"properties\"",
            ),
            (
                r##"{"properties": {"a": {"$ref": "#/b"}}}"##,
                "rig.X.a has no \"type\"",
            ),
            (
                r#"{"properties": {"a": {"type": ["number", "string"]}}}"#,
                "rig.X.a: type [\"number\", \"string\"] is not one type",
            ),
            (
                r#"{"properties": {"a": {"type": "array"}}}"#,
                "rig.X.a: an array without",
            ),
        ];
        for (schema, expected) in schemas {
            let problem = definitions("rig.X", schema.as_bytes()).unwrap_err();
            assert!(problem.starts_with(expected), "{expected}: {problem}");
        }
    }
}
