//! The fixed-range latency histogram and its JSON form (non-empty buckets as `[value, count]`
//! pairs, so files of several processes merge exactly).

use hdrhistogram::Histogram;
use serde_json::{json, Value};

/// Largest latency a histogram holds, ns (60 s); longer ones are recorded as 60 s.
pub const MAX_NS: u64 = 60_000_000_000;

/// Significant decimal digits kept (0.1 % resolution).
pub const SIGFIG: u8 = 3;

/// A latency histogram in nanoseconds with a fixed range: recording never allocates.
pub fn new_histogram() -> Histogram<u64> {
    // The bounds are constants that hdrhistogram accepts.
    Histogram::new_with_bounds(1, MAX_NS, SIGFIG).expect("constant histogram bounds are valid")
}

/// The histogram's non-empty buckets as `[[value_ns, count], ...]`.
pub fn to_json(h: &Histogram<u64>) -> Value {
    let pairs: Vec<Value> = h
        .iter_recorded()
        .map(|v| json!([v.value_iterated_to(), v.count_at_value()]))
        .collect();
    Value::Array(pairs)
}

/// Adds buckets written by [`to_json`] to `h`; `None` when `v` is not such a list.
pub fn add_json(h: &mut Histogram<u64>, v: &Value) -> Option<()> {
    for pair in v.as_array()? {
        let value = pair.get(0)?.as_u64()?;
        let count = pair.get(1)?.as_u64()?;
        h.saturating_record_n(value.min(MAX_NS), count);
    }
    Some(())
}

/// A histogram read from its JSON form.
pub fn from_json(v: &Value) -> Option<Histogram<u64>> {
    let mut h = new_histogram();
    add_json(&mut h, v)?;
    Some(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_round_trip_keeps_every_count_and_quantile() {
        let mut h = new_histogram();
        for v in [0u64, 1, 999, 1_000, 12_345, 5_000_000, MAX_NS * 2] {
            h.saturating_record(v);
        }
        let back = from_json(&to_json(&h)).unwrap();
        assert_eq!(back.len(), h.len());
        for q in [0.0, 0.5, 0.9, 0.99, 1.0] {
            assert_eq!(back.value_at_quantile(q), h.value_at_quantile(q));
        }
        assert_eq!(back.max(), h.max());
    }

    #[test]
    fn malformed_json_is_refused() {
        assert!(from_json(&json!({"a": 1})).is_none());
        assert!(from_json(&json!([[1]])).is_none());
    }
}
