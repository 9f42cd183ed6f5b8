//! The wall-clock safety net of a search.
//!
//! The searches are bounded by work (graph expansions, LP evaluations,
//! branch-and-bound nodes), so the same input gives the same candidates on
//! an idle or a busy machine. The wall clock only stops a search that runs
//! far beyond its work bounds; a [`Watch`] remembers whether it did, and
//! the reports say so (`cut_by_time`).

use std::cell::Cell;
use std::time::{Duration, Instant};

/// A deadline that remembers whether it cut anything.
#[derive(Debug)]
pub(crate) struct Watch {
    deadline: Instant,
    cut: Cell<bool>,
}

impl Watch {
    /// A safety net `seconds` from now (negative or NaN: already expired).
    pub fn new(seconds: f64) -> Self {
        let d = Duration::try_from_secs_f64(seconds.max(0.0)).unwrap_or(Duration::MAX);
        let now = Instant::now();
        Self {
            deadline: now
                .checked_add(d)
                .unwrap_or(now + Duration::from_secs(1 << 30)),
            cut: Cell::new(false),
        }
    }

    /// Seconds left (0 once expired).
    pub fn left(&self) -> f64 {
        self.deadline
            .saturating_duration_since(Instant::now())
            .as_secs_f64()
    }

    /// Whether the deadline has passed; if so, the watch records a cut.
    pub fn expired(&self) -> bool {
        let e = Instant::now() >= self.deadline;
        if e {
            self.mark();
        }
        e
    }

    /// Records that the wall clock cut something (a solver's time limit).
    pub fn mark(&self) {
        self.cut.set(true);
    }

    /// Whether the wall clock cut anything so far.
    pub fn cut(&self) -> bool {
        self.cut.get()
    }

    /// A watch `extra` seconds beyond this one's deadline (a grace period
    /// for finishing work already found); fold its cut back with
    /// [`Watch::absorb`].
    pub fn with_grace(&self, extra: f64) -> Self {
        Self {
            deadline: self.deadline + Duration::from_secs_f64(extra.max(0.0)),
            cut: Cell::new(false),
        }
    }

    /// Records the cuts of `other`.
    pub fn absorb(&self, other: &Watch) {
        if other.cut() {
            self.mark();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_watch_records_a_cut_only_once_expired_or_marked() {
        let w = Watch::new(60.0);
        assert!(!w.expired());
        assert!(!w.cut());
        assert!(w.left() > 59.0);
        let gone = Watch::new(0.0);
        assert!(gone.expired());
        assert!(gone.cut());
        assert_eq!(gone.left(), 0.0);
        let nan = Watch::new(f64::NAN);
        assert!(nan.expired());
        let g = gone.with_grace(60.0);
        assert!(!g.expired());
        g.mark();
        w.absorb(&g);
        assert!(w.cut());
    }
}
