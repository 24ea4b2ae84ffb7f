//! Renders any message as JSON from the schema's layout description (no per-type code).

use std::collections::HashMap;

use mpl_schema::{all_types, Ty, TypeLayout};
use serde_json::{Map, Value};

/// Arrays whose used length is given by a count field of the same struct.
const COUNTED: [(&str, &str); 8] = [
    ("robots", "n_robots"),
    ("v_desired", "n_robots"),
    ("obstacles", "n_obstacles"),
    ("targets", "n_targets"),
    ("waypoints", "n_waypoints"),
    ("speed_limit", "n_waypoints"),
    ("region_a", "n_faces"),
    ("region_b", "n_faces"),
];

/// Renders `bytes` (one value of the struct `name`) as a JSON object.
pub fn render(name: &str, bytes: &[u8]) -> Value {
    let types: HashMap<&str, TypeLayout> = all_types().into_iter().map(|t| (t.name, t)).collect();
    render_struct(&types, name, bytes)
}

fn read<const N: usize>(bytes: &[u8], at: usize) -> [u8; N] {
    bytes[at..at + N].try_into().unwrap_or([0; N])
}

fn size_of(types: &HashMap<&str, TypeLayout>, t: &Ty) -> usize {
    match t {
        Ty::F64 | Ty::U64 => 8,
        Ty::F32 | Ty::U32 | Ty::I32 => 4,
        Ty::U8 => 1,
        Ty::Array(inner, n) => size_of(types, inner) * n,
        Ty::Struct(s) => types.get(s).map(|l| l.size).unwrap_or(0),
    }
}

fn render_value(
    types: &HashMap<&str, TypeLayout>,
    t: &Ty,
    bytes: &[u8],
    at: usize,
    limit: Option<usize>,
) -> Value {
    match t {
        Ty::F64 => serde_json::Number::from_f64(f64::from_ne_bytes(read(bytes, at)))
            .map(Value::Number)
            .unwrap_or(Value::Null),
        Ty::F32 => serde_json::Number::from_f64(f64::from(f32::from_ne_bytes(read(bytes, at))))
            .map(Value::Number)
            .unwrap_or(Value::Null),
        Ty::U64 => Value::from(u64::from_ne_bytes(read(bytes, at))),
        Ty::U32 => Value::from(u32::from_ne_bytes(read(bytes, at))),
        Ty::I32 => Value::from(i32::from_ne_bytes(read(bytes, at))),
        Ty::U8 => Value::from(bytes[at]),
        Ty::Array(inner, n) if **inner == Ty::U8 => {
            let raw = &bytes[at..at + n];
            Value::from(String::from_utf8_lossy(mpl_schema::trim_nul(raw)).into_owned())
        }
        Ty::Array(inner, n) => {
            let step = size_of(types, inner);
            let used = limit.unwrap_or(*n).min(*n);
            Value::Array(
                (0..used)
                    .map(|i| render_value(types, inner, bytes, at + i * step, None))
                    .collect(),
            )
        }
        Ty::Struct(s) => render_struct(types, s, &bytes[at..at + size_of(types, t)]),
    }
}

fn render_struct(types: &HashMap<&str, TypeLayout>, name: &str, bytes: &[u8]) -> Value {
    let Some(layout) = types.get(name) else {
        return Value::Null;
    };
    let count = |field: &str| -> Option<usize> {
        let (_, counter) = COUNTED.iter().find(|(f, _)| *f == field)?;
        let c = layout.fields.iter().find(|f| f.name == *counter)?;
        Some(u32::from_ne_bytes(read(bytes, c.offset)) as usize)
    };
    let mut obj = Map::new();
    for f in &layout.fields {
        if f.name == "reserved" {
            continue;
        }
        obj.insert(
            f.name.to_string(),
            render_value(types, &f.ty, bytes, f.offset, count(f.name)),
        );
    }
    Value::Object(obj)
}
