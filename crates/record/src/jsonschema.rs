//! The JSON Schema (draft 2020-12) of every message as `mpl export` writes it
//! ([`crate::json::Renderer`] with [`Shape::Vectors`]), generated from the schema's layout
//! description like the rendering itself, so a new field appears in both. One schema per
//! message type, nested structs inline (no `$ref`), and only what Foxglove's JSON Schema
//! reader takes: one `type` string per property, no array of arrays.

use mpl_schema::{Ty, TypeLayout};
use serde_json::{json, Map, Value};

use crate::json::{is_text, is_vector, rendered, Renderer, Shape, AXES};

/// The JSON Schema dialect of every schema.
pub const DIALECT: &str = "https://json-schema.org/draft/2020-12/schema";

/// The exported schema's name of a type: its iceoryx2 name with dots, `mpl.State`.
pub fn schema_name(layout: &TypeLayout) -> String {
    layout.type_name.replace("::", ".")
}

/// The JSON Schema of the message struct `name` (`State`); None if the schema has no such
/// type.
pub fn json_schema(name: &str) -> Option<Value> {
    let types = Renderer::new(Shape::Vectors);
    let layout = types.layout(name)?;
    let mut s = struct_schema(&types, layout);
    s["$schema"] = json!(DIALECT);
    s["description"] = json!(format!(
        "{} of the MPL schema {} as written by `mpl export`: an array with a count field holds \
         only the entries in use; a 3-vector is an object {{x, y, z}}; a NUL-padded id is a \
         string; padding fields are left out; integers are exact (a JavaScript reader rounds \
         a u64 above 2^53); a NaN or infinite number would be null (every recorded message \
         was validated finite, so none occurs); header stamps are CLOCK_MONOTONIC ns (the \
         MCAP log and publish times are wall clock)",
        layout.type_name,
        mpl_schema::schema_hash()
    ));
    Some(s)
}

fn struct_schema(types: &Renderer, layout: &TypeLayout) -> Value {
    let mut properties = Map::new();
    for f in rendered(layout) {
        let mut p = value_schema(types, &f.ty);
        if p["type"] == "array" {
            match f.count {
                Some(c) => {
                    let n = &p["maxItems"];
                    p["description"] = json!(format!("the first `{c}` entries (at most {n})"));
                }
                None => p["minItems"] = p["maxItems"].clone(),
            }
        }
        properties.insert(f.name.to_string(), p);
    }
    let required: Vec<&String> = properties.keys().collect();
    json!({
        "title": schema_name(layout),
        "type": "object",
        "properties": properties,
        "required": required,
        "additionalProperties": false,
    })
}

fn integer(min: i64, max: u64) -> Value {
    json!({"type": "integer", "minimum": min, "maximum": max})
}

fn value_schema(types: &Renderer, t: &Ty) -> Value {
    match t {
        Ty::F64 | Ty::F32 => json!({"type": "number"}),
        Ty::U64 => integer(0, u64::MAX),
        Ty::U32 => integer(0, u32::MAX.into()),
        Ty::I32 => integer(i32::MIN.into(), i32::MAX as u64),
        Ty::U8 => integer(0, u8::MAX.into()),
        Ty::Array(_, n) if is_text(t) => json!({
            "type": "string",
            "maxLength": n,
            "description": format!("UTF-8 text of at most {n} bytes"),
        }),
        Ty::Array(inner, _) if is_vector(t) && types.shape() == Shape::Vectors => {
            let axes: Map<String, Value> = AXES
                .iter()
                .map(|a| (a.to_string(), value_schema(types, inner)))
                .collect();
            json!({
                "type": "object",
                "properties": axes,
                "required": AXES,
                "additionalProperties": false,
            })
        }
        // A fixed length or a count: set by the struct's field.
        Ty::Array(inner, n) => json!({
            "type": "array",
            "items": value_schema(types, inner),
            "maxItems": n,
        }),
        Ty::Struct(s) => match types.layout(s) {
            Some(l) => struct_schema(types, l),
            None => json!({}),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mpl_schema::all_types;

    #[test]
    fn the_state_schema_bounds_its_robots_by_n_robots_and_names_the_type_as_foxglove_does() {
        let st = json_schema("State").unwrap();
        assert_eq!(st["$schema"], DIALECT);
        assert_eq!(st["title"], "mpl.State");
        assert_eq!(st["type"], "object");
        assert_eq!(st["additionalProperties"], false);
        let p = &st["properties"];
        // serde_json's maps are sorted: the keys in alphabetical order.
        let keys: Vec<&String> = p.as_object().unwrap().keys().collect();
        assert_eq!(
            keys,
            [
                "behaviour",
                "collision_events",
                "features",
                "header",
                "n_robots",
                "robots",
                "sim_time",
                "targets_visited"
            ]
        );
        assert_eq!(st["required"].as_array().unwrap().len(), keys.len());
        assert_eq!(p["robots"]["type"], "array");
        assert_eq!(p["robots"]["maxItems"], mpl_schema::MAX_ROBOTS);
        assert!(p["robots"].get("minItems").is_none());
        assert_eq!(
            p["robots"]["description"],
            format!(
                "the first `n_robots` entries (at most {})",
                mpl_schema::MAX_ROBOTS
            )
        );
        let robot = &p["robots"]["items"];
        assert_eq!(robot["title"], "mpl.RobotState");
        assert!(robot["properties"].get("reserved").is_none());
        assert_eq!(robot["properties"]["pos"]["type"], "object");
        assert_eq!(
            robot["properties"]["pos"]["required"],
            json!(["x", "y", "z"])
        );
        assert_eq!(robot["properties"]["flags"]["maximum"], u32::MAX);
        assert_eq!(p["features"]["maxItems"], mpl_schema::N_FEATURES);
        assert_eq!(p["features"]["minItems"], mpl_schema::N_FEATURES);
        assert_eq!(p["sim_time"], json!({"type": "number"}));
        let seq = &p["header"]["properties"]["seq"];
        assert_eq!(seq["type"], "integer");
        assert_eq!(seq["maximum"].to_string(), u64::MAX.to_string());
        assert!(json_schema("Nothing").is_none());
    }

    /// What Foxglove's reader takes (packages/mcap-support parseJsonSchema): every property
    /// an object, array, number, integer or string, the items of an array not an array.
    fn foxglove_reads(s: &Value, at: &str) {
        assert_eq!(s["type"], "object", "{at}");
        for (name, p) in s["properties"].as_object().unwrap() {
            let at = format!("{at}.{name}");
            match p["type"].as_str() {
                Some("object") => foxglove_reads(p, &at),
                Some("array") => match p["items"]["type"].as_str() {
                    Some("object") => foxglove_reads(&p["items"], &at),
                    Some("number" | "integer" | "string") => {}
                    other => panic!("{at}: items of type {other:?}"),
                },
                Some("number" | "integer" | "string") => {}
                other => panic!("{at}: type {other:?}"),
            }
        }
    }

    #[test]
    fn every_message_schema_is_one_foxglove_reads() {
        for topic in mpl_schema::Topic::ALL {
            let s = json_schema(topic.message_name()).unwrap();
            foxglove_reads(&s, topic.name());
        }
        let s = json_schema("Scene").unwrap();
        assert_eq!(s["properties"]["bounds"]["minItems"], 4);
        assert!(s["properties"]["obstacles"].get("minItems").is_none());
        let types: Vec<String> = all_types().iter().map(schema_name).collect();
        assert!(types
            .iter()
            .all(|t| t.starts_with("mpl.") && !t.contains(':')));
    }
}
