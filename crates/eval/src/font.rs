//! The font of the figures' labels (plotters draws text with a registered TrueType font).

use std::path::Path;

use anyhow::{anyhow, Context};
use plotters::style::FontStyle;

/// Where TrueType fonts are looked for (the labels need one).
const FONT_DIRS: [&str; 2] = ["/usr/share/fonts", "/usr/local/share/fonts"];

fn find_font(dir: &Path, depth: usize) -> Option<std::path::PathBuf> {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .ok()?
        .flatten()
        .map(|e| e.path())
        .collect();
    entries.sort();
    // DejaVu Sans first, any .ttf otherwise.
    if let Some(p) = entries.iter().find(|p| p.ends_with("DejaVuSans.ttf")) {
        return Some(p.clone());
    }
    if let Some(p) = entries
        .iter()
        .find(|p| p.extension().is_some_and(|e| e == "ttf"))
    {
        return Some(p.clone());
    }
    if depth == 0 {
        return None;
    }
    entries
        .iter()
        .filter(|p| p.is_dir())
        .find_map(|p| find_font(p, depth - 1))
}

/// Registers a TrueType font of this machine (DejaVu Sans when there is one) as plotters'
/// `sans-serif`, which the figures' labels use.
pub fn register_font() -> anyhow::Result<()> {
    let path = FONT_DIRS
        .iter()
        .find_map(|d| find_font(Path::new(d), 3))
        .ok_or_else(|| {
            anyhow!(
                "no TrueType font under {} for the plot's labels (install fonts-dejavu-core)",
                FONT_DIRS.join(" or ")
            )
        })?;
    let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
    // plotters keeps registered fonts for the life of the process.
    let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
    plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
        .map_err(|_| anyhow!("{} is not a usable TrueType font", path.display()))
}
