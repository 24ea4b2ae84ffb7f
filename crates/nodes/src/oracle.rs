//! The oracle core: a simulated supervisor (`mpl_oracle::Supervisor::observe`) watching every
//! state; its truth (h*, situation) goes out every tick, its instruction at the end of every
//! instruction period. Here: those messages and the supervisor's report.

use mpl_oracle::supervisor::{PeriodReport, Truth as SupervisorTruth};
use mpl_oracle::Supervisor;
use mpl_schema::{Instruction, Truth};

/// Fills the `instruction` message (everything but the header) of a period that ended with
/// the state of `tick`.
pub fn fill_instruction(r: &PeriodReport, tick: u64, m: &mut Instruction) {
    m.ins = r.judgement.ins;
    m.judged = r.judgement.judged;
    m.intervening = u32::from(r.judgement.intervening());
    m.behaviour = r.behaviour;
    m.state_tick = tick;
}

/// An `instruction` message of zeros (header too), to be filled.
pub fn blank_instruction() -> Instruction {
    Instruction {
        header: Default::default(),
        ins: [0; 4],
        judged: 0,
        intervening: 0,
        behaviour: [0.0; 4],
        state_tick: 0,
    }
}

/// The `instruction` message of a period report (header zeroed), as the learner receives it.
pub fn instruction(r: &PeriodReport, tick: u64) -> Instruction {
    let mut m = blank_instruction();
    fill_instruction(r, tick, &mut m);
    m
}

/// Fills the `truth` message (everything but the header).
pub fn fill_truth(truth: &SupervisorTruth, t: &mut Truth) {
    t.h_star = truth.h_star;
    t.situation = truth.situation;
    t.reserved = 0;
}

/// The supervisor's report: the user, the counts and the intervention log (as the oracle
/// service writes it to `services/oracle.json` and `mpl simulate` prints it).
pub fn report(sup: &Supervisor) -> serde_json::Value {
    let user = serde_json::to_value(sup.user()).unwrap_or_default();
    supervisor_report("oracle", user, sup.log())
}

/// The report of a supervisor, simulated or a person (the console): `user` and the counts and
/// log of `log`, as `summary.json` reads them.
pub fn supervisor_report(
    service: &str,
    user: serde_json::Value,
    log: &mpl_oracle::InterventionLog,
) -> serde_json::Value {
    let (mean, sd) = log
        .duration_stats()
        .map(|(m, s)| (Some(m), Some(s)))
        .unwrap_or((None, None));
    serde_json::json!({
        "service": service,
        "user": user,
        "periods": log.periods,
        "interventions": log.count(),
        "intervention_duration_mean": mean,
        "intervention_duration_sd": sd,
        "instruction_steps": log.instruction_steps,
        "qualified_periods": log.qualified_periods,
        "qualified_since_period": log.qualified_since,
        "intervention_log": log.all(),
    })
}
