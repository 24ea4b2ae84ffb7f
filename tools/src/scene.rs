//! `mpl scene`: generate earthquake sites, check hand-written scene files, draw a site's top
//! view.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Subcommand;
use mpl_physics::site::{reach, Site, TargetKind};
use plotters::prelude::*;

/// Scene-file commands.
#[derive(Subcommand)]
pub enum SceneCmd {
    /// Generate a 400 m x 400 m earthquake site and write its scene file (atomically).
    Generate {
        /// Generator seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// The scene file to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Check a scene file and summarise it; with --png, draw its top view (buildings grey by
    /// height, rubble brown, victims red, fire spots orange, the start area green).
    Show {
        /// The scene file.
        file: PathBuf,
        /// The PNG to write.
        #[arg(long)]
        png: Option<PathBuf>,
    },
}

/// Runs a scene command; returns the exit code (2 for a bad scene file).
pub fn run(cmd: SceneCmd) -> anyhow::Result<i32> {
    match cmd {
        SceneCmd::Generate { seed, out } => {
            let site = mpl_physics::site::generate(seed);
            site.save(&out)?;
            println!("{}", summary(&site));
            Ok(0)
        }
        SceneCmd::Show { file, png } => {
            let site = match Site::load(&file) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("error: {e}");
                    return Ok(2);
                }
            };
            if let Some(png) = png {
                draw(&site, &png)?;
            }
            println!("{}", summary(&site));
            Ok(0)
        }
    }
}

/// One JSON line: counts, start, reachability.
fn summary(site: &Site) -> serde_json::Value {
    let rubble = site
        .boxes
        .iter()
        .filter(|b| b.top() < mpl_physics::site::generate::HEIGHTS.0)
        .count();
    let count = |k: TargetKind| site.targets.iter().filter(|t| t.kind == k).count();
    let unreachable = reach::unreachable_targets(site);
    serde_json::json!({
        "boxes": site.boxes.len(),
        "buildings": site.boxes.len() - rubble,
        "rubble": rubble,
        "victims": count(TargetKind::Victim),
        "fires": count(TargetKind::Fire),
        "start": site.start.center,
        "start_reachable": unreachable.is_ok(),
        "unreachable_targets": unreachable.unwrap_or_default(),
    })
}

/// Pixels per metre of the top view (less for a site wider than [`MAX_PIXELS`] at this scale).
const SCALE: f64 = 2.0;
/// Widest and highest the top view gets, pixels.
const MAX_PIXELS: f64 = 4000.0;

/// Draws the top view of `site` into the PNG `out` (a private temporary file beside it, then a
/// rename; removed on any error).
pub fn draw(site: &Site, out: &Path) -> anyhow::Result<()> {
    let d = &site.domain;
    let (w, h) = (d.upper[0] - d.lower[0], d.upper[1] - d.lower[1]);
    let scale = SCALE.min(MAX_PIXELS / w.max(h));
    let size = ((w * scale).ceil() as u32, (h * scale).ceil() as u32);
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let tmp = tempfile::Builder::new()
        .suffix(".png")
        .tempfile_in(parent)
        .with_context(|| format!("cannot write beside {}", out.display()))?;
    {
        let root = BitMapBackend::new(tmp.path(), size).into_drawing_area();
        root.fill(&WHITE)?;
        // Image y grows downward; the site's y grows upward.
        let px = |x: f64, y: f64| {
            (
                ((x - d.lower[0]) * scale).round() as i32,
                ((d.upper[1] - y) * scale).round() as i32,
            )
        };
        for b in &site.boxes {
            let corners: Vec<(i32, i32)> = b
                .footprint()
                .corners()
                .iter()
                .map(|c| px(c[0], c[1]))
                .collect();
            let color = if b.top() < mpl_physics::site::generate::HEIGHTS.0 {
                RGBColor(150, 110, 70)
            } else {
                // Taller is darker: 5 m light grey, 40 m near black.
                let t = ((b.top() - 5.0) / 35.0).clamp(0.0, 1.0);
                let g = (200.0 - 160.0 * t) as u8;
                RGBColor(g, g, g)
            };
            root.draw(&Polygon::new(corners, color.filled()))?;
        }
        let s = &site.start;
        root.draw(&Rectangle::new(
            [
                px(
                    s.center[0] - s.half_extents[0],
                    s.center[1] + s.half_extents[1],
                ),
                px(
                    s.center[0] + s.half_extents[0],
                    s.center[1] - s.half_extents[1],
                ),
            ],
            ShapeStyle::from(&GREEN).stroke_width(3),
        ))?;
        for t in &site.targets {
            let color = match t.kind {
                TargetKind::Victim => RED,
                TargetKind::Fire => RGBColor(255, 140, 0),
            };
            root.draw(&Circle::new(px(t.pos[0], t.pos[1]), 6, color.filled()))?;
            // The visit radius around each target.
            root.draw(&Circle::new(
                px(t.pos[0], t.pos[1]),
                (mpl_physics::mission::VISIT_RADIUS * scale) as i32,
                color.stroke_width(1),
            ))?;
        }
        root.present()?;
    }
    tmp.persist(out)
        .map_err(|e| e.error)
        .with_context(|| format!("cannot write {}", out.display()))?;
    Ok(())
}
