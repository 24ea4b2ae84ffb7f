//! PNG figures (plotters): the offline loss after k updates (the paper's Fig. "metaloss"),
//! interventions and their duration per type, and an adaptation trace like the paper's Fig.
//! "behavior" (the four behaviours over one mission with the intervention boxes).

use std::path::Path;

use anyhow::{anyhow, Context};
use mpl_oracle::User;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::Value;

use super::models::Trained;
use super::offline::{Table, AFTER};
use super::report::GROUPS;
use super::users::Plan;

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

fn err(e: impl std::fmt::Debug) -> anyhow::Error {
    anyhow!("drawing: {e:?}")
}

fn color(i: usize) -> RGBColor {
    const C: [RGBColor; 6] = [
        RGBColor(31, 119, 180),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(127, 127, 127),
    ];
    C[i % C.len()]
}

/// Draws into `out/name` through a temporary file (a reader never sees half a PNG).
fn png(
    out: &Path,
    name: &str,
    size: (u32, u32),
    draw: impl FnOnce(&Area) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let path = out.join(name);
    let tmp = out.join(format!(".{name}.tmp.png"));
    {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        draw(&root)?;
        root.present().map_err(err)?;
    }
    std::fs::rename(&tmp, &path).with_context(|| format!("moving {} into place", path.display()))
}

/// Draws every figure into `out`; returns (file, caption) of each.
pub fn draw(
    plan: &Plan,
    trained: &Trained,
    offline: &Table,
    results: &Value,
    users: &[User],
    out: &Path,
    a: &super::EvalArgs,
) -> anyhow::Result<Vec<(String, String)>> {
    crate::font::register_font()?;
    let mut made = Vec::new();
    png(out, "metaloss.png", (900, 600), |root| {
        metaloss(root, offline)
    })?;
    made.push((
        "metaloss.png".into(),
        "test loss after 0, 1, 2, 5 updates (iid support, labels), mean and 95 % CI over users"
            .into(),
    ));
    png(out, "interventions.png", (1200, 600), |root| {
        interventions(root, results)
    })?;
    made.push((
        "interventions.png".into(),
        "interventions per user and steps per intervention, per method and user type (mean, 95 % CI over users)".into(),
    ));
    if let Some((i, user)) = users
        .iter()
        .enumerate()
        .find(|(_, u)| u.user_type == mpl_oracle::UserType::Aggressive)
        .or(users.iter().enumerate().next())
    {
        let traced: Vec<&super::models::MethodModel> = {
            let mut v: Vec<_> = trained
                .methods
                .iter()
                .filter(|m| m.name != "pooled")
                .take(1)
                .collect();
            v.extend(trained.methods.iter().find(|m| m.name == "pooled"));
            v
        };
        let mut traces = Vec::new();
        for m in traced {
            let loaded = super::missions::load_launch(a, plan, m, i % a.sites, &user.id, out)?;
            traces.push((m.name.clone(), trace(&loaded, user)?));
        }
        let name = "trace.png";
        png(out, name, (700 * traces.len() as u32, 900), |root| {
            trace_figure(root, &traces)
        })?;
        made.push((
            name.into(),
            format!(
                "adaptation trace of user {} ({}): h*, the preference flown Ĥ and the measured R per behaviour; shaded: periods with an instruction (traced in process, the same libraries as the pipeline)",
                user.id,
                user.user_type.name()
            ),
        ));
    }
    Ok(made)
}

fn metaloss(root: &Area, t: &Table) -> anyhow::Result<()> {
    let rows: Vec<_> = t
        .rows
        .iter()
        .filter(|r| r.support == "iid" && r.protocol == "labels")
        .collect();
    let hi = rows
        .iter()
        .flat_map(|r| {
            r.loss
                .iter()
                .filter_map(|l| l.ci95.map(|c| c[1]).or(l.mean))
        })
        .fold(0.06f64, f64::max)
        * 1.1;
    let mut chart = ChartBuilder::on(root)
        .caption("loss after k updates (test users)", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(-0.2f64..5.2, 0f64..hi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("updates")
        .y_desc("L2 loss")
        .draw()
        .map_err(err)?;
    chart
        .draw_series(DashedLineSeries::new(
            vec![(-0.2, 0.05), (5.2, 0.05)],
            6,
            4,
            BLACK.stroke_width(1),
        ))
        .map_err(err)?
        .label("0.05 (paper's threshold)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    for (i, r) in rows.iter().enumerate() {
        let c = color(i);
        let pts: Vec<(f64, f64)> = AFTER
            .iter()
            .zip(&r.loss)
            .filter_map(|(k, l)| Some((*k as f64, l.mean?)))
            .collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
            .map_err(err)?
            .label(r.method.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        chart
            .draw_series(pts.iter().map(|p| Circle::new(*p, 4, c.filled())))
            .map_err(err)?;
        chart
            .draw_series(AFTER.iter().zip(&r.loss).filter_map(|(k, l)| {
                let [lo, hi] = l.ci95?;
                let x = *k as f64 + 0.04 * i as f64;
                Some(PathElement::new(vec![(x, lo), (x, hi)], c.stroke_width(1)))
            }))
            .map_err(err)?;
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(err)
}

/// Bars of `key` (with `ci`) per group and method.
fn bars(area: &Area, results: &Value, key: &str, ci: &str, title: &str) -> anyhow::Result<()> {
    let methods: Vec<String> = results["online"]
        .as_object()
        .map(|o| o.keys().cloned().collect())
        .unwrap_or_default();
    let val = |m: &str, g: &str, k: &str| results["online"][m][g][k].as_f64();
    let top = methods
        .iter()
        .flat_map(|m| GROUPS.iter().map(move |g| (m, g)))
        .filter_map(|(m, g)| {
            results["online"][m][*g][ci]
                .as_array()
                .and_then(|a| a.get(1)?.as_f64())
                .or(val(m, g, key))
        })
        .fold(1.0f64, f64::max)
        * 1.15;
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0f64..GROUPS.len() as f64, 0f64..top)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(GROUPS.len() * 2 + 1)
        .x_label_formatter(&|x| {
            let i = (x - 0.5).round();
            if (x - 0.5 - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < GROUPS.len() {
                GROUPS[i as usize].to_string()
            } else {
                String::new()
            }
        })
        .draw()
        .map_err(err)?;
    let w = 0.8 / methods.len().max(1) as f64;
    for (mi, m) in methods.iter().enumerate() {
        let c = color(mi);
        let mut first = true;
        for (gi, g) in GROUPS.iter().enumerate() {
            let Some(v) = val(m, g, key) else { continue };
            let x0 = gi as f64 + 0.1 + w * mi as f64;
            let s = chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x0, 0.0), (x0 + w * 0.9, v)],
                    c.filled(),
                )))
                .map_err(err)?;
            if first {
                s.label(m.clone()).legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 15, y + 5)], c.filled())
                });
                first = false;
            }
            if let Some(a) = results["online"][m][*g][ci].as_array() {
                if let (Some(lo), Some(hi)) = (a[0].as_f64(), a[1].as_f64()) {
                    let xm = x0 + w * 0.45;
                    chart
                        .draw_series(std::iter::once(PathElement::new(
                            vec![(xm, lo.max(0.0)), (xm, hi)],
                            BLACK.stroke_width(1),
                        )))
                        .map_err(err)?;
                }
            }
        }
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(err)
}

fn interventions(root: &Area, results: &Value) -> anyhow::Result<()> {
    let panels = root.split_evenly((1, 2));
    bars(
        &panels[0],
        results,
        "interventions_mean",
        "interventions_ci95",
        "interventions per user",
    )?;
    bars(
        &panels[1],
        results,
        "duration_mean",
        "duration_user_mean_ci95",
        "steps per intervention",
    )
}

/// One tick of a trace: time (s), R, Ĥ, h*.
type Sample = (f64, [f64; 4], [f64; 4], [f64; 4]);

/// One mission's trace: per tick a [`Sample`] and the intervening periods (start, end, s).
struct Trace {
    ticks: Vec<Sample>,
    boxes: Vec<(f64, f64)>,
}

fn trace(loaded: &mpl_config::launch_file::Loaded, user: &User) -> anyhow::Result<Trace> {
    let mut l = loaded.clone();
    l.user = user.clone();
    let dt = *l.file.run.tick_s.get_ref();
    let period = f64::from(*l.file.oracle.period_ticks.get_ref()) * dt;
    let mut t = Trace {
        ticks: Vec::new(),
        boxes: Vec::new(),
    };
    crate::simulate::simulate_traced(&l, &mut |k| {
        let time = k.tick as f64 * dt;
        t.ticks.push((
            time,
            k.behaviour,
            k.h_hat,
            k.h_star.unwrap_or([f64::NAN; 4]),
        ));
        if k.intervening == Some(true) {
            let end = time + dt;
            t.boxes.push((end - period, end));
        }
    })?;
    Ok(t)
}

fn trace_figure(root: &Area, traces: &[(String, Trace)]) -> anyhow::Result<()> {
    const NAMES: [&str; 4] = ["inner distance", "height", "speed", "safety distance"];
    let cols = root.split_evenly((4, traces.len()));
    for (ti, (method, t)) in traces.iter().enumerate() {
        let end = t.ticks.last().map(|x| x.0).unwrap_or(1.0);
        for b in 0..4 {
            let area = &cols[b * traces.len() + ti];
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{method}: {}", NAMES[b]), ("sans-serif", 16))
                .margin(6)
                .x_label_area_size(25)
                .y_label_area_size(40)
                .build_cartesian_2d(0f64..end, 0f64..1f64)
                .map_err(err)?;
            chart
                .configure_mesh()
                .max_light_lines(0)
                .draw()
                .map_err(err)?;
            chart
                .draw_series(t.boxes.iter().map(|(a, z)| {
                    Rectangle::new(
                        [(*a, 0.0), (*z, 1.0)],
                        RGBColor(255, 200, 120).mix(0.5).filled(),
                    )
                }))
                .map_err(err)?;
            let series: [(&str, RGBColor, usize); 3] = [
                ("R measured", RGBColor(255, 127, 14), 1),
                ("Ĥ flown", RGBColor(31, 119, 180), 2),
                ("h* (user)", BLACK, 3),
            ];
            for (label, c, which) in series {
                let pts = t.ticks.iter().filter_map(|(time, r, h, s)| {
                    let v = [r, h, s][which - 1][b];
                    v.is_finite().then_some((*time, v.clamp(0.0, 1.0)))
                });
                let drawn = chart
                    .draw_series(LineSeries::new(
                        pts,
                        c.stroke_width(if which == 1 { 1 } else { 2 }),
                    ))
                    .map_err(err)?;
                if b == 0 {
                    drawn.label(label).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                    });
                }
            }
            if b == 0 {
                chart
                    .configure_series_labels()
                    .border_style(BLACK)
                    .background_style(WHITE.mix(0.8))
                    .label_font(("sans-serif", 12))
                    .draw()
                    .map_err(err)?;
            }
        }
    }
    Ok(())
}
