//! The closed loop's settings: when it re-plans ([`ReplanRule`]), how it
//! runs ([`LoopSettings`]) and the IPOPT settings of a warm-started
//! re-plan ([`replan_ipopt`]).

use crate::tvlqr::TvlqrSettings;
use crate::ControlError;
use serde::{Deserialize, Serialize};
use sim::hybrid::SimSettings;
use trajopt::ipopt::{IpoptOption, IpoptSettings, LinearSolver, OptionValue};

/// When the closed loop re-plans (`[plan] replan`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReplanRule {
    /// After every round of impacts (the seed paper's rule; the default).
    #[default]
    Round,
    /// After every impact.
    Impact,
    /// Never: track the first plan to the end.
    Never,
}

impl ReplanRule {
    /// The scenario format's name: `round`, `impact` or `never`.
    pub fn as_str(self) -> &'static str {
        match self {
            ReplanRule::Round => "round",
            ReplanRule::Impact => "impact",
            ReplanRule::Never => "never",
        }
    }
}

/// Settings of a closed-loop run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoopSettings {
    /// TVLQR update rate, Hz (default 200): inputs are held for `1 / control_rate`.
    pub control_rate: f64,
    /// When to re-plan (default [`ReplanRule::Round`]).
    pub replan: ReplanRule,
    /// Delay each new plan by its measured solve time (default false).
    pub realtime: bool,
    /// Re-plan by the advanced step (default true, `crate::ahead`): each
    /// re-plan is solved ahead for the state the plan predicts at its
    /// instant, and corrected to the measured state by its parametric
    /// sensitivity (one back-solve), with a warm IPOPT solve when the
    /// correction is refused; false re-plans by a warm IPOPT solve only.
    pub advanced_step: bool,
    /// Wall-clock budget of one re-plan, s (default 5): a re-plan that
    /// runs out of it (IPOPT `Time_Limit_Exceeded`) is recorded and the
    /// plan being tracked is kept, as an online re-planner must. Perturbed
    /// worlds can give IPOPT a restoration phase whose KKT matrices delay
    /// their pivots front after front: seconds per factorization (one
    /// re-plan of rotation-3x3 took 18 s in 4 iterations).
    pub replan_time_limit: f64,
    /// Re-plan (and re-compute the gains) with each ball's restitution as
    /// identified from its impacts so far ([`crate::estimate`]) instead of
    /// the task's (default true).
    pub estimate_restitution: bool,
    /// TVLQR weights.
    pub tvlqr: TvlqrSettings,
    /// Simulator settings.
    pub sim: SimSettings,
}

impl Default for LoopSettings {
    fn default() -> Self {
        Self {
            control_rate: 200.0,
            replan: ReplanRule::Round,
            realtime: false,
            advanced_step: true,
            replan_time_limit: 5.0,
            estimate_restitution: true,
            tvlqr: TvlqrSettings::default(),
            sim: SimSettings::default(),
        }
    }
}

impl LoopSettings {
    /// Checks the ranges: a finite control rate above 0 Hz, a re-plan budget
    /// in (0, 86400] s, and the TVLQR weights.
    pub fn validate(&self) -> Result<(), ControlError> {
        let rate = self.control_rate;
        if !(rate.is_finite() && rate > 0.0) {
            return Err(ControlError::Invalid {
                name: "control_rate".into(),
                value: rate.to_string(),
                expected: "a finite rate > 0 Hz".into(),
            });
        }
        let budget = self.replan_time_limit;
        if !(budget.is_finite() && budget > 0.0 && budget <= 86_400.0) {
            return Err(ControlError::Invalid {
                name: "replan_time_limit".into(),
                value: budget.to_string(),
                expected: "a finite budget in (0, 86400] s".into(),
            });
        }
        self.tvlqr.validate()
    }
}

/// IPOPT settings of a warm-started re-plan, from those of the run (the
/// user's extra options, applied last, still override them): start close
/// to the central path of the previous solution, skip MUMPS's matrix
/// scalings if MUMPS is the linear solver (their analysis cost 19 of the
/// first re-plan's 55 ms on paper-two-by-two, for no fewer iterations;
/// Volley's own solver, the default, has none), and stop at feasibility
/// 1e-6 (defects, resets, guards: the plan's dynamics stay exact to that)
/// with a scaled optimality error of 1e-5 instead of the cold solve's 1e-8,
/// as an MPC step does: the next re-plan replaces the plan after the next
/// impacts anyway. On paper-two-by-two this (with `mu_init` 1e-7 instead of
/// 1e-6) takes the re-plans from 9 and 7 iterations to 3 and 3, with the
/// same closed-loop ball errors to 0.1 mm. (The cold solve keeps MUMPS's
/// scalings: without them it needs 54–82 iterations instead of 49–52.)
pub fn replan_ipopt(run: &IpoptSettings) -> IpoptSettings {
    let mut s = run.clone();
    // A re-plan is an MPC step: one that needs more than this is not worth
    // waiting for (the previous plan is kept).
    s.ipopt_max_iter = s.ipopt_max_iter.min(REPLAN_MAX_ITER);
    s.ipopt_tol = 1e-5;
    s.ipopt_constr_viol_tol = 1e-6;
    s.ipopt_mu_strategy = "monotone".to_owned();
    let mumps = s.linear_solver() == Some(LinearSolver::Mumps);
    let extra = [
        ("mumps_permuting_scaling", OptionValue::Int(0), mumps),
        ("mumps_scaling", OptionValue::Int(0), mumps),
        ("mu_init", OptionValue::Num(1e-7), true),
        ("warm_start_bound_push", OptionValue::Num(1e-6), true),
        ("warm_start_mult_bound_push", OptionValue::Num(1e-6), true),
        ("warm_start_slack_bound_push", OptionValue::Num(1e-6), true),
    ];
    let given: Vec<String> = s.ipopt_options.iter().map(|o| o.key.clone()).collect();
    let ours = extra
        .into_iter()
        .filter(|(key, _, applies)| *applies && !given.iter().any(|g| g == key))
        .map(|(key, value, _)| IpoptOption {
            key: key.to_owned(),
            value,
        });
    s.ipopt_options = ours.chain(std::mem::take(&mut s.ipopt_options)).collect();
    s
}

/// Most IPOPT iterations of a re-plan (warm-started re-plans of the paper
/// tasks take 3–16).
const REPLAN_MAX_ITER: usize = 100;

/// The goal margin of a final re-plan's second try: after the last impact
/// the balls fly freely and exactly as measured, so a plan that ends with
/// them anywhere inside their boxes achieves the task.
pub(crate) const FINAL_GOAL_MARGIN: f64 = 0.02;

/// Weight of the soft goals of a re-plan's last try, 1/m² (a 1 cm miss
/// costs about what a paper task's whole effort does).
pub(crate) const SOFT_GOAL_WEIGHT: f64 = 1e4;
