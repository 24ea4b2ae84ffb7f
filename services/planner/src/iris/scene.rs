//! The IRIS peer's scene JSON (2-D or 3-D): `dimension` (optional), `domain.lower/upper`,
//! `boxes[].center/half_extents/yaw`, `seed`, `options`. Site files (the same format plus
//! `start` and `targets`) load too; those two keys are ignored here.

use serde_json::{Map, Value};

use super::problem::{BoxObstacle, Options, Problem};
use super::IrisError;

/// Keys a scene file may hold at its top level.
const TOP_KEYS: &[&str] = &[
    "dimension",
    "domain",
    "boxes",
    "seed",
    "options",
    "start",
    "targets",
];
/// Keys of `options`.
const OPTION_KEYS: &[&str] = &[
    "relative_termination_threshold",
    "termination_threshold",
    "iteration_limit",
    "keep_seed",
];

fn bad(file: &str, field: &str, message: impl Into<String>) -> IrisError {
    IrisError::Scene {
        file: file.to_string(),
        field: field.to_string(),
        message: message.into(),
    }
}

fn object<'a>(
    file: &str,
    field: &str,
    v: &'a Value,
    keys: &[&str],
) -> Result<&'a Map<String, Value>, IrisError> {
    let map = v.as_object().ok_or_else(|| {
        bad(
            file,
            field,
            format!("expected an object, found {}", kind(v)),
        )
    })?;
    if let Some(k) = map.keys().find(|k| !keys.contains(&k.as_str())) {
        let at = if field.is_empty() {
            k.clone()
        } else {
            format!("{field}.{k}")
        };
        return Err(bad(
            file,
            &at,
            format!("unknown key; allowed: {}", keys.join(", ")),
        ));
    }
    Ok(map)
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

fn required<'a>(
    file: &str,
    field: &str,
    map: &'a Map<String, Value>,
    key: &str,
) -> Result<&'a Value, IrisError> {
    map.get(key).ok_or_else(|| {
        let at = if field.is_empty() {
            key.to_string()
        } else {
            format!("{field}.{key}")
        };
        bad(file, &at, "missing (required)")
    })
}

fn number(file: &str, field: &str, v: &Value) -> Result<f64, IrisError> {
    v.as_f64()
        .ok_or_else(|| bad(file, field, format!("expected a number, found {}", kind(v))))
}

fn numbers(file: &str, field: &str, v: &Value) -> Result<Vec<f64>, IrisError> {
    let items = v.as_array().ok_or_else(|| {
        bad(
            file,
            field,
            format!("expected an array of 2 or 3 numbers, found {}", kind(v)),
        )
    })?;
    items
        .iter()
        .enumerate()
        .map(|(i, x)| number(file, &format!("{field}[{i}]"), x))
        .collect()
}

impl Problem {
    /// Reads a scene file's text (the IRIS peer's format; `file_name` is only used in error
    /// messages), validates it and returns the problem with the file's `options` (defaults
    /// for the keys it omits).
    pub fn from_scene_json(text: &str, file_name: &str) -> Result<(Problem, Options), IrisError> {
        let f = file_name;
        let root: Value = serde_json::from_str(text).map_err(|e| {
            bad(
                f,
                "",
                format!("line {} column {}: {e}", e.line(), e.column()),
            )
        })?;
        let top = object(f, "", &root, TOP_KEYS)?;
        let domain = object(
            f,
            "domain",
            required(f, "", top, "domain")?,
            &["lower", "upper"],
        )?;
        let lower = numbers(f, "domain.lower", required(f, "domain", domain, "lower")?)?;
        let upper = numbers(f, "domain.upper", required(f, "domain", domain, "upper")?)?;
        if let Some(dv) = top.get("dimension") {
            let dim = dv.as_u64().filter(|d| *d == 2 || *d == 3).ok_or_else(|| {
                bad(
                    f,
                    "dimension",
                    format!("{dv} is not allowed; allowed: 2 or 3"),
                )
            })?;
            if lower.len() as u64 != dim {
                return Err(bad(
                    f,
                    "domain.lower",
                    format!(
                        "{} numbers given; allowed: {dim} (the file's dimension)",
                        lower.len()
                    ),
                ));
            }
        }
        let boxes_v = required(f, "", top, "boxes")?;
        let items = boxes_v.as_array().ok_or_else(|| {
            bad(
                f,
                "boxes",
                format!("expected an array of boxes, found {}", kind(boxes_v)),
            )
        })?;
        let mut boxes = Vec::with_capacity(items.len());
        for (i, item) in items.iter().enumerate() {
            let at = format!("boxes[{i}]");
            let b = object(f, &at, item, &["center", "half_extents", "yaw"])?;
            let center = numbers(f, &format!("{at}.center"), required(f, &at, b, "center")?)?;
            let half_extents = numbers(
                f,
                &format!("{at}.half_extents"),
                required(f, &at, b, "half_extents")?,
            )?;
            let yaw = match b.get("yaw") {
                Some(v) => number(f, &format!("{at}.yaw"), v)?,
                None => 0.0,
            };
            boxes.push(BoxObstacle {
                center,
                half_extents,
                yaw,
            });
        }
        let seed = numbers(f, "seed", required(f, "", top, "seed")?)?;
        let mut options = Options::default();
        if let Some(ov) = top.get("options") {
            let o = object(f, "options", ov, OPTION_KEYS)?;
            if let Some(v) = o.get("relative_termination_threshold") {
                options.relative_termination_threshold =
                    number(f, "options.relative_termination_threshold", v)?;
            }
            if let Some(v) = o.get("termination_threshold") {
                options.termination_threshold = number(f, "options.termination_threshold", v)?;
            }
            if let Some(v) = o.get("iteration_limit") {
                options.iteration_limit = v
                    .as_u64()
                    .and_then(|n| u32::try_from(n).ok())
                    .ok_or_else(|| {
                        bad(
                            f,
                            "options.iteration_limit",
                            format!("{v} is not allowed; allowed: an integer 0..=4294967295"),
                        )
                    })?;
            }
            if let Some(v) = o.get("keep_seed") {
                options.keep_seed = v.as_bool().ok_or_else(|| {
                    bad(
                        f,
                        "options.keep_seed",
                        format!("expected true or false, found {}", kind(v)),
                    )
                })?;
            }
        }
        let problem = Problem {
            lower,
            upper,
            boxes,
            seed,
        };
        let wrap = |e: IrisError| match e {
            IrisError::Invalid { field, problem } => bad(f, &field, problem),
            other => other,
        };
        problem.validate().map_err(wrap)?;
        options.validate().map_err(wrap)?;
        Ok((problem, options))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{"domain": {"lower": [0, 0], "upper": [10, 10]},
        "boxes": [{"center": [5, 5], "half_extents": [1, 2], "yaw": 0.5}],
        "seed": [1, 1], "options": {"iteration_limit": 7}}"#;

    #[test]
    fn a_2d_scene_loads_with_its_options() {
        let (p, o) = Problem::from_scene_json(GOOD, "good.json").unwrap();
        assert_eq!(p.dim(), 2);
        assert_eq!(p.boxes.len(), 1);
        assert_eq!(o.iteration_limit, 7);
        assert_eq!(o.relative_termination_threshold, 0.02);
    }

    fn field_of(text: &str) -> String {
        match Problem::from_scene_json(text, "x.json").unwrap_err() {
            IrisError::Scene { file, field, .. } => {
                assert_eq!(file, "x.json");
                field
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn each_mistake_names_its_field() {
        assert_eq!(field_of("{"), "");
        assert_eq!(
            field_of(&GOOD.replace("\"seed\": [1, 1]", "\"seed\": [5, 5]")),
            "seed"
        );
        assert_eq!(
            field_of(&GOOD.replace("[1, 2]", "[1, -2]")),
            "boxes[0].half_extents[1]"
        );
        assert_eq!(
            field_of(&GOOD.replace("[5, 5]", "[5, 5, 5]")),
            "boxes[0].center"
        );
        assert_eq!(
            field_of(&GOOD.replace("\"yaw\"", "\"roll\"")),
            "boxes[0].roll"
        );
        assert_eq!(
            field_of(&GOOD.replace("7}", "-1}")),
            "options.iteration_limit"
        );
        assert_eq!(
            field_of(&GOOD.replace("{\"domain\"", "{\"dimension\": 3, \"domain\"")),
            "domain.lower"
        );
        assert_eq!(field_of(&GOOD.replace("\"seed\": [1, 1],", "")), "seed");
    }
}
