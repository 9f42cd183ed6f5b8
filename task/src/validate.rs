//! [`Task::validate`], the one check of a task that the scenario reader,
//! the NLP and the sequencer all call, and [`validate_impacts`] for an
//! impact sequence on a grid of N knot intervals.

use crate::ranges::{self, fmt_num, Rule};
use crate::types::{Impact, Task};

/// Most quadrotors a task may have.
pub const MAX_QUADS: usize = 16;
/// Most balls a task may have.
pub const MAX_BALLS: usize = 16;

/// Why a task, a sequence or a shared setting is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TaskError {
    /// A field is out of its range or inconsistent with another.
    #[error("invalid {field} = {value}: expected {expected}")]
    Invalid {
        /// The field, as the task names it (`quads[0].pitch_max`,
        /// `impacts[2].knot`, `knots`).
        field: String,
        /// Its value, as written back.
        value: String,
        /// What was expected.
        expected: String,
    },
}

impl TaskError {
    /// An [`TaskError::Invalid`].
    pub fn invalid(
        field: impl Into<String>,
        value: impl Into<String>,
        expected: impl Into<String>,
    ) -> Self {
        TaskError::Invalid {
            field: field.into(),
            value: value.into(),
            expected: expected.into(),
        }
    }

    /// The field the error names.
    pub fn field(&self) -> &str {
        match self {
            TaskError::Invalid { field, .. } => field,
        }
    }
}

fn number(field: impl FnOnce() -> String, v: f64, rule: Rule) -> Result<(), TaskError> {
    if rule.holds(v) {
        Ok(())
    } else {
        Err(TaskError::invalid(field(), fmt_num(v), rule.expected()))
    }
}

fn numbers(field: &str, values: &[f64], rules: &[Rule]) -> Result<(), TaskError> {
    for (i, (v, rule)) in values.iter().zip(rules).enumerate() {
        number(|| format!("{field}[{i}]"), *v, *rule)?;
    }
    Ok(())
}

fn count(field: &str, n: usize, max: usize) -> Result<(), TaskError> {
    if (1..=max).contains(&n) {
        Ok(())
    } else {
        Err(TaskError::invalid(
            field,
            n.to_string(),
            format!("between 1 and {max}"),
        ))
    }
}

impl Task {
    /// Checks every number of the task against its range
    /// ([`crate::ranges`]: the scenario format's), the body counts (1 to
    /// [`MAX_QUADS`] quads and [`MAX_BALLS`] balls), that every body has
    /// one start and one goal, and `duration_min ≤ duration_max`. Overlaps
    /// at the start are the scenario's business: a re-plan starts from a
    /// measured state where a ball may rest on a quad.
    pub fn validate(&self) -> Result<(), TaskError> {
        let model = &self.model;
        let (nq, nb) = (model.quads.len(), model.balls.len());
        count("quads", nq, MAX_QUADS)?;
        count("balls", nb, MAX_BALLS)?;
        for (field, n, want) in [
            ("start.quads", self.start.quads.len(), nq),
            ("start.balls", self.start.balls.len(), nb),
            ("quad_goals", self.quad_goals.len(), nq),
            ("ball_goals", self.ball_goals.len(), nb),
        ] {
            if n != want {
                return Err(TaskError::invalid(
                    field,
                    format!("{n} entries"),
                    format!("one per body ({want})"),
                ));
            }
        }
        number(
            || "world.gravity".into(),
            model.world.gravity,
            ranges::GRAVITY,
        )?;
        number(
            || "world.ground".into(),
            model.world.ground,
            ranges::COORDINATE,
        )?;
        for (i, q) in model.quads.iter().enumerate() {
            for (key, v, rule) in [
                ("mass", q.mass, ranges::MASS),
                ("inertia", q.inertia, ranges::INERTIA),
                ("arm", q.arm, ranges::SIZE),
                ("half_width", q.half_width, ranges::SIZE),
                ("half_height", q.half_height, ranges::SIZE),
                ("thrust_max", q.thrust_max, ranges::THRUST),
                ("pitch_max", q.pitch_max, ranges::PITCH_MAX),
            ] {
                number(|| format!("quads[{i}].{key}"), v, rule)?;
            }
        }
        for (j, b) in model.balls.iter().enumerate() {
            for (key, v, rule) in [
                ("mass", b.mass, ranges::MASS),
                ("radius", b.radius, ranges::SIZE),
                ("restitution", b.restitution, ranges::RESTITUTION),
            ] {
                number(|| format!("balls[{j}].{key}"), v, rule)?;
            }
        }
        for (i, s) in self.start.quads.iter().enumerate() {
            numbers(
                &format!("quads[{i}].start"),
                s.as_slice(),
                &ranges::QUAD_STATE,
            )?;
        }
        for (j, s) in self.start.balls.iter().enumerate() {
            numbers(
                &format!("balls[{j}].start"),
                s.as_slice(),
                &ranges::BALL_STATE,
            )?;
        }
        for (i, g) in self.quad_goals.iter().enumerate() {
            if let Some(g) = g {
                numbers(
                    &format!("quads[{i}].goal"),
                    g.as_slice(),
                    &ranges::QUAD_STATE,
                )?;
            }
        }
        for (j, g) in self.ball_goals.iter().enumerate() {
            let p = format!("balls[{j}]");
            numbers(
                &format!("{p}.goal"),
                g.position.as_slice(),
                &[ranges::COORDINATE; 2],
            )?;
            number(|| format!("{p}.tolerance"), g.tolerance, ranges::TOLERANCE)?;
            if let Some(v) = &g.velocity {
                numbers(
                    &format!("{p}.goal_velocity"),
                    v.as_slice(),
                    &[ranges::SPEED; 2],
                )?;
            }
            number(
                || format!("{p}.velocity_tolerance"),
                g.velocity_tolerance,
                ranges::VELOCITY_TOLERANCE,
            )?;
        }
        number(
            || "task.duration_max".into(),
            self.duration_max,
            ranges::DURATION,
        )?;
        number(
            || "task.duration_min".into(),
            self.duration_min,
            ranges::DURATION_MIN,
        )?;
        if self.duration_min > self.duration_max {
            return Err(TaskError::invalid(
                "task.duration_min",
                fmt_num(self.duration_min),
                format!("<= task.duration_max = {}", fmt_num(self.duration_max)),
            ));
        }
        Ok(())
    }
}

/// Checks an impact sequence against `task` on a grid of `knots`
/// intervals: quad and ball indices in range, every knot interior (`1 ≤
/// knot ≤ N − 1`), a pinned offset on the quad's top face (`|offset| ≤
/// half_width`), and at most one impact per body and knot.
pub fn validate_impacts(task: &Task, impacts: &[Impact], knots: usize) -> Result<(), TaskError> {
    let nq = task.model.quads.len();
    let nb = task.model.balls.len();
    for (m, imp) in impacts.iter().enumerate() {
        if imp.quad >= nq {
            return Err(TaskError::invalid(
                format!("impacts[{m}].quad"),
                imp.quad.to_string(),
                format!("a quad index in 0..={}", nq.saturating_sub(1)),
            ));
        }
        if imp.ball >= nb {
            return Err(TaskError::invalid(
                format!("impacts[{m}].ball"),
                imp.ball.to_string(),
                format!("a ball index in 0..={}", nb.saturating_sub(1)),
            ));
        }
        if imp.knot == 0 || imp.knot >= knots {
            return Err(TaskError::invalid(
                format!("impacts[{m}].knot"),
                imp.knot.to_string(),
                format!(
                    "an interior knot in 1..={} (knots = {knots})",
                    knots.saturating_sub(1)
                ),
            ));
        }
        if let Some(s) = imp.offset {
            let w = task.model.quads[imp.quad].half_width;
            if !(s.is_finite() && s.abs() <= w) {
                return Err(TaskError::invalid(
                    format!("impacts[{m}].offset"),
                    fmt_num(s),
                    format!("a point on the quad's top face, |offset| <= half_width = {w}"),
                ));
            }
        }
        for (m2, other) in impacts.iter().enumerate().skip(m + 1) {
            if other.knot == imp.knot && (other.quad == imp.quad || other.ball == imp.ball) {
                return Err(TaskError::invalid(
                    format!("impacts[{m2}]"),
                    format!(
                        "quad {} on ball {} at knot {}",
                        other.quad, other.ball, other.knot
                    ),
                    "one impact per body and knot",
                ));
            }
        }
    }
    Ok(())
}
