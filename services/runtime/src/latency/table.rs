//! The latency table: p50, p90, p99, p99.9, max and count of each hop (pure; no I/O).

use hdrhistogram::Histogram;

/// Summary figures of one histogram, in nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Percentiles {
    /// Samples recorded.
    pub count: u64,
    /// Median.
    pub p50_ns: u64,
    /// 90th percentile.
    pub p90_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p999_ns: u64,
    /// Largest sample (to the histogram's resolution).
    pub max_ns: u64,
    /// Mean.
    pub mean_ns: f64,
}

impl Percentiles {
    /// The figures of `h`; `None` when it holds no sample.
    pub fn of(h: &Histogram<u64>) -> Option<Self> {
        if h.is_empty() {
            return None;
        }
        Some(Self {
            count: h.len(),
            p50_ns: h.value_at_quantile(0.50),
            p90_ns: h.value_at_quantile(0.90),
            p99_ns: h.value_at_quantile(0.99),
            p999_ns: h.value_at_quantile(0.999),
            max_ns: h.highest_equivalent(h.max()),
            mean_ns: h.mean(),
        })
    }
}

/// One row of the table: which hop, and its figures.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// `hop` (publish to receive) or `end_to_end` (state published to this message received).
    pub kind: String,
    /// Topic name.
    pub topic: String,
    /// Publishing service.
    pub publisher: String,
    /// Receiving service.
    pub subscriber: String,
    /// The figures.
    pub p: Percentiles,
}

/// The headings of [`Row::key_cells`].
pub const KEY_HEAD: [&str; 5] = ["kind", "topic", "publisher", "subscriber", "count"];

impl Row {
    /// The row's first cells: kind, topic, publisher, subscriber and count.
    pub fn key_cells(&self) -> Vec<String> {
        vec![
            self.kind.clone(),
            self.topic.clone(),
            self.publisher.clone(),
            self.subscriber.clone(),
            self.p.count.to_string(),
        ]
    }
}

/// Formats nanoseconds for people: ns below 1 µs, µs below 10 ms, ms above.
pub fn human_ns(ns: u64) -> String {
    match ns {
        n if n < 1_000 => format!("{n} ns"),
        n if n < 10_000_000 => format!("{:.1} µs", n as f64 / 1e3),
        n => format!("{:.2} ms", n as f64 / 1e6),
    }
}

/// The table as aligned text, one line per row, with a header line.
pub fn render(rows: &[Row]) -> String {
    let head = [
        KEY_HEAD[0],
        KEY_HEAD[1],
        KEY_HEAD[2],
        KEY_HEAD[3],
        KEY_HEAD[4],
        "p50",
        "p90",
        "p99",
        "p99.9",
        "max",
    ];
    let mut lines: Vec<Vec<String>> = vec![head.iter().map(|s| s.to_string()).collect()];
    for r in rows {
        let mut l = r.key_cells();
        l.extend([
            human_ns(r.p.p50_ns),
            human_ns(r.p.p90_ns),
            human_ns(r.p.p99_ns),
            human_ns(r.p.p999_ns),
            human_ns(r.p.max_ns),
        ]);
        lines.push(l);
    }
    align(&lines, 4)
}

/// Lines of cells as aligned columns, two spaces apart: the first `left` columns aligned
/// left, the others right (numbers).
pub fn align(lines: &[Vec<String>], left: usize) -> String {
    let cols = lines.iter().map(Vec::len).max().unwrap_or(0);
    let widths: Vec<usize> = (0..cols)
        .map(|c| {
            lines
                .iter()
                .filter_map(|l| l.get(c))
                .map(|cell| cell.chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut out = String::new();
    for l in lines {
        let cells: Vec<String> = l
            .iter()
            .zip(&widths)
            .enumerate()
            .map(|(i, (cell, w))| {
                let pad = " ".repeat(w - cell.chars().count());
                if i < left {
                    format!("{cell}{pad}")
                } else {
                    format!("{pad}{cell}")
                }
            })
            .collect();
        out.push_str(cells.join("  ").trim_end());
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::latency::histogram::new_histogram;

    #[test]
    fn percentiles_of_uniform_samples() {
        let mut h = new_histogram();
        // 1..=1000 µs, one sample each.
        for us in 1..=1000u64 {
            h.record(us * 1_000).unwrap();
        }
        let p = Percentiles::of(&h).unwrap();
        assert_eq!(p.count, 1000);
        let near = |got: u64, want: u64| (got as f64 - want as f64).abs() <= want as f64 * 0.002;
        assert!(near(p.p50_ns, 500_000), "{}", p.p50_ns);
        assert!(near(p.p90_ns, 900_000), "{}", p.p90_ns);
        assert!(near(p.p99_ns, 990_000), "{}", p.p99_ns);
        assert!(near(p.p999_ns, 999_000), "{}", p.p999_ns);
        assert!(near(p.max_ns, 1_000_000), "{}", p.max_ns);
        assert!(p.p50_ns <= p.p90_ns && p.p90_ns <= p.p99_ns && p.p99_ns <= p.p999_ns);
        assert!(p.p999_ns <= p.max_ns);
    }

    #[test]
    fn an_outlier_shows_in_max_and_p999_only() {
        let mut h = new_histogram();
        for _ in 0..9_999 {
            h.record(10_000).unwrap();
        }
        h.record(50_000_000).unwrap();
        let p = Percentiles::of(&h).unwrap();
        assert!(p.p99_ns < 10_100);
        assert!(p.max_ns >= 50_000_000);
    }

    #[test]
    fn empty_histogram_has_no_row() {
        assert!(Percentiles::of(&new_histogram()).is_none());
    }

    #[test]
    fn rendered_table_has_one_line_per_row_and_human_units() {
        let mut h = new_histogram();
        h.record(1_500).unwrap();
        let row = Row {
            kind: "hop".into(),
            topic: "state".into(),
            publisher: "physics".into(),
            subscriber: "flocking".into(),
            p: Percentiles::of(&h).unwrap(),
        };
        let text = render(&[row.clone(), row]);
        assert_eq!(text.lines().count(), 3);
        assert!(text.contains("1.5 µs"), "{text}");
        assert_eq!(human_ns(999), "999 ns");
        assert_eq!(human_ns(25_000_000), "25.00 ms");
    }
}
