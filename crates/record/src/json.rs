//! Any message as JSON, from the schema's layout description (no per-type code): `mpl echo`
//! prints it and `mpl export` writes it. An array with a count field
//! ([`mpl_schema::layout::Field::count`]) holds only the entries in use, a byte array (a
//! NUL-padded UTF-8 id) is a string, the `reserved` padding fields are left out, every integer
//! is a JSON integer with its exact digits (a `u64` too) and a NaN or infinite number, which
//! JSON has not, is `null` (never in a recording: every recorded message was validated
//! finite). [`crate::json_schema`] describes exactly what [`Shape::Vectors`] gives.

use std::collections::HashMap;

use mpl_schema::layout::Field;
use mpl_schema::{all_types, Ty, TypeLayout};
use serde_json::{Map, Value};

/// Name of the padding fields, never rendered.
pub(crate) const PADDING: &str = "reserved";

/// The keys of a 3-vector in [`Shape::Vectors`].
pub(crate) const AXES: [&str; 3] = ["x", "y", "z"];

/// How arrays of three numbers are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// As in the struct, `[1.0, 2.0, 3.0]` (`mpl echo`).
    Arrays,
    /// As Foxglove's `Vector3`, `{"x": 1.0, "y": 2.0, "z": 3.0}` (`mpl export`): Foxglove's
    /// JSON Schema reader takes no array of arrays (a plan's waypoints, a command's
    /// velocities), and a plot then names `robots[0].pos.x`.
    Vectors,
}

/// One message as JSON.
#[derive(Debug, Clone, PartialEq)]
pub struct Json {
    /// The message.
    pub value: Value,
    /// Numbers in it that were NaN or infinite, written as `null`.
    pub not_finite: u64,
}

/// Whether `t` is a NUL-padded text id (a byte array).
pub(crate) fn is_text(t: &Ty) -> bool {
    matches!(t, Ty::Array(inner, _) if **inner == Ty::U8)
}

/// Whether `t` is a 3-vector of numbers.
pub(crate) fn is_vector(t: &Ty) -> bool {
    matches!(t, Ty::Array(inner, 3) if matches!(**inner, Ty::F64 | Ty::F32))
}

/// The fields of `layout` that are rendered (all but the padding).
pub(crate) fn rendered(layout: &TypeLayout) -> impl Iterator<Item = &Field> {
    layout.fields.iter().filter(|f| f.name != PADDING)
}

/// Renders messages as JSON; holds the schema's layouts, looked up by struct name.
pub struct Renderer {
    types: HashMap<&'static str, TypeLayout>,
    shape: Shape,
}

impl Renderer {
    /// A renderer of every type of the schema.
    pub fn new(shape: Shape) -> Self {
        Self {
            types: all_types().into_iter().map(|t| (t.name, t)).collect(),
            shape,
        }
    }

    /// How it writes 3-vectors.
    pub(crate) fn shape(&self) -> Shape {
        self.shape
    }

    /// The layout of the struct `name` (`State`), if the schema has it.
    pub(crate) fn layout(&self, name: &str) -> Option<&TypeLayout> {
        self.types.get(name)
    }

    /// Renders `bytes` (one value of the struct `name`, e.g. `State`; missing bytes read as
    /// zeros) as a JSON object; `null` for a name the schema does not have.
    pub fn render(&self, name: &str, bytes: &[u8]) -> Json {
        let mut not_finite = 0;
        let value = self.render_struct(name, bytes, &mut not_finite);
        Json { value, not_finite }
    }

    fn size_of(&self, t: &Ty) -> usize {
        match t {
            Ty::F64 | Ty::U64 => 8,
            Ty::F32 | Ty::U32 | Ty::I32 => 4,
            Ty::U8 => 1,
            Ty::Array(inner, n) => self.size_of(inner) * n,
            Ty::Struct(s) => self.types.get(s).map_or(0, |l| l.size),
        }
    }

    fn render_value(
        &self,
        t: &Ty,
        bytes: &[u8],
        at: usize,
        used: Option<usize>,
        not_finite: &mut u64,
    ) -> Value {
        let mut float = |x: f64| match serde_json::Number::from_f64(x) {
            Some(n) => Value::Number(n),
            None => {
                *not_finite += 1;
                Value::Null
            }
        };
        match t {
            Ty::F64 => float(f64::from_le_bytes(read(bytes, at))),
            Ty::F32 => float(f64::from(f32::from_le_bytes(read(bytes, at)))),
            Ty::U64 => Value::from(u64::from_le_bytes(read(bytes, at))),
            Ty::U32 => Value::from(u32::from_le_bytes(read(bytes, at))),
            Ty::I32 => Value::from(i32::from_le_bytes(read(bytes, at))),
            Ty::U8 => Value::from(u8::from_le_bytes(read(bytes, at))),
            Ty::Array(_, n) if is_text(t) => {
                let raw = bytes.get(at..at + n).unwrap_or_default();
                Value::from(String::from_utf8_lossy(mpl_schema::trim_nul(raw)).into_owned())
            }
            Ty::Array(inner, _) if is_vector(t) && self.shape == Shape::Vectors => {
                let step = self.size_of(inner);
                let axes = AXES.iter().enumerate().map(|(i, axis)| {
                    let v = self.render_value(inner, bytes, at + i * step, None, not_finite);
                    (axis.to_string(), v)
                });
                Value::Object(axes.collect())
            }
            Ty::Array(inner, n) => {
                let step = self.size_of(inner);
                let used = used.unwrap_or(*n).min(*n);
                Value::Array(
                    (0..used)
                        .map(|i| self.render_value(inner, bytes, at + i * step, None, not_finite))
                        .collect(),
                )
            }
            Ty::Struct(s) => {
                let inner = bytes.get(at..).unwrap_or_default();
                self.render_struct(s, inner, not_finite)
            }
        }
    }

    fn render_struct(&self, name: &str, bytes: &[u8], not_finite: &mut u64) -> Value {
        let Some(layout) = self.types.get(name) else {
            return Value::Null;
        };
        let mut obj = Map::new();
        for f in rendered(layout) {
            let used = f.count.and_then(|c| {
                let counter = layout.fields.iter().find(|g| g.name == c)?;
                Some(u32::from_le_bytes(read(bytes, counter.offset)) as usize)
            });
            obj.insert(
                f.name.to_string(),
                self.render_value(&f.ty, bytes, f.offset, used, not_finite),
            );
        }
        Value::Object(obj)
    }
}

/// The `N` bytes at `at` (zeros past the end: a short buffer never panics).
fn read<const N: usize>(bytes: &[u8], at: usize) -> [u8; N] {
    bytes
        .get(at..at + N)
        .and_then(|b| b.try_into().ok())
        .unwrap_or([0; N])
}

#[cfg(test)]
mod tests {
    use super::*;
    use mpl_schema::{zeroed_box, Message as _, State};

    fn state_bytes(st: &State) -> &[u8] {
        // SAFETY: State is #[repr(C)] plain data without padding (schema/tests/layout.rs).
        unsafe {
            std::slice::from_raw_parts(
                (st as *const State).cast::<u8>(),
                std::mem::size_of::<State>(),
            )
        }
    }

    #[test]
    fn a_state_renders_its_robots_in_use_with_vectors_exact_integers_and_nan_as_null() {
        let mut st = zeroed_box::<State>();
        st.n_robots = 2;
        st.header_mut().seq = u64::MAX;
        st.robots[1].pos = [1.5, -2.0, 3.25];
        st.robots[2].pos = [9.0; 3];
        st.behaviour[3] = f64::NAN;
        st.features[0] = f64::INFINITY;
        let v = Renderer::new(Shape::Vectors).render("State", state_bytes(&st));
        assert_eq!(v.not_finite, 2);
        let j = &v.value;
        assert_eq!(j["robots"].as_array().unwrap().len(), 2);
        assert_eq!(
            j["robots"][1]["pos"],
            serde_json::json!({"x": 1.5, "y": -2.0, "z": 3.25})
        );
        assert!(j["robots"][1].get("reserved").is_none());
        assert_eq!(j["header"]["seq"].to_string(), u64::MAX.to_string());
        assert_eq!(j["behaviour"][3], Value::Null);
        assert_eq!(j["features"].as_array().unwrap().len(), 20);
        let a = Renderer::new(Shape::Arrays).render("State", state_bytes(&st));
        assert_eq!(
            a.value["robots"][1]["pos"],
            serde_json::json!([1.5, -2.0, 3.25])
        );
        // Cut short (a damaged file): zeros, no panic.
        let short = Renderer::new(Shape::Vectors).render("State", &state_bytes(&st)[..40]);
        assert_eq!(short.value["n_robots"], 0);
        assert_eq!(short.value["robots"], serde_json::json!([]));
        assert_eq!(
            Renderer::new(Shape::Arrays).render("Nothing", &[]).value,
            Value::Null
        );
    }
}
