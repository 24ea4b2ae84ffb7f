//! `results.json` (what was measured, per method and user type, with the paper's figures
//! beside) and `report.md` (the same as tables, the comparison and what it means).

use std::fmt::Write as _;

use mpl_oracle::User;
use serde_json::{json, Map, Value};

use super::missions::Mission;
use super::models::Trained;
use super::offline::{Table, AFTER};
use super::stats::{mean, paired, ratio, sd, summary};
use super::users::{by_type, Plan};
use super::EvalArgs;

/// The groups of every method's statistics.
pub const GROUPS: [&str; 4] = ["all", "aggressive", "medium", "reserved"];

/// The paper's figures (Meta Preference Learning, online experiment and Fig. "metaloss").
pub fn paper() -> Value {
    json!({
        "duration_mpl": {"mean": 12.6, "sd": 3.7},
        "duration_baseline": {"mean": 21.9, "sd": 17.0},
        "duration_shorter_percent": 42.4,
        "fewer_interventions": "for every type",
        "l2_after_2_updates": "below 0.05 for MAML and Reptile, above for the baseline",
        "l2_threshold": 0.05,
    })
}

/// The statistics of one group of missions.
fn group(ms: &[&Mission]) -> Value {
    let f = |g: &dyn Fn(&Mission) -> f64| ms.iter().map(|m| g(m)).collect::<Vec<f64>>();
    let interventions = f(&|m| m.interventions as f64);
    let steps = f(&|m| m.instruction_steps as f64);
    let time = f(&|m| m.mission_time_s);
    let durations: Vec<f64> = ms
        .iter()
        .flat_map(|m| m.durations.iter().map(|d| *d as f64))
        .collect();
    let user_durations: Vec<f64> = ms
        .iter()
        .filter_map(|m| mean(&m.durations.iter().map(|d| *d as f64).collect::<Vec<_>>()))
        .collect();
    let qualified: Vec<f64> = ms.iter().filter_map(|m| m.qualified_since_s).collect();
    let causes: Map<String, Value> = mpl_oracle::Cause::ALL
        .iter()
        .map(|c| {
            let per_user = f(&|m| m.causes[c.index()] as f64);
            let s = summary(&per_user);
            let total: f64 = per_user.iter().sum();
            (
                c.name().to_string(),
                json!({"total": total as u64, "mean": s.mean, "ci95": s.ci95}),
            )
        })
        .collect();
    let (si, ss, sq, st, sd_u) = (
        summary(&interventions),
        summary(&steps),
        summary(&qualified),
        summary(&time),
        summary(&user_durations),
    );
    json!({
        "users": ms.len(),
        "interventions_mean": si.mean, "interventions_sd": si.sd, "interventions_ci95": si.ci95,
        "causes": causes,
        "duration_mean": mean(&durations), "duration_sd": sd(&durations),
        "duration_interventions": durations.len(),
        "duration_user_mean_ci95": sd_u.ci95,
        "instruction_steps_mean": ss.mean, "instruction_steps_sd": ss.sd,
        "instruction_steps_ci95": ss.ci95,
        "qualified_users": qualified.len(),
        "time_until_qualified_mean_s": sq.mean, "time_until_qualified_sd_s": sq.sd,
        "time_until_qualified_ci95_s": sq.ci95,
        "qualified_periods_mean": mean(&f(&|m| m.qualified_periods as f64)),
        "collisions": ms.iter().map(|m| m.collisions).sum::<u64>(),
        "collisions_mean": mean(&f(&|m| m.collisions as f64)),
        "mission_time_mean": st.mean, "mission_time_sd": st.sd, "mission_time_ci95": st.ci95,
        "targets_visited_mean": mean(&f(&|m| m.targets_visited as f64)),
        "missions_completed": ms.iter().filter(|m| m.completed_at_s.is_some()).count(),
    })
}

/// Keys whose method-to-pooled ratio is reported.
const RATIO_KEYS: [&str; 6] = [
    "interventions_mean",
    "duration_mean",
    "instruction_steps_mean",
    "time_until_qualified_mean_s",
    "mission_time_mean",
    "collisions_mean",
];

/// How a count is read off a mission.
type Count = fn(&Mission) -> f64;

/// Keys of the paired comparison with pooled, and how each is read off a mission.
const PAIRED_KEYS: [(&str, Count); 2] = [
    ("interventions", |m| m.interventions as f64),
    ("instruction_steps", |m| m.instruction_steps as f64),
];

/// Per method and group: method − pooled over the same users (paired by user id and site),
/// mean and 95 % CI of the difference, and the method's total over pooled's.
fn paired_table(methods: &[String], missions: &[Mission]) -> Map<String, Value> {
    let mut out = Map::new();
    if !methods.iter().any(|m| m == "pooled") {
        return out;
    }
    let pooled = |user: &str, site: u64| {
        missions
            .iter()
            .find(|x| x.method == "pooled" && x.user == user && x.site_seed == site)
    };
    for m in methods.iter().filter(|m| *m != "pooled") {
        let mut g = Map::new();
        for name in GROUPS {
            let pairs: Vec<(&Mission, &Mission)> = missions
                .iter()
                .filter(|x| &x.method == m && (name == "all" || x.user_type == name))
                .filter_map(|x| pooled(&x.user, x.site_seed).map(|p| (x, p)))
                .collect();
            let keys: Map<String, Value> = PAIRED_KEYS
                .iter()
                .map(|(k, f)| {
                    let v: Vec<(f64, f64)> = pairs.iter().map(|(a, b)| (f(a), f(b))).collect();
                    let d = paired(&v);
                    let (sa, sb): (f64, f64) = v.iter().fold((0.0, 0.0), |s, p| (s.0 + p.0, s.1 + p.1));
                    (
                        k.to_string(),
                        json!({"pairs": d.n, "mean_diff": d.mean, "ci95": d.ci95, "ratio": ratio(Some(sa), Some(sb))}),
                    )
                })
                .collect();
            g.insert(name.into(), Value::Object(keys));
        }
        out.insert(m.clone(), Value::Object(g));
    }
    out
}

/// results.json.
pub fn results(
    a: &EvalArgs,
    plan: &Plan,
    trained: &Trained,
    offline: &Table,
    missions: &[Mission],
    users: &[User],
) -> Value {
    let mut online = Map::new();
    for m in &plan.methods {
        let mut g = Map::new();
        for name in GROUPS {
            let ms: Vec<&Mission> = missions
                .iter()
                .filter(|x| &x.method == m && (name == "all" || x.user_type == name))
                .collect();
            g.insert(name.into(), group(&ms));
        }
        online.insert(m.clone(), Value::Object(g));
    }
    let mut ratios = Map::new();
    if let Some(base) = online.get("pooled").cloned() {
        for (m, groups) in &online {
            let mut g = Map::new();
            for name in GROUPS {
                let r: Map<String, Value> = RATIO_KEYS
                    .iter()
                    .map(|k| {
                        let v = ratio(groups[name][*k].as_f64(), base[name][*k].as_f64());
                        (k.to_string(), json!(v))
                    })
                    .collect();
                g.insert(name.into(), Value::Object(r));
            }
            ratios.insert(m.clone(), Value::Object(g));
        }
    }
    let paired_to_pooled = paired_table(&plan.methods, missions);
    let l2: Map<String, Value> = plan
        .methods
        .iter()
        .map(|m| {
            (
                m.clone(),
                json!(offline.main_row(m).and_then(|r| r.loss[2].mean)),
            )
        })
        .collect();
    json!({
        "settings": {
            "users": users.len(), "users_by_type": by_type(users), "users_source": plan.users_source,
            "methods": plan.methods, "sites": a.sites,
            "site_seeds": (0..a.sites).map(|k| super::missions::site_seed(a, k)).collect::<Vec<_>>(),
            "seed": a.seed, "ticks_per_mission": a.ticks, "tick_s": plan.tick_s,
            "period_ticks": plan.period_ticks, "family": format!("{:?}", plan.family),
            "training": trained.settings,
            "pipeline": "lockstep: physics, planner, flocking, learner, oracle (no observers)",
        },
        "offline": {
            "after_updates": AFTER, "rows": offline.rows,
            "references": {"population": offline.reference_population, "user_mean": offline.reference_user_mean,
                           "oracle": null, "oracle_note": "the peer's Bayesian-regression oracle is not computed here"},
            "l2_after_2_updates": l2,
        },
        "online": online,
        "ratio_to_pooled": ratios,
        "paired_to_pooled": paired_to_pooled,
        "paper": paper(),
        "missions": missions,
    })
}

fn num(v: &Value, digits: usize) -> String {
    v.as_f64()
        .map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "–".into())
}

fn ci(v: &Value, digits: usize) -> String {
    match v.as_array() {
        Some(a) if a.len() == 2 => format!("[{}, {}]", num(&a[0], digits), num(&a[1], digits)),
        _ => "–".into(),
    }
}

/// The paired comparison with pooled: per user, method − pooled.
fn paired_section(s: &mut String, r: &Value) {
    let Some(p) = r["paired_to_pooled"].as_object().filter(|p| !p.is_empty()) else {
        return;
    };
    let _ = writeln!(
        s,
        "\n### Paired by user: method − pooled\n\n\
         Every user flew every method; per user the method's count minus pooled's, mean [95 % CI \
         of the mean difference, Student's t over the users], and the method's total over \
         pooled's. An interval below zero: fewer than pooled, resolved with these users.\n"
    );
    let _ = writeln!(
        s,
        "| method | type | users | interventions, difference | interventions, ratio | instruction steps, difference | instruction steps, ratio |\n|---|---|---|---|---|---|---|"
    );
    for (m, groups) in p {
        for g in GROUPS {
            let (i, st) = (&groups[g]["interventions"], &groups[g]["instruction_steps"]);
            let _ = writeln!(
                s,
                "| {m} | {g} | {} | {} {} | {} | {} {} | {} |",
                i["pairs"],
                num(&i["mean_diff"], 2),
                ci(&i["ci95"], 2),
                num(&i["ratio"], 2),
                num(&st["mean_diff"], 1),
                ci(&st["ci95"], 1),
                num(&st["ratio"], 2),
            );
        }
    }
}

/// The table of interventions by cause (issue 24's diagnosis).
fn causes_section(s: &mut String, online: &Map<String, Value>) {
    let _ = writeln!(
        s,
        "\n### Interventions by cause\n\n\
         Each intervention classified at its first period (mpl_oracle::causes): (a) cold start, the \
         user's first; (b) situation change, the first correction since the team was in another \
         situation (open, near an obstacle, near a target); (c) realisation, Ĥ within 0.1 of h* \
         on every instructed behaviour, so R missed Ĥ (with the patience rule a judged behaviour \
         has |R − Ĥ| ≤ 0.05, so the issue's |R − Ĥ| > 0.1 never holds; (c) is the case where that \
         smaller miss carried R across the band); (d) within situation, the situation of the \
         last correction (slow adaptation or overshoot). Mean per user [95 % CI], and the share \
         of the group's interventions.\n"
    );
    let _ = writeln!(
        s,
        "| method | type | (a) cold start | (b) situation change | (c) realisation | (d) within situation |\n|---|---|---|---|---|---|"
    );
    for (m, groups) in online {
        for g in GROUPS {
            let c = &groups[g]["causes"];
            let total: f64 = mpl_oracle::Cause::ALL
                .iter()
                .filter_map(|k| c[k.name()]["total"].as_f64())
                .sum();
            let cells: Vec<String> = mpl_oracle::Cause::ALL
                .iter()
                .map(|k| {
                    let x = &c[k.name()];
                    let share = x["total"]
                        .as_f64()
                        .filter(|_| total > 0.0)
                        .map(|t| 100.0 * t / total);
                    format!(
                        "{} {} ({} %)",
                        num(&x["mean"], 2),
                        ci(&x["ci95"], 2),
                        share
                            .map(|p| format!("{p:.0}"))
                            .unwrap_or_else(|| "–".into())
                    )
                })
                .collect();
            let _ = writeln!(s, "| {m} | {g} | {} |", cells.join(" | "));
        }
    }
}

/// report.md.
pub fn markdown(r: &Value, run: &Value, figures: &[(String, String)]) -> String {
    let mut s = String::new();
    let st = &r["settings"];
    let _ = writeln!(
        s,
        "# mpl eval: meta preference learning against the pooled baseline\n"
    );
    let _ = writeln!(
        s,
        "{} test users ({}; {}), methods {}, {} site(s) (seeds {}), missions of at most {} ticks ({} s; one \
         instruction period = {} ticks), models trained on {} users for {} steps (seed {}). \
         {} missions, {} in {:.0} s ({:.0} s of it for the models) on {} ({} CPUs).\n",
        st["users"], st["users_by_type"].as_str().unwrap_or(""), st["users_source"].as_str().unwrap_or(""),
        st["methods"].as_array().map(|m| m.iter().filter_map(Value::as_str).collect::<Vec<_>>().join(", ")).unwrap_or_default(),
        st["sites"], st["site_seeds"], st["ticks_per_mission"],
        st["ticks_per_mission"].as_f64().unwrap_or(0.0) * st["tick_s"].as_f64().unwrap_or(0.0),
        st["period_ticks"], st["training"]["users"], st["training"]["steps"], st["training"]["seed"],
        run["missions"], run["mode"].as_str().unwrap_or(""), run["total_s"].as_f64().unwrap_or(0.0),
        run["models_s"].as_f64().unwrap_or(0.0),
        run["machine"]["cpu_model"].as_str().unwrap_or("?"), run["machine"]["cpus_online"],
    );
    offline_section(&mut s, r);
    online_section(&mut s, r);
    super::findings::write(&mut s, r);
    if !figures.is_empty() {
        let _ = writeln!(s, "## Figures\n");
        for (file, what) in figures {
            let _ = writeln!(s, "- `{file}`: {what}\n\n  ![{what}]({file})\n");
        }
    }
    s
}

fn offline_section(s: &mut String, r: &Value) {
    let o = &r["offline"];
    let _ = writeln!(
        s,
        "## Offline: loss after k updates (the paper's Fig. \"metaloss\")\n\n\
         Loss against h* on 200 query states per test user after k SGD steps on the user's 10 \
         support states; mean ± sd over users [95 % CI of the mean].\n"
    );
    let _ = writeln!(
        s,
        "| method | support | protocol | α | 0 | 1 | 2 | 5 |\n|---|---|---|---|---|---|---|---|"
    );
    for row in o["rows"].as_array().into_iter().flatten() {
        let cells: Vec<String> = row["loss"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|l| format!("{} ± {}", num(&l["mean"], 4), num(&l["sd"], 4)))
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} |",
            row["method"].as_str().unwrap_or(""),
            row["support"].as_str().unwrap_or(""),
            row["protocol"].as_str().unwrap_or(""),
            row["alpha"],
            cells.join(" | ")
        );
    }
    let refs = &o["references"];
    let _ = writeln!(
        s,
        "\nReferences (no learning): population clip(m(x)) {} ± {}, user mean of the support labels {} ± {}; \
         the peer's Bayesian oracle is not computed here.\n",
        num(&refs["population"]["mean"], 4), num(&refs["population"]["sd"], 4),
        num(&refs["user_mean"]["mean"], 4), num(&refs["user_mean"]["sd"], 4),
    );
}

fn online_section(s: &mut String, r: &Value) {
    let _ = writeln!(
        s,
        "## Online: one search mission per (method, user) through the pipeline\n\n\
         Interventions and instruction steps per user: mean ± sd [95 % CI]. Duration: steps \
         (instruction periods) per intervention, mean ± sd over every intervention of the group \
         (n), [95 % CI over users of each user's mean]. Time until qualified: start of the \
         period from which every judged behaviour stayed within 0.1 to the end, over the users \
         who got there (count). Collisions: contact events, total. A mission ends when every target \
         has been visited (completed) or at the tick limit; mission time is the time of the last \
         visit, or the limit.\n"
    );
    let _ = writeln!(
        s,
        "| method | type | users | interventions | duration, steps | instruction steps | qualified periods | until qualified, s | collisions | mission time, s | targets | completed |\n|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    let online = r["online"].as_object().cloned().unwrap_or_default();
    for (m, groups) in &online {
        for g in GROUPS {
            let x = &groups[g];
            let _ = writeln!(
                s,
                "| {m} | {g} | {} | {} ± {} {} | {} ± {} ({}) {} | {} ± {} {} | {} | {} ± {} ({}) | {} | {} ± {} | {} | {} |",
                x["users"],
                num(&x["interventions_mean"], 2), num(&x["interventions_sd"], 2), ci(&x["interventions_ci95"], 2),
                num(&x["duration_mean"], 2), num(&x["duration_sd"], 2), x["duration_interventions"], ci(&x["duration_user_mean_ci95"], 2),
                num(&x["instruction_steps_mean"], 1), num(&x["instruction_steps_sd"], 1), ci(&x["instruction_steps_ci95"], 1),
                num(&x["qualified_periods_mean"], 1),
                num(&x["time_until_qualified_mean_s"], 1), num(&x["time_until_qualified_sd_s"], 1), x["qualified_users"],
                x["collisions"],
                num(&x["mission_time_mean"], 1), num(&x["mission_time_sd"], 1),
                num(&x["targets_visited_mean"], 1),
                x["missions_completed"],
            );
        }
    }
    causes_section(s, &online);
    let ratios = r["ratio_to_pooled"]
        .as_object()
        .cloned()
        .unwrap_or_default();
    if ratios.is_empty() {
        let _ = writeln!(
            s,
            "\nNo ratio to the pooled baseline: `pooled` was not among the methods.\n"
        );
        return;
    }
    paired_section(s, r);
    let _ = writeln!(
        s,
        "\n### Ratio to the pooled baseline (method / pooled)\n\n| method | type | interventions | duration | instruction steps | until qualified | mission time |\n|---|---|---|---|---|---|---|"
    );
    for (m, groups) in &ratios {
        if m == "pooled" {
            continue;
        }
        for g in GROUPS {
            let x = &groups[g];
            let _ = writeln!(
                s,
                "| {m} | {g} | {} | {} | {} | {} | {} |",
                num(&x["interventions_mean"], 2),
                num(&x["duration_mean"], 2),
                num(&x["instruction_steps_mean"], 2),
                num(&x["time_until_qualified_mean_s"], 2),
                num(&x["mission_time_mean"], 2),
            );
        }
    }
    s.push('\n');
}
