//! The sequencer's settings: plain data, a hand-written [`Default`], serde,
//! and [`SequencerSettings::validate`].

use crate::SequencerError;
use serde::{Deserialize, Serialize};
use task::keys;
use task::ContactMode;

/// Settings of the impact-sequence search (the `[plan]` keys it shares with
/// the NLP, and its own knobs). Every field has a default (see
/// [`Default`]); units and defaults are on each field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SequencerSettings {
    /// Impact budget: at most this many impacts in all (default 8).
    pub max_impacts: usize,
    /// At most this many impacts on any one ball (default 8).
    pub max_impacts_per_ball: usize,
    /// K: how many structurally distinct candidates to return (default 5).
    pub candidates: usize,
    /// N, the NLP's number of knot intervals, for the slot→knot mapping (default 80).
    pub knots: usize,
    /// The NLP's lower bound on a time step, s (default 0.005).
    pub h_min: f64,
    /// The NLP's upper bound on a time step, s (default 0.08).
    pub h_max: f64,
    /// Fraction of each goal tolerance kept clear of the box edge, in [0, 1)
    /// (default 0.25): the model's goal boxes are shrunk by `1 − goal_margin`.
    pub goal_margin: f64,
    /// Where impacts meet the top face (default [`ContactMode::Free`]).
    pub contact: ContactMode,
    /// With [`ContactMode::Free`], how far inside the face's ends the contact stays, m (default 0.05).
    pub contact_margin: f64,
    /// Extra horizontal gap between neighbouring quads' rectangles, m (default 0.05).
    pub quad_separation: f64,
    /// How far another ball stays from a quad's rectangle at that quad's impact slots, m
    /// (default 0.02; 0 = off).
    pub clearance: f64,
    /// Whether the lazy keep-apart rows of issue 14 item 4 are added (default true). In an
    /// LP of a fixed choice the nearest side is taken (a heuristic), in the MILP the
    /// disjunction is exact; the oracle test switches them off to compare the two exactly.
    pub keep_apart: bool,
    /// Wall-clock safety net of one search, s (default 10.0; the whole of
    /// [`crate::propose_all`]: the graph search and the MILP together, the
    /// round-robin baseline's LP on its own). The searches are bounded by
    /// work (`graph_expansions`, `graph_evaluations`, `milp_nodes`), so the
    /// same input gives the same candidates on an idle or a busy machine;
    /// a search still running at `time_limit` stops, and its report says
    /// `cut_by_time` (its candidates then depend on the machine).
    pub time_limit: f64,
    /// Slot length, s (default 0.2): the time resolution of impacts (the NLP re-times them).
    pub slot: f64,
    /// At most this many uniform slots: long tasks get a coarser grid, the slot
    /// being `max(slot, duration_max / max_slots)` (default 30).
    pub max_slots: usize,
    /// Minimum time between two impacts on one ball, s (default 0.3): its shortest flight.
    pub impact_gap: f64,
    /// Minimum time between two impacts of one quad, s (default 0.15): time to swing between
    /// its tilt bounds (a bang-bang swing of `2 pitch_max` takes 0.11 s at the default
    /// bodies) and to settle; on one ball `impact_gap` holds as well.
    pub quad_gap: f64,
    /// Fewest NLP knot intervals between consecutive impact times (default 3).
    pub knots_per_segment_min: usize,
    /// Minimum approach speed at an impact, m/s (default 0.5): the ball comes down onto the quad.
    pub approach_speed_min: f64,
    /// Bound on each component of a quad's velocity, m/s (default 3.0).
    pub quad_speed_max: f64,
    /// Bound on a ball's horizontal speed, m/s (default 5.0).
    pub ball_speed_max: f64,
    /// Balls' apexes after an impact stay below the highest start or goal height plus this, m
    /// (default 1.5).
    pub apex_margin: f64,
    /// Bodies stay within the starts' and goals' x range widened by this, m (default 1.0).
    pub arena_margin: f64,
    /// Balls' lowest point and quads' lowest corner stay this far above the ground, m (default 0.05).
    pub ground_clearance: f64,
    /// The kick cone's half-angle as a fraction of `pitch_max`, in (0, 1] (default 0.8).
    pub cone_fraction: f64,
    /// Fraction of the rotors' total thrust the model's acceleration bounds use, in (0, 1] (default 0.7).
    pub thrust_fraction: f64,
    /// With [`ContactMode::Free`], bound on the contact offset the model uses, m (default 0.1):
    /// within it the angular term of the reset weakens the impulse by at most ~11 % (see the crate docs).
    pub offset_max: f64,
    /// Cost of each impact (default 1.0).
    pub cost_impact: f64,
    /// Weight of `Σ_b ∫ v_y² dt`, the flight-time/apex term, s/m² (default 0.5).
    pub cost_flight: f64,
    /// Weight of the tilt loss `Σ ξ` (closeness to the cone's edge), s/m (default 2.0).
    pub cost_tilt: f64,
    /// Weight of each ball's final speed `|v_x| + |v_y|`, s/m (default 0.5).
    pub cost_goal_speed: f64,
    /// Weight of quad travel `Σ_q ∫ |ẋ| + |ẏ| dt`, 1/m (default 0.1).
    pub cost_travel: f64,
    /// Weight of the approach speed of each impact, s/m (default 0.1).
    pub cost_hit: f64,
    /// The MILP is skipped by [`crate::propose_all`] above this many binaries (default 300:
    /// the 1×1 tasks; beyond, CBC's gap stays above 90 % within seconds and the graph
    /// search carries the budget).
    pub milp_max_binaries: usize,
    /// MILP: branch-and-bound nodes per CBC solve (CBC's `maxNodes`, default 60); a
    /// solve that spends them ends the top-K loop. 60 nodes is what the 1×1 scenarios
    /// reached in the former 2 s wall-clock budget (28 to 163, CPU time), and the last
    /// incumbent any of them found came at node 52.
    pub milp_nodes: usize,
    /// Graph search: best partial paths kept per node of a ball's layered graph (default 12).
    pub graph_paths: usize,
    /// Graph search: bound on the combinations of per-ball paths examined, shared out among the
    /// end slots (default 60 000: a pop costs about a microsecond; with 20 000 over every end slot
    /// two-quads-three-balls, whose three balls' lists rarely combine, found half its structures).
    pub graph_expansions: usize,
    /// Graph search: bound on the exact LP evaluations (default 30).
    pub graph_evaluations: usize,
    /// Graph search: at most this many end slots, evenly spread, the last always included
    /// (default 40: every end slot of the default grid; 12 missed thrown-in's cheapest plan,
    /// one lob ending at 1.2 s).
    pub graph_end_slots: usize,
}

impl Default for SequencerSettings {
    fn default() -> Self {
        Self {
            max_impacts: keys::MAX_IMPACTS.default,
            max_impacts_per_ball: 8,
            candidates: keys::CANDIDATES.default,
            knots: keys::KNOTS.default,
            h_min: keys::H_MIN.default,
            h_max: keys::H_MAX.default,
            goal_margin: keys::GOAL_MARGIN.default,
            contact: keys::CONTACT,
            contact_margin: keys::CONTACT_MARGIN.default,
            quad_separation: keys::QUAD_SEPARATION.default,
            clearance: keys::CLEARANCE.default,
            keep_apart: true,
            time_limit: 10.0,
            slot: 0.2,
            max_slots: 30,
            impact_gap: 0.3,
            quad_gap: 0.15,
            knots_per_segment_min: 3,
            approach_speed_min: 0.5,
            quad_speed_max: 3.0,
            ball_speed_max: 5.0,
            apex_margin: 1.5,
            arena_margin: 1.0,
            ground_clearance: keys::GROUND_CLEARANCE.default,
            cone_fraction: 0.8,
            thrust_fraction: 0.7,
            offset_max: 0.1,
            cost_impact: 1.0,
            cost_flight: 0.5,
            cost_tilt: 2.0,
            cost_goal_speed: 0.5,
            cost_travel: 0.1,
            cost_hit: 0.1,
            milp_max_binaries: 300,
            milp_nodes: 60,
            graph_paths: 12,
            graph_expansions: 60_000,
            graph_evaluations: 30,
            graph_end_slots: 40,
        }
    }
}

impl SequencerSettings {
    /// The grid keys it shares with the scenario and the NLP.
    pub fn grid(&self) -> keys::Grid {
        keys::Grid {
            knots: self.knots,
            h_min: self.h_min,
            h_max: self.h_max,
            goal_margin: self.goal_margin,
            contact_margin: self.contact_margin,
            clearance: self.clearance,
            quad_separation: self.quad_separation,
            ground_clearance: self.ground_clearance,
        }
    }

    /// The finer models [`crate::propose`] falls back to, in turn, when
    /// this one yields no candidate: a third of `quad_gap`, with slots half
    /// as long, then a quarter as long (as many more allowed). Both are the
    /// abstract model's own approximations, not physical limits:
    /// `quad_gap` reserves a full swing between the tilt bounds between any
    /// two hits of a quad, which one quad alternating between balls that
    /// arrive 0.1 s apart, with kicks that need no such swing, cannot
    /// afford; and 0.2 s slots cannot time such hits. The NLP checks the
    /// real pitch, rate and thrust bounds of the plan it is given.
    /// `impact_gap` (a ball's shortest flight) and every physical limit stay.
    pub fn refinements(&self) -> [Self; 2] {
        let finer = |k: u32| Self {
            slot: self.slot / f64::from(k),
            max_slots: self.max_slots.saturating_mul(k as usize),
            quad_gap: self.quad_gap / 3.0,
            ..self.clone()
        };
        [finer(2), finer(4)]
    }

    /// Checks every field's range: the keys shared with the scenario and
    /// the NLP by their [`keys`], the sequencer's own here.
    pub fn validate(&self) -> Result<(), SequencerError> {
        let bad = |name: &str, value: String, expected: &str| {
            Err(SequencerError::Invalid {
                name: name.into(),
                value,
                expected: expected.into(),
            })
        };
        for (name, v, lo, hi) in [
            ("max_impacts_per_ball", self.max_impacts_per_ball, 0, 64),
            ("max_slots", self.max_slots, 2, 400),
            ("knots_per_segment_min", self.knots_per_segment_min, 1, 100),
            ("milp_max_binaries", self.milp_max_binaries, 0, 1_000_000),
            ("milp_nodes", self.milp_nodes, 1, 100_000_000),
            ("graph_paths", self.graph_paths, 1, 1000),
            ("graph_expansions", self.graph_expansions, 1, 10_000_000),
            ("graph_evaluations", self.graph_evaluations, 1, 10_000),
            ("graph_end_slots", self.graph_end_slots, 1, 1000),
        ] {
            if !(lo..=hi).contains(&v) {
                return bad(name, v.to_string(), &format!("{lo} to {hi}"));
            }
        }
        self.grid().validate()?;
        keys::MAX_IMPACTS.check(self.max_impacts)?;
        keys::CANDIDATES.check(self.candidates)?;
        for (name, v) in [
            ("arena_margin", self.arena_margin),
            ("offset_max", self.offset_max),
            ("approach_speed_min", self.approach_speed_min),
            ("cost_impact", self.cost_impact),
            ("cost_flight", self.cost_flight),
            ("cost_tilt", self.cost_tilt),
            ("cost_goal_speed", self.cost_goal_speed),
            ("cost_travel", self.cost_travel),
            ("cost_hit", self.cost_hit),
        ] {
            if !(v >= 0.0 && v.is_finite() && v <= 1e6) {
                return bad(name, v.to_string(), "finite, 0 to 1e6");
            }
        }
        for (name, v) in [
            ("time_limit", self.time_limit),
            ("slot", self.slot),
            ("impact_gap", self.impact_gap),
            ("quad_gap", self.quad_gap),
            ("quad_speed_max", self.quad_speed_max),
            ("ball_speed_max", self.ball_speed_max),
            ("apex_margin", self.apex_margin),
        ] {
            if !(v > 0.0 && v.is_finite() && v <= 1e6) {
                return bad(name, v.to_string(), "finite, > 0");
            }
        }
        for (name, v) in [
            ("cone_fraction", self.cone_fraction),
            ("thrust_fraction", self.thrust_fraction),
        ] {
            if !(v > 0.0 && v <= 1.0) {
                return bad(name, v.to_string(), "in (0, 1]");
            }
        }
        if self.slot < self.h_min * self.knots_per_segment_min as f64 {
            return bad(
                "slot",
                self.slot.to_string(),
                "≥ h_min · knots_per_segment_min (every segment between impacts gets its knots)",
            );
        }
        Ok(())
    }
}
