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
//! (0.8, 0.5), and in none of 1000 for (0.95, 0.5, 0.3), where the race
//! ran 64 % of the trials. With 20 trials a statistically sound race
//! saves little unless the candidates differ clearly: the candidates a
//! race stops are the clearly weaker ones.

use std::ops::Range;

use serde::{Deserialize, Serialize};

use crate::robustness::wilson_interval;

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

/// Races `lanes` lanes of `trials` trials each. `run(lane, range)` runs
/// that lane's trials of indices `range` and returns each one's result:
/// `Some(achieved)`, or `None` for a trial the deadline cut off (once one
/// is, the lane's later trials are taken as cut off too, without asking).
pub fn race(
    lanes: usize,
    trials: usize,
    settings: &RaceSettings,
    mut run: impl FnMut(usize, Range<usize>) -> Vec<Option<bool>>,
) -> Vec<Lane> {
    let batch = settings.batch.max(1);
    let mut out = vec![Lane::default(); lanes];
    loop {
        // The leader runs to its end first: its lower bound is what the
        // others race against, and its rate is what the plan reports.
        let leader = leader_of(&out, settings.z).filter(|&l| out[l].settled() < trials);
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
            stop_losers(&mut out, trials, settings.z);
        }
    }
}

/// The lane with the largest Wilson lower bound at `z`, the first on ties.
fn leader_of(lanes: &[Lane], z: f64) -> Option<usize> {
    lanes
        .iter()
        .enumerate()
        .map(|(l, lane)| (l, lane.interval(z).0))
        .fold(None, |best: Option<(usize, f64)>, (l, b)| match best {
            Some((_, bb)) if bb >= b => best,
            _ => Some((l, b)),
        })
        .map(|(l, _)| l)
}

/// Stops every unfinished lane whose upper bound is below the leader's
/// lower bound.
fn stop_losers(lanes: &mut [Lane], trials: usize, z: f64) {
    let Some(leader) = leader_of(lanes, z) else {
        return;
    };
    let lower = lanes[leader].interval(z).0;
    for (l, lane) in lanes.iter_mut().enumerate() {
        if l != leader && lane.settled() < trials && lane.interval(z).1 < lower {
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
            let lanes = race(3, trials, &settings, |l, r| {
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
                let lanes = race(2, 20, &RaceSettings::default(), |l, r| {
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

    /// Candidates that are alike are not stopped on noise: two lanes of
    /// the same rate (0.9) both run all their trials in most races.
    #[test]
    fn alike_candidates_run_all_their_trials() {
        let mut mix = Mix(11);
        let mut stopped = 0;
        for _ in 0..500 {
            let o = outcomes(&[0.9, 0.9], 20, &mut mix);
            let lanes = race(2, 20, &RaceSettings::default(), |l, r| {
                r.map(|k| Some(o[l][k])).collect()
            });
            stopped += usize::from(lanes.iter().any(|l| l.stopped > 0));
        }
        assert!(
            stopped * 100 <= 5 * 500,
            "{stopped}/500 races stopped a lane"
        );
    }

    /// A lone lane, and a race that is off, run every trial; a deadline
    /// cuts off the rest of a lane at once.
    #[test]
    fn lone_lanes_disabled_races_and_deadlines() {
        let lone = race(1, 20, &RaceSettings::default(), |_, r| {
            r.map(|_| Some(false)).collect()
        });
        assert_eq!(lone[0].ended, 20);
        let off = RaceSettings {
            enabled: false,
            ..RaceSettings::default()
        };
        let lanes = race(2, 20, &off, |l, r| r.map(|_| Some(l == 0)).collect());
        assert!(lanes.iter().all(|l| l.ended == 20 && l.stopped == 0));
        let on = race(2, 20, &RaceSettings::default(), |l, r| {
            r.map(|_| Some(l == 0)).collect()
        });
        assert!(on[1].stopped > 0 && on[0].ended == 20, "{on:?}");
        let mut calls = 0;
        let cut = race(1, 20, &RaceSettings::default(), |_, r| {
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
