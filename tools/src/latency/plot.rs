//! The percentile plot: latency against percentile (log scales, 0 % to 99.99 %), one line
//! per hop, hops above and end-to-end latencies below.

use std::path::Path;

use anyhow::{anyhow, bail};
use plotters::prelude::*;
use serde_json::Value;

use super::Hop;

/// Percentile label of an x value.
fn label(x: f64) -> String {
    let q = 100.0 * (1.0 - 10f64.powf(-x));
    if q < 99.0 {
        format!("{q:.0}%")
    } else {
        format!("{q}%")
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

/// Draws the plot of `hops` to `out` (PNG).
pub fn percentiles_png(hops: &[Hop], doc: &Value, out: &Path) -> anyhow::Result<()> {
    mpl_eval::font::register_font()?;
    let root = BitMapBackend::new(out, (1200, 1000)).into_drawing_area();
    let err = |e: &dyn std::fmt::Debug| anyhow!("drawing {}: {e:?}", out.display());
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let panels = root.split_evenly((2, 1));
    let title = format!(
        "{} mode, {} wakeup, {} robots",
        doc["mode"].as_str().unwrap_or("?"),
        doc["wakeup"].as_str().unwrap_or("?"),
        doc["robots"]
    );
    for (panel, kind) in panels.iter().zip(["hop", "end_to_end"]) {
        let chosen: Vec<&Hop> = hops.iter().filter(|h| h.row.kind == kind).collect();
        if chosen.is_empty() {
            continue;
        }
        let curves: Vec<Vec<(f64, f64)>> = chosen.iter().map(|h| curve(h)).collect();
        let lo = curves
            .iter()
            .flatten()
            .map(|p| p.1)
            .fold(f64::MAX, f64::min);
        let hi = curves.iter().flatten().map(|p| p.1).fold(0.0, f64::max);
        if !(lo > 0.0 && hi >= lo) {
            bail!("no positive latency to plot");
        }
        let caption = match kind {
            "hop" => format!("publish to receive per hop ({title})"),
            _ => format!("end to end: state published to receive ({title})"),
        };
        // At least one decade, so that the log axis has labels.
        let lo = (lo * 0.8).min(10f64.powf(lo.log10().floor()));
        let hi = (hi * 1.25).max(10f64.powf(hi.log10().ceil()));
        let mut chart = ChartBuilder::on(panel)
            .caption(caption, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..4.0, (lo..hi).log_scale())
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_labels(5)
            .x_label_formatter(&|x| label(*x))
            .y_label_formatter(&|y| format!("{y:.0}"))
            .x_desc("percentile")
            .y_desc("latency, µs")
            .draw()
            .map_err(|e| err(&e))?;
        for (i, (h, c)) in chosen.iter().zip(curves).enumerate() {
            let color = Palette99::pick(i).to_rgba();
            let name = format!(
                "{} {} -> {}",
                h.row.topic, h.row.publisher, h.row.subscriber
            );
            chart
                .draw_series(LineSeries::new(c, color.stroke_width(2)))
                .map_err(|e| err(&e))?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .draw()
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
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
}
