//! The percentile figure: latency against percentile (log scales, 0 % to 99.99 %), one panel
//! per group of hops ([`super::panels`]), at most six curves in distinct colours, the legend
//! in a column to the right of each panel.

use std::path::Path;

use anyhow::{anyhow, bail, Context};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::Value;

use mpl_runtime::latency::table::{human_ns, Row};

use super::panels::{self, Panel, MAX_CURVES};
use super::Hop;

/// Tableau 10 (matplotlib's `tab10`, its hex codes), well separated on white; a panel uses
/// its first colours.
const PALETTE: [u32; 10] = [
    0x1f77b4, 0xff7f0e, 0x2ca02c, 0xd62728, 0x9467bd, 0x8c564b, 0xe377c2, 0x7f7f7f, 0xbcbd22,
    0x17becf,
];
const _: () = assert!(MAX_CURVES <= PALETTE.len());

/// The `i`th colour of the palette.
fn colour(i: usize) -> RGBColor {
    let c = PALETTE[i % PALETTE.len()];
    RGBColor((c >> 16) as u8, (c >> 8) as u8, c as u8)
}

/// Figure width, the legend column's width, one panel's height and the title band's, px.
const WIDTH: u32 = 1500;
const LEGEND_W: u32 = 380;
const PANEL_H: u32 = 330;
const TITLE_H: u32 = 70;

/// Percentile label of an x value.
fn label(x: f64) -> String {
    let q = 100.0 * (1.0 - 10f64.powf(-x));
    if q < 99.0 {
        format!("{q:.0}%")
    } else {
        format!("{q}%")
    }
}

/// A latency axis label: `us` microseconds in ns, µs, ms or s; blank between 1, 2 and 5 of
/// a decade (a log axis of one decade has a grid line at every digit).
fn duration_label(us: f64) -> String {
    let digit = us / 10f64.powf(us.log10().floor());
    if ![1.0, 2.0, 5.0, 10.0]
        .iter()
        .any(|d| (digit - d).abs() < 1e-6)
    {
        return String::new();
    }
    let (v, unit) = match us {
        u if u >= 1e6 => (u / 1e6, "s"),
        u if u >= 1e3 => (u / 1e3, "ms"),
        u if u >= 1.0 => (u, "µs"),
        u => (u * 1e3, "ns"),
    };
    match (v - v.round()).abs() < 1e-6 * v {
        true => format!("{v:.0} {unit}"),
        false => format!("{v:.1} {unit}"),
    }
}

/// Latency in µs at evenly spaced x = log10(1 / (1 - q)) (90 % is 1, 99 % is 2, ...).
fn curve(h: &Hop) -> Vec<(f64, f64)> {
    (0..=400)
        .map(|i| {
            let x = i as f64 * 4.0 / 400.0;
            let q = 1.0 - 10f64.powf(-x);
            let v = h.histogram.value_at_quantile(q.min(1.0)).max(1);
            (x, v as f64 / 1e3)
        })
        .collect()
}

/// A curve's legend entry: what it is, then its p99 and sample count.
fn legend_text(r: &Row) -> (String, String) {
    (
        format!("{} {} → {}", r.topic, r.publisher, r.subscriber),
        match r.p.count {
            1 => format!("one sample: {}", human_ns(r.p.p99_ns)),
            n => format!("p99 {}, {n} samples", human_ns(r.p.p99_ns)),
        },
    )
}

/// Draws the figure of `hops` (of the run in `run_dir`, described by `doc`) to `out` (PNG).
/// Returns notes for the reader: rows of kinds it does not draw, services it could not
/// classify.
pub fn percentiles_png(
    hops: &[Hop],
    doc: &Value,
    run_dir: &Path,
    out: &Path,
) -> anyhow::Result<Vec<String>> {
    let rows: Vec<&Row> = hops.iter().map(|h| &h.row).collect();
    let (observers, note) = panels::observers(run_dir, &rows);
    let layout = panels::layout(&rows, &observers);
    let mut notes: Vec<String> = note.into_iter().collect();
    if !layout.not_drawn.is_empty() {
        let mut kinds: Vec<&str> = layout.not_drawn.iter().map(|&i| &*rows[i].kind).collect();
        kinds.sort();
        kinds.dedup();
        notes.push(format!(
            "{} rows of kind {} are not drawn (the figure draws hop and end_to_end; transport and queue wait are columns of the table)",
            layout.not_drawn.len(),
            kinds.join(", ")
        ));
    }
    if layout.panels.is_empty() {
        bail!("no hop or end_to_end latency to plot");
    }
    mpl_eval::font::register_font()?;
    // Drawn into a scratch file, then written whole (a reader never sees half a PNG).
    let scratch = tempfile::Builder::new()
        .prefix("mpl-latency-")
        .suffix(".png")
        .tempfile()
        .context("cannot create a scratch file for the figure")?;
    draw(hops, &layout, &title(doc, &notes), scratch.path())
        .with_context(|| format!("drawing {}", out.display()))?;
    let png = std::fs::read(scratch.path()).context("reading the drawn figure back")?;
    mpl_files::write_atomic(out, &png)
        .with_context(|| format!("cannot write {}", out.display()))?;
    Ok(notes)
}

/// The figure's title (run, mode, wakeup, robots) and subtitle (how to read it, `notes`).
fn title(doc: &Value, notes: &[String]) -> (String, String) {
    let title = format!(
        "latency of run {}: {} mode, {} wakeup, {} robots",
        doc["run_id"].as_str().unwrap_or("?"),
        doc["mode"].as_str().unwrap_or("?"),
        doc["wakeup"].as_str().unwrap_or("?"),
        doc["robots"]
    );
    let mut subtitle = "each curve: latency at each percentile of its messages; \
                        legend largest p99 first"
        .to_string();
    for n in notes {
        subtitle.push_str("; ");
        subtitle.push_str(n);
    }
    (title, subtitle)
}

/// Draws the panels of `layout` under `(title, subtitle)` into the PNG `path`.
fn draw(
    hops: &[Hop],
    layout: &panels::Layout,
    (title, subtitle): &(String, String),
    path: &Path,
) -> anyhow::Result<()> {
    let err = |e: &dyn std::fmt::Debug| anyhow!("{e:?}");
    let height = TITLE_H + PANEL_H * layout.panels.len() as u32;
    let root = BitMapBackend::new(path, (WIDTH, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let (top, body) = root.split_vertically(TITLE_H);
    let title_font = ("sans-serif", 24).into_font().color(&BLACK);
    top.draw_text(title, &title_font, (16, 10))
        .map_err(|e| err(&e))?;
    let subtitle_font = ("sans-serif", 15).into_font().color(&BLACK.mix(0.7));
    top.draw_text(subtitle, &subtitle_font, (16, 42))
        .map_err(|e| err(&e))?;
    let areas = body.split_evenly((layout.panels.len(), 1));
    for (area, panel) in areas.iter().zip(&layout.panels) {
        let chosen: Vec<&Hop> = panel.rows.iter().map(|&i| &hops[i]).collect();
        draw_panel(area, panel, &chosen)?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// Draws one panel: its chart on the left, its legend in a column on the right.
fn draw_panel(
    area: &DrawingArea<BitMapBackend, Shift>,
    panel: &Panel,
    hops: &[&Hop],
) -> anyhow::Result<()> {
    let err = |e: &dyn std::fmt::Debug| anyhow!("{e:?}");
    let (chart_area, legend_area) = area.split_horizontally(WIDTH - LEGEND_W);
    let curves: Vec<Vec<(f64, f64)>> = hops.iter().map(|h| curve(h)).collect();
    let lo = curves
        .iter()
        .flatten()
        .map(|p| p.1)
        .fold(f64::MAX, f64::min);
    let hi = curves.iter().flatten().map(|p| p.1).fold(0.0, f64::max);
    if !(lo > 0.0 && hi >= lo) {
        bail!("no positive latency to plot");
    }
    // Whole decades, at least two: the log axis then has its labels and grid lines at powers
    // of ten (with one decade it crowds a line at every digit).
    let hi = 10f64.powf((hi * 1.25).log10().ceil());
    let lo = 10f64.powf((lo * 0.8).log10().floor()).min(hi / 100.0);
    let mut chart = ChartBuilder::on(&chart_area)
        .caption(panel.title(), ("sans-serif", 19))
        .margin(10)
        .margin_right(40)
        .x_label_area_size(44)
        .y_label_area_size(76)
        .build_cartesian_2d(0.0..4.0, (lo..hi).log_scale())
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_labels(5)
        .x_label_formatter(&|x| label(*x))
        .y_label_formatter(&|y| duration_label(*y))
        .light_line_style(RGBColor(238, 238, 238))
        .label_style(("sans-serif", 14))
        .x_desc("percentile")
        .y_desc("latency")
        .draw()
        .map_err(|e| err(&e))?;
    for (i, c) in curves.into_iter().enumerate() {
        chart
            .draw_series(LineSeries::new(c, colour(i).stroke_width(2)))
            .map_err(|e| err(&e))?;
    }
    // The legend column, level with the plot's top.
    let name_font = ("sans-serif", 16).into_font().color(&BLACK);
    let stats_font = ("sans-serif", 13).into_font().color(&BLACK.mix(0.65));
    for (i, h) in hops.iter().enumerate() {
        let y = 44 + 40 * i as i32;
        let (name, stats) = legend_text(&h.row);
        legend_area
            .draw(&PathElement::new(
                vec![(4, y + 8), (34, y + 8)],
                colour(i).stroke_width(4),
            ))
            .map_err(|e| err(&e))?;
        legend_area
            .draw_text(&name, &name_font, (42, y))
            .map_err(|e| err(&e))?;
        legend_area
            .draw_text(&stats, &stats_font, (42, y + 18))
            .map_err(|e| err(&e))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_axis_labels() {
        assert_eq!(label(0.0), "0%");
        assert_eq!(label(1.0), "90%");
        assert_eq!(label(2.0), "99%");
        assert!(label(3.0).starts_with("99.9"), "{}", label(3.0));
    }

    #[test]
    fn latency_axis_labels_name_their_unit() {
        assert_eq!(duration_label(0.1), "100 ns");
        assert_eq!(duration_label(10.0), "10 µs");
        assert_eq!(duration_label(1000.0), "1 ms");
        assert_eq!(duration_label(2000.0), "2 ms");
        assert_eq!(duration_label(50_000.0), "50 ms");
        assert_eq!(duration_label(1e6), "1 s");
        assert_eq!(duration_label(3000.0), "");
        assert_eq!(duration_label(0.7), "");
    }
}
