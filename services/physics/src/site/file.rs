//! The scene file: the IRIS peer's JSON (`dimension`, `domain`, `boxes`, `seed`, `options`)
//! plus `start` and `targets`, so one file feeds our planner, our physics and Drake's IRIS.
//!
//! ```json
//! {"dimension": 3,
//!  "domain": {"lower": [0, 0, 0], "upper": [400, 400, 50]},
//!  "boxes": [{"center": [18.2, 81.4, 8.0], "half_extents": [11.8, 5.6, 8.0], "yaw": 0.3}],
//!  "seed": [30, 30, 10],
//!  "options": {"relative_termination_threshold": 0.02, "termination_threshold": 0.0,
//!              "iteration_limit": 100},
//!  "start": {"center": [30, 30, 10], "half_extents": [25, 25]},
//!  "targets": [{"pos": [200, 120, 0], "kind": "victim"}, {"pos": [90, 300, 0], "kind": "fire"}]}
//! ```

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::{Domain, IrisOptions, Site, SiteBox, SiteError, StartArea, Target};

/// Why a scene file cannot be used. Every variant names the file.
#[derive(Debug, Error)]
pub enum SceneError {
    /// The file cannot be read or written.
    #[error("{}: {cause}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// The OS error.
        cause: std::io::Error,
    },
    /// Not JSON, or JSON of the wrong shape (a missing or unknown key, a wrong type, a
    /// target kind other than victim or fire).
    #[error("{}:{line}:{column}: {message}", file.display())]
    Json {
        /// The file.
        file: PathBuf,
        /// Line of the problem (1-based).
        line: usize,
        /// Column of the problem (1-based).
        column: usize,
        /// serde_json's description (names the key and the expected values).
        message: String,
    },
    /// Well-formed JSON that breaks a rule of the site.
    #[error("{}: {cause}", file.display())]
    Invalid {
        /// The file.
        file: PathBuf,
        /// The rule broken, with the JSON path of the value.
        cause: SiteError,
    },
}

/// The file's shape (serde).
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    dimension: Option<u32>,
    domain: DomainFile,
    boxes: Vec<SiteBox>,
    seed: Vec<f64>,
    #[serde(default)]
    options: IrisOptions,
    start: StartArea,
    #[serde(default)]
    targets: Vec<Target>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DomainFile {
    lower: Vec<f64>,
    upper: Vec<f64>,
}

fn three(field: &str, v: &[f64]) -> Result<[f64; 3], SiteError> {
    <[f64; 3]>::try_from(v).map_err(|_| SiteError {
        field: field.into(),
        problem: format!(
            "{} values; allowed: exactly 3 (only 3-D scenes are supported)",
            v.len()
        ),
    })
}

impl SceneFile {
    fn into_site(self) -> Result<Site, SiteError> {
        if let Some(d) = self.dimension.filter(|d| *d != 3) {
            return Err(SiteError {
                field: "dimension".into(),
                problem: format!("{d} is not supported; allowed: 3"),
            });
        }
        let lower = three("domain.lower", &self.domain.lower)?;
        let upper = three("domain.upper", &self.domain.upper)?;
        let seed = three("seed", &self.seed)?;
        let site = Site {
            domain: Domain { lower, upper },
            boxes: self.boxes,
            start: self.start,
            targets: self.targets,
            seed,
            options: self.options,
        };
        site.validate()?;
        Ok(site)
    }

    fn of(site: &Site) -> Self {
        Self {
            dimension: Some(3),
            domain: DomainFile {
                lower: site.domain.lower.to_vec(),
                upper: site.domain.upper.to_vec(),
            },
            boxes: site.boxes.clone(),
            seed: site.seed.to_vec(),
            options: site.options,
            start: site.start,
            targets: site.targets.clone(),
        }
    }
}

impl Site {
    /// Parses and validates scene JSON; `file` names it in errors.
    pub fn from_json(file: &Path, text: &str) -> Result<Site, SceneError> {
        let parsed: SceneFile = serde_json::from_str(text).map_err(|e| SceneError::Json {
            file: file.to_path_buf(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        parsed.into_site().map_err(|cause| SceneError::Invalid {
            file: file.to_path_buf(),
            cause,
        })
    }

    /// Reads and validates a scene file.
    pub fn load(file: &Path) -> Result<Site, SceneError> {
        let text =
            mpl_files::read_text_limited(file, mpl_files::SCENE_FILE_LIMIT).map_err(|cause| {
                SceneError::Io {
                    file: file.to_path_buf(),
                    cause,
                }
            })?;
        Self::from_json(file, &text)
    }

    /// The scene JSON of this site (pretty-printed).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(&SceneFile::of(self)).expect("a site always serialises")
    }

    /// Writes the scene file atomically (a temporary file beside it, then a rename).
    pub fn save(&self, file: &Path) -> Result<(), SceneError> {
        let io = |cause| SceneError::Io {
            file: file.to_path_buf(),
            cause,
        };
        mpl_files::write_atomic(file, (self.to_json() + "\n").as_bytes()).map_err(io)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{"dimension": 3,
        "domain": {"lower": [0, 0, 0], "upper": [100, 100, 50]},
        "boxes": [{"center": [60, 60, 5], "half_extents": [5, 5, 5], "yaw": 0.2}],
        "seed": [20, 20, 10],
        "start": {"center": [20, 20, 10], "half_extents": [10, 10]},
        "targets": [{"pos": [80, 80, 0], "kind": "victim"}]}"#;

    fn err(text: &str) -> String {
        Site::from_json(Path::new("s.json"), text)
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn round_trip_is_exact() {
        let s = Site::from_json(Path::new("s.json"), GOOD).unwrap();
        let back = Site::from_json(Path::new("t.json"), &s.to_json()).unwrap();
        assert_eq!(s, back);
        assert_eq!(s.options, IrisOptions::default());
    }

    #[test]
    fn errors_name_file_field_and_allowed_values() {
        let e = err("{\"domain\": ");
        assert!(e.starts_with("s.json:1:"), "{e}");
        let e = err(&GOOD.replace("\"victim\"", "\"smoke\""));
        assert!(
            e.contains("smoke") && e.contains("victim") && e.contains("fire"),
            "{e}"
        );
        let e = err(&GOOD.replace("[5, 5, 5]", "[5, -5, 5]"));
        assert!(
            e.contains("boxes[0].half_extents[1]") && e.contains("> 0"),
            "{e}"
        );
        let e = err(&GOOD.replace("\"center\": [20, 20, 10]", "\"center\": [60, 58, 10]"));
        assert!(e.contains("start") && e.contains("boxes[0]"), "{e}");
        let e = err(&GOOD.replace("[80, 80, 0]", "[180, 80, 0]"));
        assert!(
            e.contains("targets[0].pos") && e.contains("outside the domain"),
            "{e}"
        );
        let e = err(&GOOD.replace("\"lower\": [0, 0, 0]", "\"lower\": [0, 0]"));
        assert!(e.contains("domain.lower") && e.contains("exactly 3"), "{e}");
        let e = err(&GOOD.replace("[100, 100, 50]", "[5000, 100, 50]"));
        assert!(
            e.contains("domain.upper[0]") && e.contains("allowed: at most 4000 m"),
            "{e}"
        );
        let e = err(&GOOD.replace("[100, 100, 50]", "[100, 100, 5000]"));
        assert!(
            e.contains("domain.upper[2]") && e.contains("at most 1000 m"),
            "{e}"
        );
        let e = err(&GOOD.replace("\"lower\": [0, 0, 0]", "\"lower\": [-1e300, 0, 0]"));
        assert!(
            e.contains("domain.lower[0]") && e.contains("1000000"),
            "{e}"
        );
        let e = err(&GOOD.replace("\"seed\"", "\"sed\""));
        assert!(e.contains("sed"), "{e}");
    }

    #[test]
    fn an_error_shows_its_cause_once_in_a_binarys_report() {
        let missing = Site::load(Path::new("/nonexistent/mpl/s.json")).unwrap_err();
        let broken = Site::from_json(
            Path::new("s.json"),
            &GOOD.replace("[5, 5, 5]", "[5, -5, 5]"),
        )
        .unwrap_err();
        for (e, cause) in [
            (missing, "No such file or directory"),
            (broken, "boxes[0].half_extents[1]"),
        ] {
            // anyhow's `{:#}`: the message, then each source after ": ".
            let shown = anyhow_like(&e);
            assert_eq!(shown.matches(cause).count(), 1, "{shown}");
        }
    }

    /// The message and its chain of sources, as anyhow's alternate form prints them.
    fn anyhow_like(e: &SceneError) -> String {
        let mut shown = e.to_string();
        let mut cause = std::error::Error::source(e);
        while let Some(c) = cause {
            shown = format!("{shown}: {c}");
            cause = c.source();
        }
        shown
    }
}
