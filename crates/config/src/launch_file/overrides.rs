//! `--set section.key=value` overrides, applied to the document before parsing so that the
//! run directory keeps the launch file exactly as used.

use std::path::Path;

use toml_edit::{DocumentMut, Item, TableLike, Value};

use super::ConfigError;

/// Applies every override to `text`; values are TOML (`5`, `"x"`, `[1, 2]`), bare words are
/// read as strings.
pub fn apply(path: &Path, text: &str, overrides: &[String]) -> Result<String, ConfigError> {
    if overrides.is_empty() {
        return Ok(text.to_string());
    }
    let bad = |msg: String| ConfigError {
        path: path.to_path_buf(),
        line: 0,
        col: 0,
        field: "--set".into(),
        message: msg,
        snippet: None,
    };
    let mut doc: DocumentMut = text.parse().map_err(|e: toml_edit::TomlError| {
        let span = e.span().unwrap_or(0..0);
        ConfigError::at(path, text, span, "", e.message().to_string())
    })?;
    for o in overrides {
        let (key, raw) = o
            .split_once('=')
            .ok_or_else(|| bad(format!("'{o}' is not of the form section.key=value")))?;
        let parts: Vec<&str> = key.trim().split('.').collect();
        if parts.iter().any(|p| p.is_empty()) {
            return Err(bad(format!("'{key}' is not a dotted key like run.ticks")));
        }
        let value: Value = raw
            .trim()
            .parse()
            .unwrap_or_else(|_| Value::from(raw.trim()));
        // Into tables and inline tables (`sample = { index = 1 }`) alike; a missing one is made
        // of the kind that its parent can hold.
        let mut table: &mut dyn TableLike = doc.as_table_mut();
        let mut inline = false;
        for p in &parts[..parts.len() - 1] {
            if table.get(p).is_none() {
                table.insert(
                    p,
                    if inline {
                        Item::Value(Value::InlineTable(Default::default()))
                    } else {
                        Item::Table(toml_edit::Table::new())
                    },
                );
            }
            let item = table.get_mut(p).expect("inserted above");
            inline |= item.is_inline_table();
            table = item
                .as_table_like_mut()
                .ok_or_else(|| bad(format!("'{p}' in '{key}' is not a table")))?;
        }
        table.insert(parts[parts.len() - 1], Item::Value(value));
    }
    Ok(doc.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sets_nested_keys_and_keeps_the_rest() {
        let out = apply(
            Path::new("x.toml"),
            "name = \"a\"\n[run]\nticks = 5\n",
            &["run.ticks=7".into(), "run.mode=realtime".into()],
        )
        .unwrap();
        assert!(
            out.contains("ticks = 7")
                && out.contains("mode = \"realtime\"")
                && out.contains("name = \"a\""),
            "{out}"
        );
        assert!(apply(Path::new("x.toml"), "", &["nokey".into()]).is_err());
        assert!(apply(
            Path::new("x.toml"),
            "[run]\nticks = 5\n",
            &["run.ticks.x=1".into()]
        )
        .is_err());
    }

    #[test]
    fn sets_a_key_of_an_inline_table_and_makes_missing_ones() {
        let text = "[oracle]\nsample = { seed = 2, index = 1 }\n";
        let out = apply(
            Path::new("x.toml"),
            text,
            &[
                "oracle.sample.index=3".into(),
                "oracle.sample.deep.x=1".into(),
            ],
        )
        .unwrap();
        let v: toml::Value = toml::from_str(&out).unwrap();
        assert_eq!(
            v["oracle"]["sample"]["index"].as_integer(),
            Some(3),
            "{out}"
        );
        assert_eq!(v["oracle"]["sample"]["seed"].as_integer(), Some(2), "{out}");
        assert_eq!(
            v["oracle"]["sample"]["deep"]["x"].as_integer(),
            Some(1),
            "{out}"
        );
        let out = apply(Path::new("x.toml"), "", &["oracle.sample.index=3".into()]).unwrap();
        let v: toml::Value = toml::from_str(&out).unwrap();
        assert_eq!(
            v["oracle"]["sample"]["index"].as_integer(),
            Some(3),
            "{out}"
        );
    }
}
