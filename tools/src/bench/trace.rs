//! `mpl bench trace`: what tracing costs the pipeline. Lockstep ticks per second with
//! `run.trace` on and off, in alternating runs of the same invocation (on, off, off, on, ...),
//! without the observers and with the file's observers; the ratio is the figure.

use std::path::Path;

use super::pipeline::{launch, lockstep_args, machine_line, median, NO_OBSERVERS};

/// Runs the comparison: `pairs` runs of each setting per row, `ticks` ticks each.
pub fn run(file: &Path, ticks: u64, pairs: usize) -> anyhow::Result<i32> {
    println!("| observers | run.trace | ticks | ticks/s per run | median ticks/s | on / off |");
    println!("|---|---|---|---|---|---|");
    let mut machine = None;
    let rows: [(&str, Vec<String>); 2] = [
        ("none", NO_OBSERVERS.iter().map(|s| s.to_string()).collect()),
        ("recorder + logger (lossless)", Vec::new()),
    ];
    let mut ratios = Vec::new();
    for (label, extra) in &rows {
        let (mut on, mut off) = (Vec::new(), Vec::new());
        for i in 0..pairs.max(1) {
            // Alternate which goes first, so that a drift of the machine favours neither.
            let order = if i % 2 == 0 {
                [true, false]
            } else {
                [false, true]
            };
            for trace in order {
                let mut args = lockstep_args(ticks, format!("run.trace={trace}"));
                args.extend(extra.iter().cloned());
                let r = launch(file, &args)?;
                machine.get_or_insert_with(|| machine_line(&r.latency));
                let rate = r.summary["ticks_per_s"].as_f64().unwrap_or(f64::NAN);
                match trace {
                    true => on.push(rate),
                    false => off.push(rate),
                }
            }
        }
        let text = |v: &[f64]| {
            v.iter()
                .map(|r| format!("{r:.0}"))
                .collect::<Vec<_>>()
                .join(" / ")
        };
        let (on_text, off_text) = (text(&on), text(&off));
        let (m_on, m_off) = (median(&mut on), median(&mut off));
        let ratio = m_on / m_off;
        println!("| {label} | false | {ticks} | {off_text} | {m_off:.0} | |");
        println!("| {label} | true | {ticks} | {on_text} | {m_on:.0} | {ratio:.2} |");
        ratios.push((label.to_string(), ratio));
    }
    println!();
    for (label, ratio) in ratios {
        println!("observers {label}: tracing on runs at {ratio:.2}x the rate of tracing off (target ≥ 0.95x)");
    }
    println!("{}", machine.unwrap_or_default());
    Ok(0)
}
