//! The recorder's bookkeeping, apart from its loop (`main.rs`): what it
//! lost, told from the ticks it saw.

/// Gaps in a topic's ticks.
#[derive(Default, Clone, Copy)]
pub struct Gaps {
    last: Option<u64>,
    /// Ticks missing so far.
    pub lost: u64,
}

impl Gaps {
    /// Notes tick `seq`; `step` is the expected spacing. A tick that goes
    /// back (a restarted servo counts from 0) starts over.
    pub fn note(&mut self, seq: u64, step: u64) {
        if let Some(last) = self.last {
            if seq > last + step {
                self.lost += (seq - last) / step - 1;
            }
        }
        self.last = Some(seq);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_count_missing_ticks_and_a_restart_starts_over() {
        let mut g = Gaps::default();
        for s in [10, 11, 12, 15, 16] {
            g.note(s, 1);
        }
        assert_eq!(g.lost, 2, "13 and 14");
        g.note(0, 1); // a restarted servo counts from 0
        g.note(1, 1);
        assert_eq!(g.lost, 2);
        let mut f = Gaps::default();
        for s in [0, 10, 40, 50] {
            f.note(s, 10);
        }
        assert_eq!(f.lost, 2, "frames 20 and 30 of every tenth");
    }
}
