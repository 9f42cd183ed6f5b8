//! Racing candidates through their perturbed trials: stop the trials of a
//! candidate that can no longer be the best.
//!
//! Every candidate (a *lane*) runs the same trials (the same seeds, so the
//! worlds are common to all), in batches of [`RaceSettings::batch`]. The
//! *leader* is the lane with the largest Wilson lower bound of its success
//! rate (at [`RaceSettings::z`]), the first lane (the best nominal) on
//! ties. The leader runs to its end first: its lower bound is then as
//! tight as the trials make it, and its rate is what the plan reports
//! (under a deadline, the leader's trials come first, as when candidates
//! took their trials one by one). Then the other lanes run a batch each,
//! in turn; after each round a lane whose Wilson upper bound falls below
//! the leader's lower bound is stopped, its remaining trials recorded as
//! `stopped`, and a lane whose lower bound passes the leader's becomes
//! the leader and runs to its end.
//!
//! # The leader decided
//!
//! Lanes come in their rank order on ties, each with a *tier* that ranks
//! before the trials (the pipeline's: a sequencer's candidate before the
//! round-robin baseline): lane `l`'s final rank is its tier, then its
//! Wilson lower bound ([`wilson_lower_bound`], the ranking's), then `l`.
//! Once the leader has run all its trials, its lower bound is final, and a
//! lane that could not rank above it even if every one of its remaining
//! trials were achieved is stopped: the leader is decided. This rule is
//! exact: the leader it leaves is the one 20 trials each would give,
//! always. With candidates that all achieve every trial (the common case
//! on an easy task), the first runs its trials and the others none.
//!
//! # Error rate
//!
//! A lane is stopped wrongly only when its true rate is above the
//! leader's: then at the look that stopped it, either its upper bound
//! fell below its own true rate or the leader's lower bound rose above
//! the leader's, each of probability at most `α/2` for a Wilson interval
//! of level `1 − α`. With `L` looks (a pair is compared after each of its
//! `⌈trials / batch⌉` rounds), a union bound gives at most `L · α`: with
//! the defaults (`z = 1.96`, `α = 5 %`, batches of 4 of 20 trials, 5
//! looks) 25 % per pair, a loose bound. Measured on simulated lanes
//! (`cargo test -p control --lib race -- --include-ignored`): the raced
//! leader differed from the one of 20 trials each in none of 2000 races
//! for each of the rate pairs (0.95, 0.85), (0.9, 0.75), (0.9, 0.6) and
//! (0.8, 0.5), where the race ran 66–73 % of the trials, and in none of
//! 1000 for (0.95, 0.5, 0.3), where it ran 43 % (64 % before the
//! leader-decided rule below). With 20 trials a statistically sound race
//! saves little unless the candidates differ clearly; the exact rule saves
//! most when they are alike and good (two lanes of 0.9: 83 % run, the
//! leader the same in all of 500 races).

use std::ops::Range;

use serde::{Deserialize, Serialize};

use crate::robustness::{wilson_interval, wilson_lower_bound, RANK_Z};

/// How candidates race through their trials.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RaceSettings {
    /// Whether a lane is ever stopped (default true); off, every lane runs
    /// every trial.
    pub enabled: bool,
    /// Trials per lane per round (default 4).
    pub batch: usize,
    /// The normal quantile of the race's Wilson intervals (default 1.96,
    /// two-sided 95 %, as the ranking's lower bound).
    pub z: f64,
}

impl Default for RaceSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            batch: 4,
            z: 1.96,
        }
    }
}

/// What a lane ran.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Lane {
    /// Trials achieved.
    pub achieved: usize,
    /// Trials run to their end.
    pub ended: usize,
    /// Trials the deadline cut off.
    pub cut_off: usize,
    /// Trials the race stopped (never run).
    pub stopped: usize,
}

impl Lane {
    /// Trials accounted for (run, cut off or stopped).
    fn settled(&self) -> usize {
        self.ended + self.cut_off + self.stopped
    }

    /// Its Wilson interval at `z`.
    fn interval(&self, z: f64) -> (f64, f64) {
        wilson_interval(self.achieved, self.ended, z)
    }
}

/// Races one lane per entry of `tiers` (lanes in their rank order on
/// ties, `tiers[l]` lane `l`'s tier: module documentation), `trials`
/// trials each. `run(lane, range)` runs that lane's trials of indices
/// `range` and returns each one's result: `Some(achieved)`, or `None` for
/// a trial the deadline cut off (once one is, the lane's later trials are
/// taken as cut off too, without asking).
pub fn race(
    tiers: &[u8],
    trials: usize,
    settings: &RaceSettings,
    mut run: impl FnMut(usize, Range<usize>) -> Vec<Option<bool>>,
) -> Vec<Lane> {
    let batch = settings.batch.max(1);
    let lanes = tiers.len();
    let mut out = vec![Lane::default(); lanes];
    loop {
        if settings.enabled {
            stop_undecided(&mut out, tiers, trials);
        }
        // The leader runs to its end first: its lower bound is what the
        // others race against, and its rate is what the plan reports.
        let leader = leader_of(&out, tiers, settings.z).filter(|&l| out[l].settled() < trials);
        let turn: Vec<usize> = match leader {
            Some(l) => vec![l],
            None => (0..lanes).filter(|&l| out[l].settled() < trials).collect(),
        };
        if turn.is_empty() {
            return out;
        }
        for l in turn {
            let lane = &mut out[l];
            let from = lane.settled();
            let range = from..(from + batch).min(trials);
            let asked = range.len();
            let results = run(l, range);
            for r in results.iter().take(asked) {
                match r {
                    Some(true) => {
                        lane.achieved += 1;
                        lane.ended += 1;
                    }
                    Some(false) => lane.ended += 1,
                    None => lane.cut_off += 1,
                }
            }
            if lane.cut_off > 0 || results.len() < asked {
                // The deadline has passed: the rest is cut off.
                lane.cut_off += trials - lane.settled();
            }
        }
        if settings.enabled {
            stop_losers(&mut out, tiers, trials, settings.z);
        }
    }
}

/// The lane of the best tier, then the largest Wilson lower bound at `z`,
/// the first on ties.
fn leader_of(lanes: &[Lane], tiers: &[u8], z: f64) -> Option<usize> {
    lanes
        .iter()
        .enumerate()
        .map(|(l, lane)| (l, tiers[l], lane.interval(z).0))
        .fold(
            None,
            |best: Option<(usize, u8, f64)>, (l, t, b)| match best {
                Some((_, bt, bb)) if bt < t || (bt == t && bb >= b) => best,
                _ => Some((l, t, b)),
            },
        )
        .map(|(l, _, _)| l)
}

/// Stops every unfinished lane of the leader's tier whose upper bound is
/// below the leader's lower bound.
fn stop_losers(lanes: &mut [Lane], tiers: &[u8], trials: usize, z: f64) {
    let Some(leader) = leader_of(lanes, tiers, z) else {
        return;
    };
    let lower = lanes[leader].interval(z).0;
    for (l, lane) in lanes.iter_mut().enumerate() {
        if l != leader
            && tiers[l] == tiers[leader]
            && lane.settled() < trials
            && lane.interval(z).1 < lower
        {
            lane.stopped = trials - lane.settled();
        }
    }
}

/// Once the leader has run all its trials (none cut off), stops every
/// unfinished lane that could not rank above it even if all its remaining
/// trials were achieved (module documentation: the leader decided).
fn stop_undecided(lanes: &mut [Lane], tiers: &[u8], trials: usize) {
    // The leader by the ranking's own bound (z of the ranking, not the
    // race's): it is the one the decision is about.
    let Some(leader) = leader_of(lanes, tiers, RANK_Z) else {
        return;
    };
    let lead = lanes[leader];
    if lead.ended < trials {
        return;
    }
    let lower = wilson_lower_bound(lead.achieved, lead.ended);
    for (l, lane) in lanes.iter_mut().enumerate() {
        if l == leader || lane.settled() >= trials {
            continue;
        }
        let best = wilson_lower_bound(lane.achieved + trials - lane.settled(), trials);
        let can_rank_above = tiers[l] < tiers[leader]
            || (tiers[l] == tiers[leader] && (best > lower || (best == lower && l < leader)));
        if !can_rank_above {
            lane.stopped = trials - lane.settled();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic generator (SplitMix64) for simulated trials.
    struct Mix(u64);
    impl Mix {
        fn unit(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            (z ^ (z >> 31)) as f64 / u64::MAX as f64
        }
    }

    /// Simulated lanes of true rates `rates`: their outcomes drawn once
    /// per race, `trials` each.
    fn outcomes(rates: &[f64], trials: usize, mix: &mut Mix) -> Vec<Vec<bool>> {
        rates
            .iter()
            .map(|&p| (0..trials).map(|_| mix.unit() < p).collect())
            .collect()
    }

    /// The leader by the Wilson 95 % lower bound over all trials (the
    /// pipeline's ranking), first on ties.
    fn full_leader(o: &[Vec<bool>]) -> usize {
        let bound = |v: &Vec<bool>| {
            let k = v.iter().filter(|&&b| b).count();
            crate::robustness::wilson_lower_bound(k, v.len())
        };
        let mut best = 0;
        for l in 1..o.len() {
            if bound(&o[l]) > bound(&o[best]) {
                best = l;
            }
        }
        best
    }

    fn raced_leader(lanes: &[Lane]) -> usize {
        let bound = |l: &Lane| crate::robustness::wilson_lower_bound(l.achieved, l.ended);
        let mut best = 0;
        for l in 1..lanes.len() {
            if bound(&lanes[l]) > bound(&lanes[best]) {
                best = l;
            }
        }
        best
    }

    /// On candidates that differ clearly (true rates 0.95, 0.5 and 0.3),
    /// the race stops the weak ones early and chooses the leader that 20
    /// trials each would have chosen, in at least 97 % of 1000 races
    /// (measured: all), and saves at least a fifth of the trials
    /// (measured: 36 %).
    #[test]
    fn races_pick_the_leader_of_full_trials() {
        let mut mix = Mix(7);
        let (trials, races) = (20, 1000);
        let settings = RaceSettings::default();
        let (mut same, mut run, mut asked) = (0, 0, 0);
        for _ in 0..races {
            let o = outcomes(&[0.95, 0.5, 0.3], trials, &mut mix);
            let lanes = race(&[0; 3], trials, &settings, |l, r| {
                r.map(|k| Some(o[l][k])).collect()
            });
            for lane in &lanes {
                assert_eq!(lane.settled(), trials);
                assert_eq!(lane.cut_off, 0);
            }
            assert_eq!(
                lanes[raced_leader(&lanes)].stopped,
                0,
                "the leader runs all"
            );
            same += usize::from(raced_leader(&lanes) == full_leader(&o));
            run += lanes.iter().map(|l| l.ended).sum::<usize>();
            asked += 3 * trials;
        }
        println!("same leader in {same}/{races}; trials run {run}/{asked}");
        assert!(same * 100 >= 97 * races, "{same}/{races}");
        assert!(run * 5 <= 4 * asked, "{run}/{asked}");
    }

    /// The rule's error rate on closer candidates: how often the race's
    /// leader differs from the full trials' (printed; the figures in the
    /// module documentation).
    #[test]
    #[ignore = "figures: the race's error rate on close candidates"]
    fn error_rates() {
        for rates in [[0.95, 0.85], [0.9, 0.75], [0.9, 0.6], [0.8, 0.5]] {
            let mut mix = Mix(3);
            let (mut differ, mut run) = (0, 0);
            let races = 2000;
            for _ in 0..races {
                let o = outcomes(&rates, 20, &mut mix);
                let lanes = race(&[0; 2], 20, &RaceSettings::default(), |l, r| {
                    r.map(|k| Some(o[l][k])).collect()
                });
                differ += usize::from(raced_leader(&lanes) != full_leader(&o));
                run += lanes.iter().map(|l| l.ended).sum::<usize>();
            }
            println!(
                "rates {rates:?}: leader differs in {:.2} %, trials run {:.1} %",
                100.0 * differ as f64 / races as f64,
                100.0 * run as f64 / (40 * races) as f64
            );
        }
    }

    /// Candidates that are alike are not stopped on noise: with two or
    /// three lanes of the same rate (0.9), the race's leader is the one of
    /// 20 trials each in at least 99 % of 500 races (measured: all), though
    /// it stops lanes (the leader decided) and saves trials.
    #[test]
    fn alike_candidates_keep_the_leader_of_full_trials() {
        for lanes in [2, 3] {
            let mut mix = Mix(11);
            let (mut same, mut run) = (0, 0);
            for _ in 0..500 {
                let o = outcomes(&vec![0.9; lanes], 20, &mut mix);
                let raced = race(&vec![0; lanes], 20, &RaceSettings::default(), |l, r| {
                    r.map(|k| Some(o[l][k])).collect()
                });
                same += usize::from(raced_leader(&raced) == full_leader(&o));
                run += raced.iter().map(|l| l.ended).sum::<usize>();
            }
            println!("{lanes} lanes: same leader in {same}/500; trials run {run}");
            assert!(same * 100 >= 99 * 500, "{lanes} lanes: {same}/500");
            assert!(run < 500 * 20 * lanes, "{lanes} lanes: nothing saved");
        }
    }

    /// The leader decided: when the first lane achieves every trial, no
    /// other lane of its tier can rank above it and none runs a trial; a
    /// lane of a worse tier never runs one while a better tier has a lane;
    /// a later lane that fails more than the leader has left is stopped
    /// at that trial, and one that can still pass it runs on.
    #[test]
    fn a_decided_leader_stops_the_rest() {
        let all = race(&[0, 0, 1], 20, &RaceSettings::default(), |_, r| {
            r.map(|_| Some(true)).collect()
        });
        assert_eq!(all[0].ended, 20);
        assert!(
            all[1..].iter().all(|l| l.ended == 0 && l.stopped == 20),
            "{all:?}"
        );
        // The leader fails its first two trials (18 of 20); the second lane
        // fails its 3rd and its 6th: after the 6th it can reach 18 of 20 at
        // most, a tie that the leader wins, so it stops after its second
        // batch (8 trials run, the race's batches being 4).
        let close = race(&[0, 0], 20, &RaceSettings::default(), |l, r| {
            r.map(|k| Some(if l == 0 { k >= 2 } else { k != 2 && k != 5 }))
                .collect()
        });
        assert_eq!((close[0].achieved, close[0].ended), (18, 20));
        assert_eq!(
            (close[1].achieved, close[1].ended, close[1].stopped),
            (6, 8, 12)
        );
        // A second lane that fails only its 3rd trial can still pass the
        // leader's 18 of 20 after every batch: it runs all 20 and leads.
        let past = race(&[0, 0], 20, &RaceSettings::default(), |l, r| {
            r.map(|k| Some(if l == 0 { k >= 2 } else { k != 2 }))
                .collect()
        });
        assert_eq!(
            (past[1].achieved, past[1].ended, past[1].stopped),
            (19, 20, 0)
        );
        assert_eq!(raced_leader(&past), 1);
    }

    /// A lone lane, and a race that is off, run every trial; a deadline
    /// cuts off the rest of a lane at once.
    #[test]
    fn lone_lanes_disabled_races_and_deadlines() {
        let lone = race(&[0; 1], 20, &RaceSettings::default(), |_, r| {
            r.map(|_| Some(false)).collect()
        });
        assert_eq!(lone[0].ended, 20);
        let off = RaceSettings {
            enabled: false,
            ..RaceSettings::default()
        };
        let lanes = race(&[0; 2], 20, &off, |l, r| r.map(|_| Some(l == 0)).collect());
        assert!(lanes.iter().all(|l| l.ended == 20 && l.stopped == 0));
        let on = race(&[0; 2], 20, &RaceSettings::default(), |l, r| {
            r.map(|_| Some(l == 0)).collect()
        });
        assert!(on[1].stopped > 0 && on[0].ended == 20, "{on:?}");
        let mut calls = 0;
        let cut = race(&[0; 1], 20, &RaceSettings::default(), |_, r| {
            calls += 1;
            r.map(|k| (k < 6).then_some(true)).collect()
        });
        assert_eq!(
            cut[0],
            Lane {
                achieved: 6,
                ended: 6,
                cut_off: 14,
                stopped: 0
            }
        );
        assert_eq!(calls, 2);
    }
}
