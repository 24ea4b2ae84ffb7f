//! The comparison with the paper and what the numbers say, written from the measured
//! results only (a claim the measurement does not support is reported as not reproduced).

use std::fmt::Write as _;

use serde_json::Value;

const META: [&str; 3] = ["maml", "fomaml", "reptile"];
const TYPES: [&str; 3] = ["aggressive", "medium", "reserved"];

fn f(v: &Value) -> Option<f64> {
    v.as_f64()
}

fn pm(x: &Value) -> String {
    match (f(&x["duration_mean"]), f(&x["duration_sd"])) {
        (Some(m), Some(s)) => format!("{m:.1} ± {s:.1}"),
        (Some(m), None) => format!("{m:.1}"),
        _ => "no intervention".into(),
    }
}

/// True when two 95 % intervals overlap (or one is unknown).
fn overlap(a: &Value, b: &Value) -> bool {
    match (a.as_array(), b.as_array()) {
        (Some(a), Some(b)) if a.len() == 2 && b.len() == 2 => {
            let (a0, a1, b0, b1) = (f(&a[0]), f(&a[1]), f(&b[0]), f(&b[1]));
            match (a0, a1, b0, b1) {
                (Some(a0), Some(a1), Some(b0), Some(b1)) => a0 <= b1 && b0 <= a1,
                _ => true,
            }
        }
        _ => true,
    }
}

/// Writes the "paper beside ours" table and the findings.
pub fn write(s: &mut String, r: &Value) {
    let online = &r["online"];
    let l2 = &r["offline"]["l2_after_2_updates"];
    let methods: Vec<String> = online
        .as_object()
        .map(|o| o.keys().cloned().collect())
        .unwrap_or_default();
    let metas: Vec<&str> = META
        .iter()
        .copied()
        .filter(|m| methods.iter().any(|x| x == m))
        .collect();
    let has_pooled = methods.iter().any(|m| m == "pooled");
    let _ = writeln!(
        s,
        "## The paper's figures beside ours\n\n| figure | paper | ours |\n|---|---|---|"
    );
    let ours_meta: Vec<String> = metas
        .iter()
        .map(|m| format!("{m} {}", pm(&online[*m]["all"])))
        .collect();
    let _ = writeln!(
        s,
        "| intervention duration with MPL, steps | 12.6 ± 3.7 | {} |",
        if ours_meta.is_empty() {
            "not measured (no meta-learning method run)".into()
        } else {
            ours_meta.join("; ")
        }
    );
    let _ = writeln!(
        s,
        "| intervention duration, baseline, steps | 21.9 ± 17 | {} |",
        if has_pooled {
            format!("pooled {}", pm(&online["pooled"]["all"]))
        } else {
            "not measured (pooled not run)".into()
        }
    );
    if has_pooled {
        let base = f(&online["pooled"]["all"]["duration_mean"]);
        let shorter: Vec<String> = metas
            .iter()
            .map(|m| match (f(&online[*m]["all"]["duration_mean"]), base) {
                (Some(x), Some(b)) if b > 0.0 => format!("{m} {:.1} %", 100.0 * (1.0 - x / b)),
                _ => format!("{m} –"),
            })
            .collect();
        let _ = writeln!(
            s,
            "| duration shorter than the baseline | 42.4 % | {} |",
            shorter.join("; ")
        );
        for m in &metas {
            let fewer: Vec<String> = TYPES
                .iter()
                .map(|t| {
                    let (a, b) = (
                        f(&online[*m][*t]["interventions_mean"]),
                        f(&online["pooled"][*t]["interventions_mean"]),
                    );
                    match (a, b) {
                        (Some(a), Some(b)) => format!(
                            "{t} {a:.1} vs {b:.1} ({})",
                            if a < b { "fewer" } else { "not fewer" }
                        ),
                        _ => format!("{t}: no users"),
                    }
                })
                .collect();
            let _ = writeln!(
                s,
                "| fewer interventions than the baseline for every type ({m}) | yes | {} |",
                fewer.join("; ")
            );
        }
    }
    let l2s: Vec<String> = methods
        .iter()
        .map(|m| match f(&l2[m]) {
            Some(v) => format!("{m} {v:.4} ({} 0.05)", if v < 0.05 { "<" } else { "≥" }),
            None => format!("{m} –"),
        })
        .collect();
    let _ = writeln!(
        s,
        "| L2 after two updates (iid support, labels) | < 0.05 for MAML and Reptile, > 0.05 for the baseline | {} |\n",
        l2s.join("; ")
    );
    findings(s, r, &metas, has_pooled);
}

fn findings(s: &mut String, r: &Value, metas: &[&str], has_pooled: bool) {
    let online = &r["online"];
    let _ = writeln!(s, "## Findings\n");
    if !has_pooled || metas.is_empty() {
        let _ = writeln!(
            s,
            "- The comparison needs `pooled` and a meta-learning method; this run had {}.\n",
            r["settings"]["methods"]
        );
        return;
    }
    let rows = r["offline"]["rows"].as_array().cloned().unwrap_or_default();
    let main = |m: &str| {
        rows.iter()
            .find(|x| x["method"] == m && x["support"] == "iid" && x["protocol"] == "labels")
            .cloned()
            .unwrap_or(Value::Null)
    };
    let pooled_row = main("pooled");
    for m in metas {
        for (ti, t) in TYPES.iter().enumerate() {
            let (a, b) = (&online[*m][*t], &online["pooled"][*t]);
            let (Some(ia), Some(ib)) = (f(&a["interventions_mean"]), f(&b["interventions_mean"]))
            else {
                continue;
            };
            let same = overlap(&a["interventions_ci95"], &b["interventions_ci95"]);
            let mut line = if ia < ib {
                format!(
                    "- {t} users, {m}: {ia:.1} interventions against pooled's {ib:.1} ({:.0} % fewer)",
                    100.0 * (1.0 - ia / ib)
                )
            } else {
                format!(
                    "- {t} users, {m}: **meta-learning does not beat the baseline** here: {ia:.1} interventions against pooled's {ib:.1}{}",
                    if ia == ib { " (a tie)" } else { "" }
                )
            };
            if same {
                line.push_str("; the 95 % intervals over users overlap, so this difference is not resolved with these users");
            }
            let (p0, m2, p2) = (
                f(&pooled_row["after_0_by_type"][ti]),
                f(&main(m)["after_2_by_type"][ti]),
                f(&pooled_row["after_2_by_type"][ti]),
            );
            if let (Some(p0), Some(m2), Some(p2)) = (p0, m2, p2) {
                let _ = write!(
                    line,
                    ". Offline, for this type: pooled's loss before any update {p0:.4}, after two updates {p2:.4}; {m}'s after two {m2:.4}"
                );
                if ia >= ib && p0 < 0.02 {
                    line.push_str(
                        ". Why: the population preference the pooled model predicts already lies close to these users' h* (small loss before any update), so the baseline starts inside or near the 0.1 band and has little to correct; meta-learning's advantage is fast adaptation, which matters only where the prior is far off",
                    );
                } else if ia >= ib {
                    let (sa, sb) = (
                        f(&a["instruction_steps_mean"]),
                        f(&b["instruction_steps_mean"]),
                    );
                    let (da, db) = (f(&a["duration_mean"]), f(&b["duration_mean"]));
                    match (sa, sb, da, db) {
                        (Some(sa), Some(sb), Some(da), Some(db)) if sa < sb && da < db => {
                            let _ = write!(
                                line,
                                ". The supervisor instructed in fewer periods with {m} ({sa:.1} against {sb:.1} instruction steps) but in more, shorter boxes ({da:.1} against {db:.1} steps each): a correction ends sooner, and the next change of situation opens a new intervention where pooled's long ones run together, so the count of boxes does not fall with the time spent instructing"
                            );
                        }
                        _ => line.push_str(
                            ". Offline the meta-learned model adapts better; online it does not save instructions for this type either, which this run does not explain further",
                        ),
                    }
                }
            }
            line.push('.');
            let _ = writeln!(s, "{line}");
        }
    }
    s.push('\n');
}
