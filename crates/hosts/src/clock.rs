//! Round trips and clock offsets between hosts, from the tunnels' note echoes (the NTP rule):
//! host A sends at t1 (A's clock), B receives at t2 and answers at t3 (B's clock), A receives
//! at t4. Round trip = (t4 - t1) - (t3 - t2); B's clock minus A's = ((t2 - t1) + (t3 - t4)) / 2,
//! taken from the fastest round trips, whose asymmetry is smallest.

/// The echoes of one other host.
#[derive(Debug, Clone, Default)]
pub struct Echoes {
    /// (round trip ns, offset ns) per echo, oldest first (at most [`KEPT`]).
    samples: Vec<(u64, i64)>,
    /// Echoes seen in all.
    pub count: u64,
}

/// Echoes kept per host (the latest).
pub const KEPT: usize = 4096;

impl Echoes {
    /// Adds one echo: `t1` our send, `t3` their send, `held` = t3 - t2, `t4` our receipt.
    /// An echo whose times do not add up (a restarted sender) is ignored.
    pub fn add(&mut self, t1: u64, held: u64, t3: u64, t4: u64) {
        let Some(rtt) = t4.checked_sub(t1).and_then(|d| d.checked_sub(held)) else {
            return;
        };
        let t2 = t3 as i128 - held as i128;
        let offset = ((t2 - t1 as i128) + (t3 as i128 - t4 as i128)) / 2;
        if self.samples.len() == KEPT {
            self.samples.remove(0);
        }
        self.samples.push((rtt, offset as i64));
        self.count += 1;
    }

    /// The round trip's quantile `q` (0..=1), ns.
    pub fn rtt_quantile(&self, q: f64) -> Option<u64> {
        let mut r: Vec<u64> = self.samples.iter().map(|s| s.0).collect();
        r.sort_unstable();
        let i = ((r.len() as f64 - 1.0) * q.clamp(0.0, 1.0)).round() as usize;
        r.get(i).copied()
    }

    /// Their clock minus ours, ns: the median offset of the fastest tenth of the echoes.
    pub fn offset(&self) -> Option<i64> {
        let mut s = self.samples.clone();
        s.sort_unstable_by_key(|x| x.0);
        s.truncate((s.len() / 10).max(1).min(s.len()));
        let mut o: Vec<i64> = s.iter().map(|x| x.1).collect();
        o.sort_unstable();
        o.get(o.len() / 2).copied()
    }

    /// Half the fastest round trip: the offset's uncertainty, ns.
    pub fn uncertainty(&self) -> Option<u64> {
        self.samples.iter().map(|s| s.0 / 2).min()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_known_offset_and_symmetric_delay_are_recovered() {
        // B's clock is 5 ms ahead; each way takes 300 µs; B holds a note 1 ms.
        let mut e = Echoes::default();
        for k in 0..100u64 {
            let t1 = 1_000_000_000 + k * 100_000_000;
            let t2 = t1 + 300_000 + 5_000_000;
            let t3 = t2 + 1_000_000;
            let t4 = t3 - 5_000_000 + 300_000;
            e.add(t1, t3 - t2, t3, t4);
        }
        assert_eq!(e.offset(), Some(5_000_000));
        assert_eq!(e.rtt_quantile(0.5), Some(600_000));
        assert_eq!(e.uncertainty(), Some(300_000));
        assert_eq!(e.count, 100);
    }

    #[test]
    fn an_echo_that_does_not_add_up_is_ignored() {
        let mut e = Echoes::default();
        e.add(100, 50, 1_000, 120);
        assert_eq!(e.count, 0);
        assert_eq!(e.offset(), None);
    }
}
