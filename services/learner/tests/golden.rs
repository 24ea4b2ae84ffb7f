//! The Rust learner's golden vectors equal the JAX peer's (float64) to 1e-9 relative.

use mpl_learner::golden::golden;
use serde_json::Value;

fn peer() -> Value {
    serde_json::from_str(include_str!("fixtures/jax_golden.json")).unwrap()
}

fn close(name: &str, ours: f64, theirs: &Value) {
    let t = theirs
        .as_f64()
        .unwrap_or_else(|| panic!("{name} missing in the fixture"));
    let rel = (ours - t).abs() / t.abs().max(1e-300);
    assert!(
        rel < 1e-9 || (ours - t).abs() < 1e-15,
        "{name}: ours {ours:e} peer {t:e} (rel {rel:e})"
    );
}

fn close_vec(name: &str, ours: &[f64], theirs: &Value) {
    let t = theirs
        .as_array()
        .unwrap_or_else(|| panic!("{name} missing"));
    assert_eq!(ours.len(), t.len(), "{name} length");
    for (i, (o, v)) in ours.iter().zip(t).enumerate() {
        close(&format!("{name}[{i}]"), *o, v);
    }
}

#[test]
fn golden_values_equal_the_jax_peer() {
    let g = golden();
    let p = peer();
    close("support_loss", g.support_loss, &p["support_loss"]);
    close(
        "query_loss_before",
        g.query_loss_before,
        &p["query_loss_before"],
    );
    close(
        "query_loss_after_1_step",
        g.query_loss_after_1_step,
        &p["query_loss_after_1_step"],
    );
    close("inner_grad_norm", g.inner_grad_norm, &p["inner_grad_norm"]);
    close_vec(
        "inner_grad_first8",
        &g.inner_grad_first8,
        &p["inner_grad_first8"],
    );
    close(
        "meta_grad_2nd_norm",
        g.meta_grad_2nd_norm,
        &p["meta_grad_2nd_norm"],
    );
    close_vec(
        "meta_grad_2nd_first8",
        &g.meta_grad_2nd_first8,
        &p["meta_grad_2nd_first8"],
    );
    close_vec(
        "meta_grad_2nd_last4",
        &g.meta_grad_2nd_last4,
        &p["meta_grad_2nd_last4"],
    );
    close(
        "meta_grad_1st_norm",
        g.meta_grad_1st_norm,
        &p["meta_grad_1st_norm"],
    );
    close_vec(
        "meta_grad_1st_first8",
        &g.meta_grad_1st_first8,
        &p["meta_grad_1st_first8"],
    );
    close("cos_2nd_vs_1st", g.cos_2nd_vs_1st, &p["cos_2nd_vs_1st"]);
    close(
        "hvp_ones_over_10_norm",
        g.hvp_ones_over_10_norm,
        &p["hvp_ones_over_10_norm"],
    );
    close_vec("hvp_first8", &g.hvp_first8, &p["hvp_first8"]);
    close_vec("hvp_last4", &g.hvp_last4, &p["hvp_last4"]);
    close(
        "reptile_k5_grad_norm",
        g.reptile_k5_grad_norm,
        &p["reptile_k5_grad_norm"],
    );
    close_vec(
        "reptile_k5_grad_last4",
        &g.reptile_k5_grad_last4,
        &p["reptile_k5_grad_last4"],
    );
    close_vec(
        "pred_support_row0",
        &g.pred_support_row0,
        &p["pred_support_row0"],
    );
    let ins: Vec<Vec<i32>> =
        serde_json::from_value(p["instructions_with_ys_as_H"].clone()).unwrap();
    assert_eq!(g.instructions_with_ys_as_h, ins);
    // Second and first order differ where the peer says they do: norms 0.0697 vs 0.0727, and
    // the first entry changes sign.
    assert!((g.meta_grad_2nd_norm - g.meta_grad_1st_norm).abs() > 1e-3);
    assert!(g.meta_grad_2nd_first8[0] < 0.0 && g.meta_grad_1st_first8[0] > 0.0);
}
