//! Trajectory optimization for Volley: direct collocation with impact knots.
//!
//! The task types come from the `task` crate (re-exported here); the
//! closed loop that tracks and re-plans these trajectories is the `control`
//! crate, on top of this one.
//!
//! # Formulation
//!
//! N knot intervals with variable steps `h_k ∈ [h_min, h_max]` and
//! `Σ h_k ∈ [duration_min, duration_max]`. Decision variables: every quad's
//! state and input and every ball's state at every knot, the steps, for
//! each planned impact `(quad i, ball j, knot k)` explicit post-impact states
//! `x_i⁺, x_j⁺` and the contact offset `σ` along the top face, and one
//! separating line per clearance group (see [`layout`]).
//!
//! * Dynamics: Hermite–Simpson defects ([`defects`]): cubic state splines,
//!   inputs linear between knots, the dynamics of [`sim::dynamics`] enforced
//!   at the knots and interval midpoints. Balls are thereby exactly ballistic.
//! * Impacts: the knot state is the pre-impact state; the interval after the
//!   knot starts from the post-impact state, tied to it by the reset map
//!   `(x_i⁺, x_j⁺) = Δ(x_i, x_j)` of [`sim::reset`]: the impulse along the
//!   top face's normal `n` at the contact point `p_q + s e_x + h n`, with the
//!   angular term `k = ρ × n_c` (physics.md; the seed paper's eq. (9) when
//!   central, `k = 0`). The seed paper used backward-Euler steps around
//!   impact knots instead; explicit pre/post states keep the defects smooth
//!   and the reset exact.
//! * Guards at impact knots ([`sim::geometry::quad_ball_face_generic`]):
//!   the contact at the offset, `(p_b − p_q)·e_x = σ`; touching,
//!   `(p_b − p_q)·n = h + R`; approaching at the contact point,
//!   `v_n = (v_b − v_q)·n − θ̇ s ≤ −v_min`. The offset `σ` is free within
//!   `|σ| ≤ half_width − contact_margin` ([`ContactMode::Free`]), 0
//!   ([`ContactMode::Center`], the seed paper's central impacts) or pinned
//!   by the sequence's impact (`Impact::offset`). The reset takes `s` from
//!   the states, so it is the simulator's reset at every iterate, not only
//!   where the guard holds, and a fixed `σ = 0` leaves the seed's problem.
//! * Clearance ([`clearance`], issue 14's negative guards and quad–quad
//!   separation): between its planned impacts a ball keeps `clearance` from
//!   every quad's rectangle and every other ball, and the quads' rectangles
//!   keep `quad_separation` apart; exactly, through one separating line per
//!   pair and knot interval (an angle, and an offset for two quads), with
//!   rows at the knots and the Hermite–Simpson midpoint and a curvature
//!   bound `A h²/32` for the motion between them (for two balls the two
//!   ends are exact). Rows next to a pair's planned impact are left out or
//!   relaxed to margin 0. An outer loop adds the groups of pairs that come
//!   near ([`optimize_from`]): without them the problem is the seed's.
//! * Bounds: `0 ≤ u ≤ thrust_max`, `|θ| ≤ pitch_max`, ground clearance of
//!   balls (bounds) and quads' lower corners (constraints) at every knot,
//!   fixed initial states, exact quad goal states where given, the ball
//!   goal box (and velocity box).
//! * Objective: effort `Σ_k h_k (|u_k − u_hover|² + |u_{k+1} − u_hover|²)/2`,
//!   the trapezoidal integral of the linear inputs' deviation from hover, so
//!   every knot's input is paid for (the one-sided `Σ_k h_k |u_k − u_hover|²`
//!   leaves `u_N` free and lets the optimizer hide thrust spikes at knots
//!   before `h_min` steps); the goal-centring cost `c Σ_j |p_N,j −
//!   goal_j|² / tol_j²` (`goal_weight`, default 1: an effort-optimal plan
//!   would end each ball on its shrunk box's edge); the robustness term
//!   `ρ Σ_j τ_j²` over the balls' final free flights (`robustness_weight`,
//!   default 0); optionally a final-state quadratic cost in place of the
//!   ball goal boxes ([`objective`]).
//!
//! The initial point is the physics-based guess, the sequencer's abstract
//! solution ([`SequenceGuess`], [`Start::Sequence`]) or a warm start
//! ([`guess`], [`Start`]).
//!
//! Derivatives are exact: the dynamics, reset, guard and clearance functions
//! are generic over dual numbers ([`num_dual`]); their Jacobians and
//! Hessians come from the same code the simulator runs. The NLP
//! ([`transcription`]) implements the [`Nlp`] trait; [`ipopt`] is the only
//! module with `unsafe`.
#![deny(unsafe_code)]

pub mod bench;
pub mod clearance;
pub mod defects;
pub mod guess;
pub mod ipopt;
pub mod kkt;
pub mod layout;
pub mod linsolve;
pub mod nlp;
pub mod objective;
pub mod optimize;
pub mod problem;
pub mod sensitivity;
pub mod transcription;

pub use clearance::{Group, Pair};
pub use ipopt::{
    solve, IpoptError, IpoptOption, IpoptSettings, LinearSolver, OptionValue, Solution, SolveStatus,
};
pub use nlp::Nlp;
pub use optimize::{
    optimize, optimize_from, ImpactRecord, Outcome, Round, Start, Trajectory, WarmStart,
};
pub use problem::{
    BallGoal, CollocationSettings, ContactMode, Impact, ImpactGuess, SequenceGuess, StepMode, Task,
    TaskError, TerminalMode, TrajoptError,
};
