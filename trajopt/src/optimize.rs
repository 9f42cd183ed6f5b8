//! Solving the collocation NLP for a fixed impact sequence.

use crate::guess::initial_guess;
use crate::ipopt::{solve, IpoptSettings, Solution};
use crate::layout::Layout;
use crate::problem::{CollocationSettings, Impact, Task, TrajoptError};
use crate::transcription::Transcription;
use serde::{Deserialize, Serialize};
use sim::{BallState, QuadInput, QuadState};

/// One planned impact of an optimized trajectory, with its pre/post states.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImpactRecord {
    /// Quad index.
    pub quad: usize,
    /// Ball index.
    pub ball: usize,
    /// Knot index.
    pub knot: usize,
    /// Knot time, s.
    pub t: f64,
    /// Where the contact point lies along the quad's top face, in the
    /// quad's body x, m (0 = the centre): `(p_b − p_q)·e_x` before the impact.
    pub offset: f64,
    /// Quad state before the impact.
    pub quad_pre: QuadState,
    /// Quad state after it.
    pub quad_post: QuadState,
    /// Ball state before the impact.
    pub ball_pre: BallState,
    /// Ball state after it.
    pub ball_post: BallState,
}

/// An optimized trajectory at the knots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Knot times `t_0 = 0, …, t_N`, s.
    pub t: Vec<f64>,
    /// Per quad, its state at each knot (pre-impact at its impact knots).
    pub quads: Vec<Vec<QuadState>>,
    /// Per quad, its input at each knot (linear in between).
    pub inputs: Vec<Vec<QuadInput>>,
    /// Per ball, its state at each knot (pre-impact at its impact knots).
    pub balls: Vec<Vec<BallState>>,
    /// The impacts, in knot order.
    pub impacts: Vec<ImpactRecord>,
}

/// The result of one optimization.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// IPOPT's result (status, iterations, multipliers, ...).
    pub solution: Solution,
    /// The trajectory at IPOPT's final point (meaningful when solved).
    pub trajectory: Trajectory,
    /// A description of the worst violated constraint, if any violation.
    pub worst_constraint: Option<String>,
}

impl Outcome {
    /// The primal–dual point of the solve (a warm start of the same structure).
    pub fn point(&self) -> WarmStart {
        WarmStart {
            x: self.solution.x.clone(),
            lambda: self.solution.lambda.clone(),
            z_lower: self.solution.z_lower.clone(),
            z_upper: self.solution.z_upper.clone(),
        }
    }

    /// Whether IPOPT converged (to its tolerances or to its acceptable ones).
    pub fn solved(&self) -> bool {
        self.solution.status.is_solved()
    }
}

/// A warm start: a previous primal–dual point of the same structure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WarmStart {
    /// Primal point.
    pub x: Vec<f64>,
    /// Constraint multipliers.
    pub lambda: Vec<f64>,
    /// Lower-bound multipliers.
    pub z_lower: Vec<f64>,
    /// Upper-bound multipliers.
    pub z_upper: Vec<f64>,
}

/// Validates a task and impact sequence against the settings.
pub fn validate(
    task: &Task,
    impacts: &[Impact],
    settings: &CollocationSettings,
) -> Result<(), TrajoptError> {
    settings.validate()?;
    let bad = |name: String, value: String, expected: &str| {
        Err(TrajoptError::Invalid {
            name,
            value,
            expected: expected.into(),
        })
    };
    let nq = task.model.quads.len();
    let nb = task.model.balls.len();
    if task.start.quads.len() != nq
        || task.start.balls.len() != nb
        || task.quad_goals.len() != nq
        || task.ball_goals.len() != nb
    {
        return bad(
            "task".into(),
            "dimensions".into(),
            "one start and goal per body",
        );
    }
    for (m, imp) in impacts.iter().enumerate() {
        if imp.quad >= nq || imp.ball >= nb || imp.knot == 0 || imp.knot >= settings.knots {
            return bad(
                format!("impacts[{m}]"),
                format!("{imp:?}"),
                "indices in range and 1 ≤ knot ≤ N − 1",
            );
        }
        for (m2, other) in impacts.iter().enumerate().skip(m + 1) {
            if other.knot == imp.knot && (other.quad == imp.quad || other.ball == imp.ball) {
                return bad(
                    format!("impacts[{m2}]"),
                    format!("{other:?}"),
                    "one impact per body and knot",
                );
            }
        }
    }
    Ok(())
}

/// Optimizes a trajectory for a fixed impact sequence, from the physics-based
/// guess or a warm start. `Err` only when the problem cannot be built or
/// IPOPT cannot run; a run that does not converge is an `Ok` with its status.
pub fn optimize(
    task: &Task,
    impacts: &[Impact],
    settings: &CollocationSettings,
    ipopt: &IpoptSettings,
    warm: Option<&WarmStart>,
) -> Result<Outcome, TrajoptError> {
    validate(task, impacts, settings)?;
    let layout = Layout::new(
        settings.knots,
        task.model.quads.len(),
        task.model.balls.len(),
        impacts,
    );
    let guess = match warm {
        Some(w) if w.x.len() == layout.len() => w.x.clone(),
        _ => initial_guess(task, &layout, settings),
    };
    let mut nlp = Transcription::new(task, impacts, settings, guess);
    if let Some(w) = warm {
        nlp.set_warm_start(w.lambda.clone(), w.z_lower.clone(), w.z_upper.clone());
    }
    let solution = solve(&mut nlp, ipopt)?;
    let trajectory = extract(&nlp.layout, &solution.x);
    let worst_constraint = solution
        .worst_constraint
        .filter(|_| solution.max_violation > 0.0)
        .map(|row| nlp.describe_row(row));
    Ok(Outcome {
        solution,
        trajectory,
        worst_constraint,
    })
}

/// The trajectory stored in a decision vector.
pub fn extract(l: &Layout, x: &[f64]) -> Trajectory {
    let n = l.knots;
    let mut t = vec![0.0; n + 1];
    for k in 0..n {
        t[k + 1] = t[k] + x[l.step(k)];
    }
    let q6 = |at: usize| QuadState::from_column_slice(&x[at..at + 6]);
    let b4 = |at: usize| BallState::from_column_slice(&x[at..at + 4]);
    let quads = (0..l.quads)
        .map(|i| (0..=n).map(|k| q6(l.quad_x(k, i))).collect())
        .collect();
    let inputs = (0..l.quads)
        .map(|i| {
            (0..=n)
                .map(|k| QuadInput::from_column_slice(&x[l.quad_u(k, i)..l.quad_u(k, i) + 2]))
                .collect()
        })
        .collect();
    let balls = (0..l.balls)
        .map(|j| (0..=n).map(|k| b4(l.ball_x(k, j))).collect())
        .collect();
    let impacts = l
        .impacts
        .iter()
        .enumerate()
        .map(|(m, imp)| {
            let quad_pre = q6(l.quad_x(imp.knot, imp.quad));
            let ball_pre = b4(l.ball_x(imp.knot, imp.ball));
            ImpactRecord {
                quad: imp.quad,
                ball: imp.ball,
                knot: imp.knot,
                t: t[imp.knot],
                offset: sim::geometry::face_offset(&quad_pre, &ball_pre),
                quad_pre,
                quad_post: q6(l.post(m)),
                ball_pre,
                ball_post: b4(l.post(m) + 6),
            }
        })
        .collect();
    Trajectory {
        t,
        quads,
        inputs,
        balls,
        impacts,
    }
}
