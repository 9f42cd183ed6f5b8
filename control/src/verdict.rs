//! The verdict on a run: was the task achieved?
//!
//! scenario-format.md: a task is *achieved* when, in closed-loop
//! simulation, at the final time every ball is inside its goal box (and
//! its velocity box, where given), no body has touched the ground and no
//! two quads have touched. [`judge`] checks exactly that, on the full boxes
//! of the [`Task`] (the planning margin only shrinks the boxes plans aim
//! for); the closed loop ([`crate::closed_loop`]) adds its own checks of
//! the planned contacts.

use nalgebra::Vector2;
use sim::hybrid::{Event, EventKind, SimLog, SimStatus, Termination};
use trajopt::Task;

/// The verdict on a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    /// Every ball inside its goal (and velocity) box at the final time, and
    /// the run reached its end without a ground or quad–quad contact (and,
    /// for a closed loop, with exactly the planned contacts).
    pub achieved: bool,
    /// Why not, as one sentence; `None` when achieved.
    pub failure: Option<String>,
    /// Per ball, its distance from its goal position at the final time, m
    /// (NaN for a ball without a final state).
    pub ball_errors: Vec<f64>,
    /// The smallest margin of any ball inside its goal box at the final
    /// time, m ([`task::BallGoal::margin`]: negative when a ball is outside;
    /// `-∞` without a final state). Larger is better.
    pub goal_margin: f64,
}

impl Verdict {
    /// Adds reasons the run failed (the verdict is then not achieved).
    pub fn fail_with(&mut self, reasons: impl IntoIterator<Item = String>) {
        let mut all: Vec<String> = self.failure.take().into_iter().collect();
        all.extend(reasons);
        self.achieved = all.is_empty();
        self.failure = (!all.is_empty()).then(|| all.join("; "));
    }
}

/// Judges a run against the task's goals.
///
/// The final time is the log's last sample. A run that ended early (ground,
/// quad–quad contact, non-finite input, too many events, a resting ball) is
/// not achieved, whatever the balls' positions; nor is one with a ground or
/// quad–quad event in its log. Otherwise every ball must satisfy
/// `|x − gx| ≤ tol` and `|y − gy| ≤ tol`, and, where the goal has a
/// velocity, `|ẋ − gẋ| ≤ vtol` and `|ẏ − gẏ| ≤ vtol`.
pub fn judge(task: &Task, log: &SimLog, status: &SimStatus) -> Verdict {
    let finals: Vec<Option<[f64; 4]>> = log
        .balls
        .iter()
        .map(|xs| xs.last().map(|x| (*x).into()))
        .chain(std::iter::repeat(None))
        .take(task.ball_goals.len())
        .collect();
    let ball_errors: Vec<f64> = task
        .ball_goals
        .iter()
        .zip(&finals)
        .map(|(goal, x)| match x {
            Some(x) => (x[0] - goal.position[0]).hypot(x[1] - goal.position[1]),
            None => f64::NAN,
        })
        .collect();
    let goal_margin = task
        .ball_goals
        .iter()
        .zip(&finals)
        .map(|(goal, x)| x.map_or(f64::NEG_INFINITY, |x| goal.margin(Vector2::new(x[0], x[1]))))
        .fold(f64::INFINITY, f64::min);

    let mut failures: Vec<String> = Vec::new();
    if let SimStatus::Terminated { t, reason } = status {
        failures.push(termination_sentence(*t, reason, &log.events));
    } else if let Some(e) = log
        .events
        .iter()
        .find(|e| matches!(e.kind, EventKind::Ground | EventKind::QuadQuad))
    {
        failures.push(event_sentence(e));
    }
    if failures.is_empty() {
        if log.t.is_empty() {
            failures.push("the simulation recorded no final state".to_owned());
        }
        for (j, (goal, x)) in task.ball_goals.iter().zip(&finals).enumerate() {
            let Some(x) = x else {
                failures.push(format!("ball {j} has no final state"));
                continue;
            };
            let in_box = (x[0] - goal.position[0]).abs() <= goal.tolerance
                && (x[1] - goal.position[1]).abs() <= goal.tolerance;
            if !in_box {
                failures.push(format!(
                    "ball {j} ended {:.3} m from its goal, outside its {} m box",
                    ball_errors[j], goal.tolerance
                ));
                continue;
            }
            if let Some(v) = goal.velocity {
                let in_vbox = (x[2] - v[0]).abs() <= goal.velocity_tolerance
                    && (x[3] - v[1]).abs() <= goal.velocity_tolerance;
                if !in_vbox {
                    failures.push(format!(
                        "ball {j} ended with velocity [{:.3}, {:.3}] m/s, outside its {} m/s box \
                         around [{}, {}]",
                        x[2], x[3], goal.velocity_tolerance, v[0], v[1]
                    ));
                }
            }
        }
    }
    let failure = (!failures.is_empty()).then(|| failures.join("; "));
    Verdict {
        achieved: failure.is_none(),
        failure,
        ball_errors,
        goal_margin,
    }
}

fn body_name(body: &str) -> String {
    body.replacen(':', " ", 1)
}

/// A sentence for a failing event: "quad 0 touched the ground at t = …".
pub fn event_sentence(e: &Event) -> String {
    let names: Vec<String> = e.bodies.iter().map(|b| body_name(&b.to_string())).collect();
    match e.kind {
        EventKind::Ground => format!(
            "{} touched the ground at t = {:.3} s",
            names.join(" and "),
            e.t
        ),
        EventKind::QuadQuad => format!("{} touched at t = {:.3} s", names.join(" and "), e.t),
        _ => format!("{} collided at t = {:.3} s", names.join(" and "), e.t),
    }
}

fn termination_sentence(t: f64, reason: &Termination, events: &[Event]) -> String {
    let last_of = |kind: EventKind| events.iter().rev().find(|e| e.kind == kind);
    match reason {
        Termination::Ground => last_of(EventKind::Ground).map_or_else(
            || format!("a body touched the ground at t = {t:.3} s"),
            event_sentence,
        ),
        Termination::QuadQuad => last_of(EventKind::QuadQuad).map_or_else(
            || format!("two quads touched at t = {t:.3} s"),
            event_sentence,
        ),
        other => format!("the run stopped at t = {t:.3} s: {other}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim::hybrid::Body;
    use sim::{BallParams, Model, QuadParams, SceneState};
    use trajopt::BallGoal;

    fn task() -> Task {
        let goal = |x: f64, velocity: Option<Vector2<f64>>| BallGoal {
            position: Vector2::new(x, 1.0),
            tolerance: 0.05,
            velocity,
            velocity_tolerance: 0.5,
            apex: false,
        };
        Task {
            model: Model {
                quads: vec![QuadParams::default(); 2],
                balls: vec![BallParams::default(); 2],
                ..Model::default()
            },
            start: SceneState::default(),
            quad_goals: vec![None, None],
            ball_goals: vec![goal(0.0, None), goal(0.5, Some(Vector2::zeros()))],
            duration_min: 0.0,
            duration_max: 4.0,
        }
    }

    /// A log with one sample at t = 1 and the balls' final states.
    fn log(b0: [f64; 4], b1: [f64; 4]) -> SimLog {
        let q = sim::QuadState::zeros();
        SimLog {
            t: vec![1.0],
            quads: vec![vec![q], vec![q]],
            inputs: vec![vec![sim::QuadInput::zeros()]; 2],
            balls: vec![vec![b0.into()], vec![b1.into()]],
            events: Vec::new(),
        }
    }

    #[test]
    fn judge_uses_the_full_boxes() {
        let t = task();
        // Near the edge of the position box (well outside the plans' 25 %
        // margin) and on the edge of the velocity box: achieved.
        let v = judge(
            &t,
            &log([0.049, 0.951, 3.0, 3.0], [0.5, 1.0, 0.5, -0.5]),
            &SimStatus::ReachedEnd,
        );
        assert!(v.achieved, "{:?}", v.failure);
        assert!((v.ball_errors[0] - 0.049_f64.hypot(0.049)).abs() < 1e-15);
        assert_eq!(v.ball_errors[1], 0.0);
        assert!((v.goal_margin - 0.001).abs() < 1e-12, "{}", v.goal_margin);
        // Outside both.
        let v = judge(
            &t,
            &log([0.0, 1.132, 0.0, 0.0], [0.5, 1.0, 0.6, 0.0]),
            &SimStatus::ReachedEnd,
        );
        assert!(!v.achieved);
        assert!((v.goal_margin + 0.082).abs() < 1e-12, "{}", v.goal_margin);
        assert_eq!(
            v.failure.as_deref(),
            Some(
                "ball 0 ended 0.132 m from its goal, outside its 0.05 m box; ball 1 ended with \
                 velocity [0.600, 0.000] m/s, outside its 0.5 m/s box around [0, 0]"
            )
        );
    }

    #[test]
    fn judge_fails_terminated_runs_whatever_the_balls() {
        let t = task();
        let mut l = log([0.0, 1.0, 0.0, 0.0], [0.5, 1.0, 0.0, 0.0]);
        let q = sim::hybrid::EventState::from_slice(&[0.0; 6]);
        l.events.push(Event {
            t: 0.75,
            kind: EventKind::QuadQuad,
            bodies: [Body::Quad(0), Body::Quad(1)].into(),
            pre: [q.clone(), q.clone()].into(),
            post: [q.clone(), q].into(),
            distance: 0.0,
        });
        let status = SimStatus::Terminated {
            t: 0.75,
            reason: Termination::QuadQuad,
        };
        let v = judge(&t, &l, &status);
        assert!(!v.achieved);
        assert_eq!(
            v.failure.as_deref(),
            Some("quad 0 and quad 1 touched at t = 0.750 s")
        );
        let status = SimStatus::Terminated {
            t: 0.5,
            reason: Termination::TooManyEvents,
        };
        let v = judge(&t, &log([0.0; 4], [0.0; 4]), &status);
        assert_eq!(
            v.failure.as_deref(),
            Some("the run stopped at t = 0.500 s: too many events (Zeno-like behaviour)")
        );
    }

    #[test]
    fn an_empty_log_is_not_achieved() {
        let v = judge(&task(), &SimLog::default(), &SimStatus::ReachedEnd);
        assert!(!v.achieved);
        assert_eq!(v.goal_margin, f64::NEG_INFINITY);
        assert!(v.ball_errors.iter().all(|e| e.is_nan()));
    }
}
