//! Trajectory optimization for Volley: direct collocation with impact knots.
//!
//! # Formulation
//!
//! N knot intervals with variable steps `h_k ∈ [h_min, h_max]` and
//! `Σ h_k ∈ [duration_min, duration_max]`. Decision variables: every quad's
//! state and input and every ball's state at every knot, the steps, and for
//! each planned impact `(quad i, ball j, knot k)` explicit post-impact states
//! `x_i⁺, x_j⁺` (see [`layout`]).
//!
//! * Dynamics: Hermite–Simpson defects ([`defects`]): cubic state splines,
//!   inputs linear between knots, the dynamics of [`sim::dynamics`] enforced
//!   at the knots and interval midpoints. Balls are thereby exactly ballistic.
//! * Impacts: the knot state is the pre-impact state; the interval after the
//!   knot starts from the post-impact state, tied to it by the reset map
//!   `(x_i⁺, x_j⁺) = Δ(x_i, x_j)` of [`sim::reset`] (top-face contact; the
//!   seed paper's eq. (9) when central). The seed paper used backward-Euler
//!   steps around impact knots instead; explicit pre/post states keep the
//!   defects smooth and the reset exact.
//! * Guards at impact knots (the seed paper's central contact):
//!   `(p_b − p_q)·e_x = 0`, `(p_b − p_q)·n = h + R`, and approach
//!   `v_n = (v_b − v_q)·n − θ̇ s ≤ −v_min`.
//! * Bounds: `0 ≤ u ≤ thrust_max`, `|θ| ≤ pitch_max`, ground clearance of
//!   balls (bounds) and quads' lower corners (constraints) at every knot,
//!   elliptic quad–quad separation, fixed initial states, exact quad goal
//!   states where given, the ball goal box (and velocity box).
//! * Objective: effort `Σ_k h_k (|u_k − u_hover|² + |u_{k+1} − u_hover|²)/2`,
//!   the trapezoidal integral of the linear inputs' deviation from hover, so
//!   every knot's input is paid for (the one-sided `Σ_k h_k |u_k − u_hover|²`
//!   leaves `u_N` free and lets the optimizer hide thrust spikes at knots
//!   before `h_min` steps); optionally a final-state
//!   quadratic cost in place of the ball goal boxes.
//!
//! Derivatives are exact: the dynamics, reset and guard functions are
//! generic over dual numbers ([`num_dual`]); their Jacobians and Hessians
//! come from the same code the simulator runs. The NLP ([`transcription`])
//! implements the [`Nlp`] trait; [`ipopt`] is the only module with `unsafe`.
#![deny(unsafe_code)]

pub mod clearance;
pub mod closed_loop;
pub mod defects;
pub mod guess;
pub mod ipopt;
pub mod kkt;
pub mod layout;
pub mod nlp;
pub mod optimize;
pub mod problem;
pub mod reference;
pub mod replan;
pub mod robustness;
pub mod transcription;
pub mod tvlqr;
pub mod verdict;

pub use clearance::{Group, Pair};
pub use closed_loop::{LoopProblem, LoopRun, LoopSettings, ReplanRecord, ReplanRule};
pub use ipopt::{
    solve, IpoptError, IpoptOption, IpoptSettings, LinearSolver, OptionValue, Solution, SolveStatus,
};
pub use nlp::Nlp;
pub use optimize::{
    optimize, optimize_from, ImpactRecord, Outcome, Round, Start, Trajectory, WarmStart,
};
pub use problem::{
    BallGoal, CollocationSettings, ContactMode, Impact, ImpactGuess, SequenceGuess, StepMode, Task,
    TerminalMode, TrajoptError,
};
pub use replan::ActivePlan;
pub use robustness::RobustnessSettings;
pub use tvlqr::{Tracker, TvlqrSettings};
pub use verdict::{judge, Verdict};
