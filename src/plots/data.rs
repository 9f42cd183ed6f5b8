//! The plots' input, checked against the task, and what every figure
//! derives from it through `sim` and `trajopt` (nothing re-derived here):
//! ballistic arcs by [`sim::dynamics::ball_flight`], quads between samples
//! by [`sim::dynamics::quad_rk4_step`], the planned quads between knots by
//! [`control::reference::QuadReference`] (the Hermite spline and impact
//! branches the tracker follows).
//!
//! **The reference followed.** The closed loop tracks the first plan from
//! t = 0 and each re-plan that solved from the moment it took effect (its
//! start time, or with `realtime` the first sample after its solve time
//! had elapsed), until the next one did. Within a segment, a quad's
//! reference switches to its next impact branch at the simulated impact
//! that the plan had next, as the tracker's does.

use control::reference::QuadReference;
use control::ReplanRecord;
use sim::dynamics::{ball_flight, quad_rk4_step};
use sim::hybrid::{Body, EventKind, SimLog};
use sim::{BallState, QuadState};
use task::Task;
use trajopt::Trajectory;

use super::style::Palette;
use super::{PlotError, PlotInput};

/// One stretch of the reference that was tracked.
pub(super) struct Segment<'a> {
    /// Its trajectory (times from `t0`).
    pub trajectory: &'a Trajectory,
    /// When it was planned from, s.
    pub t0: f64,
    /// When it took effect, s.
    pub on: f64,
    /// When the next one took effect (or the run ended), s.
    pub off: f64,
    /// Each quad's reference (branches), shifted to `t0`.
    pub refs: Vec<QuadReference>,
    /// Per quad, when its reference switched to its next branch: at the
    /// simulated impacts that the plan had next (its planned impact times
    /// without a run).
    pub switches: Vec<Vec<f64>>,
}

/// The checked input.
pub(super) struct Data<'a> {
    pub name: &'a str,
    pub task: &'a Task,
    pub achieved: Option<bool>,
    pub failure: Option<&'a str>,
    /// The first plan (from t = 0).
    pub plan: Option<&'a Trajectory>,
    /// The simulated run (`None` without one, or when it has no sample).
    pub log: Option<&'a SimLog>,
    /// Every re-plan of the run.
    pub replans: &'a [ReplanRecord],
    /// The control period, s (one frame step of the replay).
    pub dt: f64,
    /// The reference followed, in time order (the first plan first).
    pub segments: Vec<Segment<'a>>,
    pub n_quads: usize,
    pub n_balls: usize,
    pub palette: Palette,
}

fn shape(field: impl Into<String>, problem: impl Into<String>) -> PlotError {
    PlotError::Shape {
        field: field.into(),
        problem: problem.into(),
    }
}

fn count<T>(items: &[Vec<T>], want: usize, samples: usize, field: &str) -> Result<(), PlotError> {
    if items.len() != want {
        return Err(shape(
            field,
            format!("expected {want} bodies (the task's), found {}", items.len()),
        ));
    }
    match items.iter().position(|b| b.len() != samples) {
        Some(i) => Err(shape(
            format!("{field}[{i}]"),
            format!("expected {samples} entries, found {}", items[i].len()),
        )),
        None => Ok(()),
    }
}

/// Checks a trajectory against the task: one series per body, one state
/// per knot, impacts of existing bodies at existing knots, each quad's in
/// knot order (the reference's branches need it).
fn check_trajectory(t: &Trajectory, nq: usize, nb: usize, field: &str) -> Result<(), PlotError> {
    let n = t.t.len();
    if n == 0 {
        return Err(shape(format!("{field}.t"), "expected at least one knot"));
    }
    count(&t.quads, nq, n, &format!("{field}.quads"))?;
    count(&t.inputs, nq, n, &format!("{field}.inputs"))?;
    count(&t.balls, nb, n, &format!("{field}.balls"))?;
    let mut last_knot = vec![0usize; nq];
    for (k, m) in t.impacts.iter().enumerate() {
        if m.quad >= nq || m.ball >= nb || m.knot >= n || m.knot < last_knot[m.quad] {
            return Err(shape(
                format!("{field}.impacts[{k}]"),
                format!(
                    "quad {}, ball {}, knot {}: out of range or out of knot order",
                    m.quad, m.ball, m.knot
                ),
            ));
        }
        last_knot[m.quad] = m.knot;
    }
    Ok(())
}

impl<'a> Data<'a> {
    pub fn new(input: &PlotInput<'a>) -> Result<Self, PlotError> {
        let task = input.task;
        let model = &task.model;
        let (nq, nb) = (model.quads.len(), model.balls.len());
        if task.ball_goals.len() != nb {
            return Err(shape("task.ball_goals", "expected one goal per ball"));
        }
        if let Some(p) = input.plan {
            check_trajectory(p, nq, nb, "trajectory")?;
        }
        let run = input.run.as_ref();
        // A run without samples (its simulator could not start) is drawn
        // as no run.
        let log = run.map(|r| &r.run.log).filter(|l| !l.t.is_empty());
        if let Some(l) = log {
            let n = l.t.len();
            count(&l.quads, nq, n, "simulation.quads")?;
            count(&l.inputs, nq, n, "simulation.inputs")?;
            count(&l.balls, nb, n, "simulation.balls")?;
        }
        let replans: &[ReplanRecord] = match (run, log) {
            (Some(r), Some(_)) => &r.run.replans,
            _ => &[],
        };
        for (k, r) in replans.iter().enumerate() {
            if let Some(t) = &r.trajectory {
                check_trajectory(t, nq, nb, &format!("simulation.replans[{k}].trajectory"))?;
            }
        }
        if input.plan.is_none() && log.is_none() {
            return Err(PlotError::Empty);
        }
        let rate = run.map_or(200.0, |r| r.settings.control_rate);
        let dt = if rate.is_finite() && rate > 0.0 {
            1.0 / rate
        } else {
            0.005
        };
        let mut d = Self {
            name: input.name,
            task,
            achieved: input.achieved,
            failure: input.failure,
            plan: input.plan,
            log,
            replans,
            dt,
            segments: Vec::new(),
            n_quads: nq,
            n_balls: nb,
            palette: Palette {
                quads: Vec::new(),
                balls: Vec::new(),
                owners: Vec::new(),
            },
        };
        let realtime = run.is_some_and(|r| r.settings.realtime);
        d.segments = d.build_segments(realtime);
        d.palette = Palette::new(&d);
        Ok(d)
    }

    fn build_segments(&self, realtime: bool) -> Vec<Segment<'a>> {
        let model = &self.task.model;
        let refs = |tr: &Trajectory, t0: f64| {
            (0..self.n_quads)
                .map(|i| QuadReference::new(tr, i, &model.quads[i], &model.world, t0))
                .collect()
        };
        let mut out: Vec<Segment<'a>> = Vec::new();
        if let Some(p) = self.plan {
            out.push(Segment {
                trajectory: p,
                t0: 0.0,
                on: 0.0,
                off: 0.0,
                refs: refs(p, 0.0),
                switches: Vec::new(),
            });
        }
        let solved: Vec<&ReplanRecord> = self
            .replans
            .iter()
            .filter(|r| r.trajectory.is_some())
            .collect();
        for (k, r) in solved.iter().enumerate() {
            let Some(tr) = &r.trajectory else { continue };
            let on = if realtime {
                self.first_sample_at_or_after(r.t + r.seconds)
            } else {
                r.t
            };
            // A re-plan still pending when the next one started never took
            // effect.
            if solved.get(k + 1).is_some_and(|next| next.t < on) {
                continue;
            }
            out.push(Segment {
                trajectory: tr,
                t0: r.t,
                on,
                off: 0.0,
                refs: refs(tr, r.t),
                switches: Vec::new(),
            });
        }
        let end = self.t_end();
        for k in 0..out.len() {
            out[k].off = out.get(k + 1).map_or(end, |n| n.on);
            out[k].switches = self.switches(&out[k]);
        }
        out
    }

    /// The branch switch times of each quad's reference in segment `s`, as
    /// the tracker switches: at a quad–ball event from the plan's start on
    /// whose ball is the quad's next planned one.
    fn switches(&self, s: &Segment<'_>) -> Vec<Vec<f64>> {
        s.refs
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let Some(l) = self.log else {
                    return r.impacts.iter().map(|m| m.0).collect();
                };
                let mut out = Vec::new();
                for e in l.events.iter().filter(|e| e.t >= s.t0) {
                    if let (EventKind::QuadBall, [Body::Quad(q), Body::Ball(j)]) =
                        (e.kind, &e.bodies[..])
                    {
                        if *q == i && r.impacts.get(out.len()).is_some_and(|m| m.1 == *j) {
                            out.push(e.t);
                        }
                    }
                }
                out
            })
            .collect()
    }

    fn first_sample_at_or_after(&self, t: f64) -> f64 {
        let Some(l) = self.log else { return t };
        let k = l.t.partition_point(|&s| s < t - 1e-12);
        l.t.get(k).copied().unwrap_or(t)
    }

    /// The last time of the run, or of the plan without one.
    pub fn t_end(&self) -> f64 {
        match (self.log, self.plan) {
            (Some(l), _) => l.t.last().copied().unwrap_or(0.0),
            (None, Some(p)) => p.t.last().copied().unwrap_or(0.0),
            (None, None) => 0.0,
        }
    }

    /// Whether any re-plan took effect.
    pub fn replanned(&self) -> bool {
        self.segments.len() > 1 || (self.plan.is_none() && !self.segments.is_empty())
    }

    /// (quad, ball, time) of every simulated quad–ball impact.
    pub fn simulated_impacts(&self) -> Vec<(usize, usize, f64)> {
        self.log
            .iter()
            .flat_map(|l| &l.events)
            .filter(|e| e.kind == EventKind::QuadBall)
            .filter_map(|e| match e.bodies[..] {
                [Body::Quad(i), Body::Ball(j)] => Some((i, j, e.t)),
                _ => None,
            })
            .collect()
    }

    /// (quad, ball, time) of the impacts that the plan in effect had when
    /// they were due: each segment's own, within its span.
    pub fn followed_impacts(&self) -> Vec<(usize, usize, f64)> {
        let mut out = Vec::new();
        let n = self.segments.len();
        for (k, s) in self.segments.iter().enumerate() {
            for m in &s.trajectory.impacts {
                let t = s.t0 + m.t;
                if t >= s.on - 1e-9 && (t < s.off || k + 1 == n) {
                    out.push((m.quad, m.ball, t));
                }
            }
        }
        out
    }

    /// The branch of quad i's reference in segment `s` at time `t`: how
    /// many of its planned impacts have happened.
    fn branch(&self, s: &Segment<'_>, i: usize, t: f64) -> usize {
        let n = s.switches[i].partition_point(|&at| at <= t);
        n.min(s.refs[i].branches.len().saturating_sub(1))
    }

    /// Quad i's reference state in segment `s` at `t`.
    pub fn quad_reference(&self, s: &Segment<'_>, i: usize, t: f64) -> QuadState {
        let b = self.branch(s, i, t);
        s.refs[i].branches[b].eval(t).0
    }

    /// Quad i's reference input in segment `s` at `t`.
    pub fn input_reference(&self, s: &Segment<'_>, i: usize, t: f64) -> sim::QuadInput {
        let b = self.branch(s, i, t);
        s.refs[i].branches[b].eval(t).1
    }

    /// The segment in effect at `t`.
    pub fn segment_at(&self, t: f64) -> Option<&Segment<'a>> {
        let k = self.segments.partition_point(|s| s.on <= t + 1e-12);
        self.segments.get(k.saturating_sub(1))
    }

    /// Ball j's planned state in trajectory `tr` (planned from `t0`) at `t`:
    /// the exact flight from the last knot at or before `t` (from its
    /// post-impact state at an impact knot).
    pub fn ball_reference(&self, tr: &Trajectory, t0: f64, j: usize, t: f64) -> BallState {
        let k = tr.t.partition_point(|&tk| t0 + tk <= t).saturating_sub(1);
        let from = tr.ball_leaving(j, k);
        ball_flight(&self.task.model.world, &from, t - (t0 + tr.t[k]))
    }

    /// Ball j's planned path in `tr` from `from` to `to` (absolute times):
    /// the knots and the arcs between them, `per_interval` points each.
    pub fn planned_ball_path(
        &self,
        tr: &Trajectory,
        t0: f64,
        j: usize,
        from: f64,
        to: f64,
    ) -> Vec<(f64, f64)> {
        const PER_INTERVAL: usize = 12;
        let mut out = Vec::new();
        let world = &self.task.model.world;
        for k in 0..tr.t.len() {
            let (a, b) = (
                t0 + tr.t[k],
                tr.t.get(k + 1).map_or(t0 + tr.t[k], |t| t0 + t),
            );
            if b < from || a > to {
                continue;
            }
            let x0 = tr.ball_leaving(j, k);
            let (lo, hi) = (a.max(from), b.min(to));
            for i in 0..=PER_INTERVAL {
                let t = lo + (hi - lo) * i as f64 / PER_INTERVAL as f64;
                let x = ball_flight(world, &x0, t - a);
                out.push((x[0], x[1]));
                if hi <= lo {
                    break;
                }
            }
        }
        out
    }

    /// Ball j's simulated path: its samples, with its positions at its
    /// events inserted in time order (the kinks fall between samples).
    pub fn simulated_ball_path(&self, j: usize) -> Vec<(f64, f64)> {
        let Some(l) = self.log else { return Vec::new() };
        let mut events = l
            .events
            .iter()
            .filter_map(|e| event_position(e, Body::Ball(j)).map(|p| (e.t, p)))
            .peekable();
        let mut out = Vec::with_capacity(l.t.len() + 8);
        for (t, x) in l.t.iter().zip(&l.balls[j]) {
            while let Some((_, p)) = events.next_if(|(te, _)| te <= t) {
                out.push(p);
            }
            out.push((x[0], x[1]));
        }
        out.extend(events.map(|(_, p)| p));
        out
    }

    /// Where to continue `body` from to reach `t`: the last sample at or
    /// before `t` (its index), or the state right after the last of the
    /// body's events since, and that time.
    fn continue_from<const N: usize>(
        &self,
        body: Body,
        samples: &[nalgebra::SVector<f64, N>],
        t: f64,
    ) -> Option<(usize, f64, nalgebra::SVector<f64, N>)> {
        let l = self.log?;
        let k = l.t.partition_point(|&s| s <= t).checked_sub(1)?;
        let after = l
            .events
            .iter()
            .rev()
            .find(|e| e.t > l.t[k] && e.t <= t && e.bodies.contains(&body));
        match after {
            Some(e) => Some((k, e.t, event_post(e, body)?)),
            None => Some((k, l.t[k], *samples.get(k)?)),
        }
    }

    /// The simulated state of quad i at `t`: from the last sample (or the
    /// last of its events) before `t`, integrated with the held input.
    pub fn quad_at(&self, i: usize, t: f64) -> Option<QuadState> {
        let l = self.log?;
        let (k, from, x) = self.continue_from(Body::Quad(i), &l.quads[i], t)?;
        if t <= from {
            return Some(x);
        }
        let model = &self.task.model;
        let u = &l.inputs[i][k];
        Some(quad_rk4_step(
            &model.quads[i],
            &model.world,
            &x,
            u,
            t - from,
        ))
    }

    /// The simulated state of ball j at `t`: the exact flight from the last
    /// sample (or the last of its events) before `t`.
    pub fn ball_at(&self, j: usize, t: f64) -> Option<BallState> {
        let l = self.log?;
        let (_, from, x) = self.continue_from(Body::Ball(j), &l.balls[j], t)?;
        Some(ball_flight(&self.task.model.world, &x, t - from))
    }
}

/// The position of `body` at event `e`, if it took part.
pub(super) fn event_position(e: &sim::hybrid::Event, body: Body) -> Option<(f64, f64)> {
    let i = e.bodies.iter().position(|b| *b == body)?;
    let x = e.pre.get(i)?;
    Some((*x.first()?, *x.get(1)?))
}

/// The state of `body` right after event `e`, if it took part.
fn event_post<const N: usize>(
    e: &sim::hybrid::Event,
    body: Body,
) -> Option<nalgebra::SVector<f64, N>> {
    let i = e.bodies.iter().position(|b| *b == body)?;
    let x = e.post.get(i)?;
    (x.len() == N).then(|| nalgebra::SVector::<f64, N>::from_column_slice(x))
}
