//! `[preference]`: the preference H when no learner runs, given by a user type's open-terrain
//! values or as four physical numbers.

use std::path::Path;

use serde::Deserialize;
use toml::Spanned;

use super::ConfigError;

/// The named preference types: the open-terrain preferred values of family v1 per type
/// (peers/meta README, "Resulting per-type, per-situation preferred values": normalised
/// aggressive .30 .71 .79 .19, medium .50 .55 .55 .35, reserved .70 .39 .31 .51), in
/// physical units [inner m, height m, speed m/s, safety m].
pub const NAMED: [(&str, [f64; 4]); 3] = [
    ("aggressive", [2.9, 21.3, 6.95, 0.57]),
    ("medium", [3.5, 16.5, 5.75, 1.05]),
    ("reserved", [4.1, 11.7, 4.55, 1.53]),
];

const NAMES: [&str; 4] = ["inner distance", "height", "speed", "safety distance"];

/// `[preference]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PreferenceSection {
    /// `"aggressive" | "medium" | "reserved"` or `[inner m, height m, speed m/s, safety m]`.
    #[serde(default = "default_fixed")]
    pub fixed: Spanned<toml::Value>,
}

impl Default for PreferenceSection {
    fn default() -> Self {
        Self {
            fixed: default_fixed(),
        }
    }
}

fn default_fixed() -> Spanned<toml::Value> {
    Spanned::new(
        0..0,
        toml::Value::Array(
            [3.5, 10.0, 5.0, 1.5]
                .iter()
                .map(|v| toml::Value::Float(*v))
                .collect(),
        ),
    )
}

fn allowed() -> String {
    let names: Vec<String> = NAMED.iter().map(|(n, _)| format!("\"{n}\"")).collect();
    format!(
        "allowed: {} or [inner m, height m, speed m/s, safety m]",
        names.join(", ")
    )
}

impl PreferenceSection {
    /// The fixed H in physical units, or why it is not one.
    pub fn resolve(&self) -> Result<[f64; 4], String> {
        match self.fixed.get_ref() {
            toml::Value::String(s) => NAMED
                .iter()
                .find(|(n, _)| n == s)
                .map(|(_, v)| *v)
                .ok_or_else(|| format!("\"{s}\" is not a preference type; {}", allowed())),
            toml::Value::Array(a) if a.len() == 4 => {
                let mut out = [0.0; 4];
                for (i, v) in a.iter().enumerate() {
                    out[i] = match v {
                        toml::Value::Float(f) => *f,
                        toml::Value::Integer(k) => *k as f64,
                        other => {
                            return Err(format!(
                                "{} = {other} is not a number; {}",
                                NAMES[i],
                                allowed()
                            ))
                        }
                    };
                }
                let ranges = mpl_flocking::preference::RANGES;
                for i in 0..4 {
                    let (lo, hi) = ranges[i];
                    if !(out[i].is_finite() && out[i] >= lo && out[i] <= hi) {
                        return Err(format!(
                            "{} = {} is out of range; allowed {lo}..={hi}",
                            NAMES[i], out[i]
                        ));
                    }
                }
                Ok(out)
            }
            other => Err(format!("{other} is not a preference; {}", allowed())),
        }
    }

    /// The fixed H in physical units (the default when invalid; [`Self::validate`] refuses
    /// such files).
    pub fn physical(&self) -> [f64; 4] {
        self.resolve().unwrap_or([3.5, 10.0, 5.0, 1.5])
    }

    /// Refuses a `fixed` that is neither a known type nor four numbers in range.
    pub fn validate(&self, path: &Path, text: &str) -> Result<(), ConfigError> {
        self.resolve()
            .map(|_| ())
            .map_err(|m| ConfigError::at(path, text, self.fixed.span(), "preference.fixed", m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn section(text: &str) -> PreferenceSection {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn names_and_numbers() {
        assert_eq!(section("fixed = \"medium\"").physical(), NAMED[1].1);
        assert_eq!(
            section("fixed = [2, 0, 8, 3]").resolve().unwrap(),
            [2.0, 0.0, 8.0, 3.0]
        );
        let e = section("fixed = \"bold\"").resolve().unwrap_err();
        assert!(
            e.contains("\"aggressive\", \"medium\", \"reserved\""),
            "{e}"
        );
        let e = section("fixed = [2, 0, 9, 3]").resolve().unwrap_err();
        assert!(
            e.contains("speed = 9 is out of range; allowed 3..=8"),
            "{e}"
        );
        assert!(section("fixed = [2, 0, 3]").resolve().is_err());
        assert!(section("fixed = 4").resolve().is_err());
        // Every named type lies in the ranges.
        for (n, _) in NAMED {
            assert!(section(&format!("fixed = \"{n}\"")).resolve().is_ok());
        }
    }
}
