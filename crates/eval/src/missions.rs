//! The online part: one search mission per (method, test user), through the multi-process
//! pipeline in lockstep (one launch per method and site; the users are served one after
//! another through `episode` messages) or, with `--inproc`, through the same libraries in
//! this process. Both give the same [`Mission`] records.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressStyle};
use mpl_oracle::User;
use mpl_runtime::Publisher;
use mpl_schema::Episode;
use serde::Serialize;
use serde_json::Value;
use toml_edit::{value, DocumentMut, InlineTable, Item, Table};

use super::models::{MethodModel, Trained};
use super::users::{users_file, Plan};
use super::EvalArgs;
use mpl_config::launch_file::{self, Loaded};
use mpl_launcher::director::{publish_start, publish_stop, Director};

/// The outcome of one mission, as the oracle and physics reported it.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Mission {
    /// The method.
    pub method: String,
    /// The user's id.
    pub user: String,
    /// The user's type.
    pub user_type: String,
    /// Seed of the generated site.
    pub site_seed: u64,
    /// Instruction periods judged.
    pub periods: u64,
    /// Interventions (maximal runs of periods with an instruction).
    pub interventions: u64,
    /// Duration of each intervention, periods (the paper's steps per box).
    pub durations: Vec<u64>,
    /// Interventions per cause (cold start, situation change, realisation, within situation;
    /// `mpl_oracle::Cause::ALL`).
    pub causes: [u64; 4],
    /// Periods with at least one instruction.
    pub instruction_steps: u64,
    /// Periods in which every judged behaviour was within 0.1.
    pub qualified_periods: u64,
    /// Start of the period from which the team stayed qualified to the end, s (None: not
    /// qualified at the end).
    pub qualified_since_s: Option<f64>,
    /// Contact events of every kind.
    pub collisions: u64,
    /// Contact events by kind.
    pub collisions_by_kind: Value,
    /// Targets visited.
    pub targets_visited: u64,
    /// Targets of the site.
    pub targets_total: u64,
    /// Time the last target was visited, s (None: not all were).
    pub completed_at_s: Option<f64>,
    /// That, or the simulated time when not every target was visited, s.
    pub mission_time_s: f64,
}

impl Mission {
    /// The record of a mission from the oracle's episode report and physics' mission JSON
    /// (`mpl_nodes::oracle::report` and `mpl_nodes::physics::mission_json`, in process or read back).
    pub fn from_reports(
        method: &str,
        site_seed: u64,
        period_s: f64,
        oracle: &Value,
        outcome: &Value,
    ) -> anyhow::Result<Self> {
        let u = |v: &Value, k: &str| {
            v[k].as_u64()
                .with_context(|| format!("report field {k:?} missing or not a count: {v}"))
        };
        let durations = oracle["intervention_log"]
            .as_array()
            .context("oracle report without intervention_log")?
            .iter()
            .map(|i| u(i, "duration"))
            .collect::<anyhow::Result<Vec<u64>>>()?;
        let mut causes = [0; 4];
        for i in oracle["intervention_log"].as_array().into_iter().flatten() {
            let name = i["cause"].as_str().unwrap_or("");
            if let Some(c) = mpl_oracle::Cause::ALL.iter().find(|c| c.name() == name) {
                causes[c.index()] += 1;
            }
        }
        let by_kind = outcome["collisions"].clone();
        let collisions = by_kind
            .as_object()
            .context("mission outcome without collisions")?
            .values()
            .filter_map(Value::as_u64)
            .sum();
        Ok(Self {
            method: method.to_string(),
            user: oracle["user"]["id"].as_str().unwrap_or("?").to_string(),
            user_type: oracle["user"]["type"].as_str().unwrap_or("?").to_string(),
            site_seed,
            periods: u(oracle, "periods")?,
            interventions: u(oracle, "interventions")?,
            durations,
            causes,
            instruction_steps: u(oracle, "instruction_steps")?,
            qualified_periods: u(oracle, "qualified_periods")?,
            qualified_since_s: oracle["qualified_since_period"]
                .as_u64()
                .map(|p| p as f64 * period_s),
            collisions,
            collisions_by_kind: by_kind,
            targets_visited: u(outcome, "targets_visited")?,
            targets_total: u(outcome, "targets_total")?,
            completed_at_s: outcome["completed_at_s"].as_f64(),
            mission_time_s: outcome["mission_time_s"]
                .as_f64()
                .context("mission outcome without mission_time_s")?,
        })
    }
}

/// Seed of site `k`.
pub fn site_seed(a: &EvalArgs, k: usize) -> u64 {
    a.seed + k as u64
}

/// The eval's launch file for `method` over site `k`: the base file's scenario, physics and
/// oracle settings; lockstep, a series of missions of at most `ticks` ticks, each ending when
/// every target has been visited; the user file of the eval;
/// services physics, planner, flocking, learner and oracle, never restarted, and with
/// `--record` the recorder and the logger (a file of each per mission).
pub fn launch_text(
    a: &EvalArgs,
    plan: &Plan,
    m: &MethodModel,
    k: usize,
    first_user: &str,
    out: &Path,
) -> anyhow::Result<String> {
    let mut doc: DocumentMut = plan
        .base_text
        .parse()
        .with_context(|| format!("--launch: {}", plan.base_path.display()))?;
    doc["name"] = value(format!("eval-{}-site{k}", m.name));
    doc["seed"] = value(a.seed as i64);
    let table = |doc: &mut DocumentMut, name: &str| {
        if !doc.contains_table(name) {
            doc[name] = Item::Table(Table::new());
        }
    };
    for name in ["run", "scenario", "oracle", "learner"] {
        table(&mut doc, name);
    }
    doc["run"]["mode"] = value("lockstep");
    doc["run"]["ticks"] = value(a.ticks as i64);
    doc["run"]["series"] = value(true);
    doc["run"]["until_done"] = value(true);
    // A series of hundreds of missions is evaluated, not profiled: no spans.
    doc["run"]["trace"] = value(false);
    let mut site = InlineTable::new();
    site.insert("seed", (site_seed(a, k) as i64).into());
    doc["scenario"]["site"] = value(site);
    let oracle = doc["oracle"]
        .as_table_mut()
        .context("[oracle] is not a table")?;
    oracle.remove("sample");
    oracle.insert("users", value(users_file(out).display().to_string()));
    oracle.insert("user", value(first_user));
    let learner = doc["learner"]
        .as_table_mut()
        .context("[learner] is not a table")?;
    learner.insert("model", value(m.path.display().to_string()));
    learner.insert("algo", value(m.algo.name()));
    learner.insert("alpha", value(m.alpha));
    learner.insert("buffer_policy", value(m.buffer.name()));
    let mut services = Table::new();
    services.set_implicit(true);
    for (name, deps) in [
        ("physics", vec![]),
        ("planner", vec!["physics"]),
        ("flocking", vec!["physics", "planner"]),
        ("learner", vec!["physics"]),
        ("oracle", vec!["physics", "learner"]),
    ] {
        let mut t = Table::new();
        if !deps.is_empty() {
            t.insert("depends_on", value(toml_edit::Array::from_iter(deps)));
        }
        t.insert("restart", value("never"));
        services.insert(name, Item::Table(t));
    }
    if a.record {
        for name in ["recorder", "logger"] {
            let mut t = Table::new();
            t.insert("restart", value("never"));
            services.insert(name, Item::Table(t));
        }
    }
    doc["services"] = Item::Table(services);
    Ok(doc.to_string())
}

/// Writes and loads the launch file of `method` over site `k`.
pub(super) fn load_launch(
    a: &EvalArgs,
    plan: &Plan,
    m: &MethodModel,
    k: usize,
    first_user: &str,
    out: &Path,
) -> anyhow::Result<Loaded> {
    let dir = out.join("launch");
    std::fs::create_dir_all(&dir)?;
    let path = dir.join(format!("{}-site{k}.toml", m.name));
    let text = launch_text(a, plan, m, k, first_user, out)?;
    mpl_config::run_dir::write_atomic(&path, text.as_bytes())?;
    launch_file::load(&path, &[]).context("the eval's launch file")
}

/// The missions' progress bar (missions done, time left).
fn bar(total: usize) -> ProgressBar {
    let b = ProgressBar::new(total as u64);
    b.set_style(
        ProgressStyle::with_template(
            "[eval {prefix}] {bar:30} {pos}/{len} missions  {msg}  ({elapsed} so far, {eta} left)",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    b
}

/// Every (method, user) mission, in the plan's method order and the users' order.
pub fn run_all(
    a: &EvalArgs,
    plan: &Plan,
    trained: &Trained,
    users: &[User],
    out: &Path,
) -> anyhow::Result<Vec<Mission>> {
    let progress = bar(trained.methods.len() * users.len());
    let period_s = f64::from(plan.period_ticks) * plan.tick_s;
    let mut all = Vec::new();
    for (mi, m) in trained.methods.iter().enumerate() {
        progress.set_prefix(m.name.clone());
        let mut by_user: Vec<Option<Mission>> = vec![None; users.len()];
        for k in 0..a.sites {
            let mine: Vec<(usize, &User)> = users
                .iter()
                .enumerate()
                .filter(|(i, _)| i % a.sites == k)
                .collect();
            let loaded = load_launch(a, plan, m, k, &mine[0].1.id, out)?;
            let seed = site_seed(a, k);
            let got = if a.inproc {
                inproc(&loaded, &mine, m, seed, period_s, &progress)?
            } else {
                let run_dir = out.join("runs").join(format!("{}-site{k}", m.name));
                pipeline(&loaded, &mine, m, mi, seed, period_s, &run_dir, &progress)?
            };
            for ((i, _), mission) in mine.iter().zip(got) {
                by_user[*i] = Some(mission);
            }
        }
        all.extend(by_user.into_iter().flatten());
    }
    progress.finish_and_clear();
    Ok(all)
}

/// The missions of `users` in this process.
fn inproc(
    loaded: &Loaded,
    users: &[(usize, &User)],
    m: &MethodModel,
    seed: u64,
    period_s: f64,
    progress: &ProgressBar,
) -> anyhow::Result<Vec<Mission>> {
    let mut out = Vec::new();
    for (_, u) in users {
        let mut l = loaded.clone();
        l.user = (*u).clone();
        let sim = crate::simulate::simulate(&l)?;
        let sup = sim.supervisor.as_ref().context("the eval runs an oracle")?;
        out.push(Mission::from_reports(
            &m.name,
            seed,
            period_s,
            &mpl_nodes::oracle::report(sup),
            &mpl_nodes::physics::mission_json(&sim.world),
        )?);
        progress.inc(1);
    }
    Ok(out)
}

/// Serves `users` one after another to one running pipeline.
struct Series<'a> {
    users: &'a [(usize, &'a User)],
    seed: u64,
    method: u32,
    /// Missions started so far.
    started: usize,
    stopped: bool,
    progress: &'a ProgressBar,
}

impl Series<'_> {
    fn start(&mut self, episodes: &mut Publisher<Episode>, n: usize) -> anyhow::Result<()> {
        let (i, u) = self.users[n];
        publish_start(episodes, &u.id, i as u64, self.seed, self.method)
    }
}

impl Director for Series<'_> {
    fn begin(&mut self, episodes: &mut Publisher<Episode>) -> anyhow::Result<()> {
        self.started = 1;
        self.start(episodes, 0)
    }

    fn announce(&mut self, episodes: &mut Publisher<Episode>) -> anyhow::Result<()> {
        self.start(episodes, self.started.saturating_sub(1))
    }

    fn poll(&mut self, episodes: &mut Publisher<Episode>, run_dir: &Path) -> anyhow::Result<()> {
        if self.stopped || self.started == 0 {
            return Ok(());
        }
        let done = mpl_config::run_dir::mission_report(run_dir, self.started - 1);
        if !done.exists() {
            return Ok(());
        }
        self.progress.inc(1);
        if self.started < self.users.len() {
            self.started += 1;
            self.start(episodes, self.started - 1)
        } else {
            self.stopped = true;
            publish_stop(episodes)
        }
    }

    fn tick_bar(&self) -> bool {
        false
    }

    fn chatty(&self) -> bool {
        false
    }
}

/// The missions of `users` through one launch of the multi-process pipeline.
#[allow(clippy::too_many_arguments)]
fn pipeline(
    loaded: &Loaded,
    users: &[(usize, &User)],
    m: &MethodModel,
    method_index: usize,
    seed: u64,
    period_s: f64,
    run_dir: &Path,
    progress: &ProgressBar,
) -> anyhow::Result<Vec<Mission>> {
    if run_dir.exists() {
        std::fs::remove_dir_all(run_dir)
            .with_context(|| format!("removing the old {}", run_dir.display()))?;
    }
    let mut series = Series {
        users,
        seed,
        method: method_index as u32,
        started: 0,
        stopped: false,
        progress,
    };
    let code = mpl_launcher::run_loaded(loaded, Some(run_dir.to_path_buf()), &mut series)?;
    if code != 0 || !series.stopped {
        bail!(
            "the pipeline of {} exited with code {code} after {} of {} missions; see {}",
            m.name,
            series.started,
            users.len(),
            run_dir.join("logs").display()
        );
    }
    collect(run_dir, users.len(), &m.name, seed, period_s)
}

/// Reads the missions of a finished series: the oracle's episodes and physics' reports.
fn collect(
    run_dir: &Path,
    n: usize,
    method: &str,
    seed: u64,
    period_s: f64,
) -> anyhow::Result<Vec<Mission>> {
    let read = |p: PathBuf| -> anyhow::Result<Value> {
        let text =
            std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))
    };
    let oracle = read(mpl_config::run_dir::service_report(run_dir, "oracle"))?;
    let episodes = oracle["episodes"]
        .as_array()
        .context("services/oracle.json without episodes")?;
    if episodes.len() != n {
        bail!(
            "the oracle supervised {} episodes, the eval asked for {n}; see {}",
            episodes.len(),
            run_dir.display()
        );
    }
    (0..n)
        .map(|j| {
            let physics = read(mpl_config::run_dir::mission_report(run_dir, j))?;
            if physics["user"] != episodes[j]["user"]["id"] {
                bail!(
                    "mission {j}: physics flew {} but the oracle supervised {}",
                    physics["user"],
                    episodes[j]["user"]["id"]
                );
            }
            Mission::from_reports(method, seed, period_s, &episodes[j], &physics["outcome"])
        })
        .collect()
}
