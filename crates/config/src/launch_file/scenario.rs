//! `[scenario]`: the team, the site it searches and its route.
//!
//! ```toml
//! [scenario]
//! robots = 5
//! site = { seed = 0 }          # a generated 400 m x 400 m earthquake site
//! # site = "scenes/foo.json"   # or a scene file (relative to the launch file)
//! # site = { open = true }     # or open terrain without obstacles or targets
//! ```

use std::path::Path;
use std::sync::Arc;

use mpl_physics::Site;
use serde::Deserialize;
use toml::Spanned;

use super::ConfigError;

/// `[scenario]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSection {
    /// Team size N (1..=1024).
    #[serde(default = "default_robots")]
    pub robots: Spanned<u32>,
    /// The site: a scene file path, `{ seed = S }` (generated) or `{ open = true }`.
    #[serde(default)]
    pub site: Option<Spanned<toml::Value>>,
    /// Centre of the start formation `[x, y, z]`, m (default: the site's start area).
    #[serde(default)]
    pub start: Option<Spanned<[f64; 3]>>,
    /// Start grid spacing, m.
    #[serde(default = "default_spacing")]
    pub spacing: Spanned<f64>,
    /// Waypoints `[[x, y, z], ...]`, m (default: the site's targets, nearest first).
    #[serde(default = "no_waypoints")]
    pub waypoints: Spanned<Vec<[f64; 3]>>,
}

impl Default for ScenarioSection {
    fn default() -> Self {
        Self {
            robots: default_robots(),
            site: None,
            start: None,
            spacing: default_spacing(),
            waypoints: no_waypoints(),
        }
    }
}

fn no_waypoints() -> Spanned<Vec<[f64; 3]>> {
    Spanned::new(0..0, Vec::new())
}

fn default_robots() -> Spanned<u32> {
    Spanned::new(0..0, 5)
}
fn default_spacing() -> Spanned<f64> {
    Spanned::new(0..0, 4.0)
}

/// Seed of the generated site when `scenario.site` is not given.
pub const DEFAULT_SITE_SEED: u64 = 0;
/// Start of the formation in open terrain when `scenario.start` is not given, m.
pub const OPEN_START: [f64; 3] = [20.0, 20.0, 10.0];

const ALLOWED: &str =
    "allowed: a scene file path (\"scenes/site.json\"), { seed = N } (generated) or { open = true }";

/// The site `[scenario]` names: generated, loaded (relative paths against `base`) or open
/// terrain; a given `start` must lie in its domain and outside every obstacle.
pub fn resolve_site(
    path: &Path,
    text: &str,
    s: &ScenarioSection,
    base: &Path,
) -> Result<Arc<Site>, ConfigError> {
    let err = |span: std::ops::Range<usize>, field: &str, msg: String| {
        ConfigError::at(path, text, span, field, msg)
    };
    let site = match &s.site {
        None => mpl_physics::site::generate(DEFAULT_SITE_SEED),
        Some(v) => {
            let span = v.span();
            match v.get_ref() {
                toml::Value::String(file) => Site::load(&base.join(file))
                    .map_err(|e| err(span, "scenario.site", e.to_string()))?,
                toml::Value::Table(t) => {
                    if let Some(k) = t.keys().find(|k| *k != "seed" && *k != "open") {
                        return Err(err(
                            span,
                            "scenario.site",
                            format!("unknown key `{k}`; {ALLOWED}"),
                        ));
                    }
                    match (t.get("seed"), t.get("open")) {
                        (Some(toml::Value::Integer(n)), None) if *n >= 0 => {
                            mpl_physics::site::generate(*n as u64)
                        }
                        (None, Some(toml::Value::Boolean(true))) => {
                            let start = s.start.as_ref().map_or(OPEN_START, |p| *p.get_ref());
                            Site::open(mpl_physics::site::generate::SIZE, start)
                        }
                        _ => {
                            return Err(err(
                                span,
                                "scenario.site",
                                format!(
                                    "{} is not allowed; {ALLOWED} (seed a non-negative integer)",
                                    v.get_ref()
                                ),
                            ))
                        }
                    }
                }
                other => {
                    return Err(err(
                        span,
                        "scenario.site",
                        format!("{other} is not allowed; {ALLOWED}"),
                    ))
                }
            }
        }
    };
    if let Some(start) = &s.start {
        let p = *start.get_ref();
        if !p.iter().all(|v| v.is_finite()) || !site.domain.contains(p) {
            return Err(err(
                start.span(),
                "scenario.start",
                format!(
                    "{p:?} lies outside the site; allowed: inside {:?}..{:?}",
                    site.domain.lower, site.domain.upper
                ),
            ));
        }
        if let Some(i) = site
            .boxes
            .iter()
            .position(|b| mpl_physics::site::inside_box(b, p))
        {
            return Err(err(
                start.span(),
                "scenario.start",
                format!("{p:?} lies inside obstacle boxes[{i}] of the site; allowed: free space"),
            ));
        }
    }
    check_waypoints(path, text, s, &site)?;
    Ok(Arc::new(site))
}

/// Every given waypoint is finite and inside the site's domain.
fn check_waypoints(
    path: &Path,
    text: &str,
    s: &ScenarioSection,
    site: &Site,
) -> Result<(), ConfigError> {
    let (lower, upper) = (site.domain.lower, site.domain.upper);
    match s
        .waypoints
        .get_ref()
        .iter()
        .position(|w| !site.domain.contains(*w))
    {
        Some(i) => Err(ConfigError::at(
            path,
            text,
            s.waypoints.span(),
            &format!("scenario.waypoints[{i}]"),
            format!(
                "{:?} lies outside the site; allowed: finite, inside {lower:?}..{upper:?}",
                s.waypoints.get_ref()[i]
            ),
        )),
        None => Ok(()),
    }
}

impl ScenarioSection {
    /// Centre of the start formation: `start` when given, else the site's start area.
    pub fn start_of(&self, site: &Site) -> [f64; 3] {
        self.start
            .as_ref()
            .map_or(site.start.center, |p| *p.get_ref())
    }

    /// The route the flock follows: `waypoints` when given, else the site's targets in
    /// nearest-first order from the start, at the start altitude.
    pub fn route(&self, site: &Site) -> Vec<[f64; 3]> {
        if !self.waypoints.get_ref().is_empty() {
            return self.waypoints.get_ref().clone();
        }
        let start = self.start_of(site);
        mpl_physics::site::nearest_first(&site.targets, start)
            .into_iter()
            .map(|t| [t[0], t[1], start[2]])
            .collect()
    }
}
