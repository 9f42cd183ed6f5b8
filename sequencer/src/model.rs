//! The abstract model (see the crate docs for its equations): the task's
//! constants ([`Ctx`]), a discrete choice ([`Choice`]), its structure
//! ([`Structure`]), and the one builder ([`build`]) of the MILP and of the
//! LP of a fixed choice.

// Index loops over (quad, ball, slot) read as the model's sums.
#![allow(clippy::needless_range_loop)]

use crate::program::{Aff, Program};
use crate::{SequencerError, SequencerSettings};
use serde::{Deserialize, Serialize};
use trajopt::{ContactMode, Task};

/// One impact of the abstract model: `quad` hits `ball` at slot `slot`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct SlotImpact {
    /// Slot index (time `slot · dt`).
    pub slot: usize,
    /// Quad index.
    pub quad: usize,
    /// Ball index.
    pub ball: usize,
}

/// A discrete choice of the abstract model: the impacts and the end slot.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Choice {
    /// The impacts, sorted by (slot, quad, ball).
    pub impacts: Vec<SlotImpact>,
    /// The end slot (final time `end · dt`).
    pub end: usize,
}

/// The structure of a sequence: for each ball, the quads that serve it, in
/// time order. Two candidates are *structurally distinct* when their
/// structures differ (timing alone does not count).
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Structure(pub Vec<Vec<usize>>);

impl Choice {
    /// Sorts the impacts.
    pub fn normalized(mut self) -> Self {
        self.impacts.sort();
        self
    }
    /// Its structure, for `balls` balls.
    pub fn structure(&self, balls: usize) -> Structure {
        let mut s = vec![Vec::new(); balls];
        let mut imps = self.impacts.clone();
        imps.sort();
        for m in imps {
            if let Some(l) = s.get_mut(m.ball) {
                l.push(m.quad);
            }
        }
        Structure(s)
    }
}

#[derive(Debug, Clone)]
pub(crate) struct QuadC {
    pub h: f64,
    pub w: f64,
    pub y_min: f64,
    pub y_max: f64,
    pub v_max: f64,
    /// Upper bound of `a_y + g` (thrust along the normal at the tilt bound).
    pub a_n: f64,
    /// `tan pitch_max`: the acceleration cone.
    pub tan_acc: f64,
    /// `tan(cone_fraction · pitch_max)`: the kick cone.
    pub tan_cone: f64,
    pub start: [f64; 4],
    pub goal: Option<[f64; 4]>,
}

#[derive(Debug, Clone)]
pub(crate) struct BallC {
    pub r: f64,
    pub y_min: f64,
    /// Highest a ball can be (bounds only).
    pub y_hi: f64,
    pub u_max: f64,
    /// Largest downward speed at an impact.
    pub v_fall: f64,
    /// Largest launch speed after an impact (the apex bound).
    pub v_up: f64,
    pub start: [f64; 4],
    /// Goal box centre and shrunk half-width.
    pub goal: [f64; 2],
    pub tol: f64,
    /// Velocity box centre and shrunk half-width.
    pub goal_vel: Option<([f64; 2], f64)>,
}

/// The task's constants in the abstract model.
#[derive(Debug, Clone)]
pub(crate) struct Ctx {
    pub nq: usize,
    pub nb: usize,
    /// Last slot index S (slots `0..=S`).
    pub slots: usize,
    /// Slot times `t_0 = 0 < t_1 < … < t_S`.
    pub times: Vec<f64>,
    /// `back[s]`: the latest slot at least `impact_gap` before slot `s`.
    pub back: Vec<Option<usize>>,
    /// `earliest[k]`: the earliest slot of a ball's k-th impact.
    pub earliest: Vec<usize>,
    pub end_min: usize,
    pub end_max: usize,
    /// Impacts per ball at most.
    pub ranks: usize,
    pub max_impacts: usize,
    pub g: f64,
    pub quads: Vec<QuadC>,
    pub balls: Vec<BallC>,
    /// `[q][b]`: `(c, recoil)`: `Δv_y + ξ = c (v_qy − v_by)`, `Δv_q = −recoil Δv_b`.
    pub law: Vec<Vec<(f64, f64)>>,
    pub x_lo: f64,
    pub x_hi: f64,
    pub y_cap: f64,
    /// Ordered pairs `(left, right, min centre distance)`.
    pub order: Vec<(usize, usize, f64)>,
    pub offset_max: f64,
    pub w_min: f64,
    pub clearance: f64,
    pub set: SequencerSettings,
}

fn invalid(name: &str, value: String, expected: &str) -> SequencerError {
    SequencerError::Invalid {
        name: name.into(),
        value,
        expected: expected.into(),
    }
}

fn finite_pos(name: &str, v: f64) -> Result<(), SequencerError> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(invalid(name, v.to_string(), "finite, > 0"))
    }
}

impl Ctx {
    /// The constants of `task` under `set`; `Ok(None)` when the time grid
    /// has no room for a plan (then nothing is feasible).
    pub fn new(task: &Task, set: &SequencerSettings) -> Result<Option<Ctx>, SequencerError> {
        set.validate()?;
        let model = &task.model;
        let (nq, nb) = (model.quads.len(), model.balls.len());
        if nq == 0 || nb == 0 {
            return Err(invalid(
                "task bodies",
                format!("{nq} quads, {nb} balls"),
                "at least one of each",
            ));
        }
        if task.start.quads.len() != nq
            || task.start.balls.len() != nb
            || task.ball_goals.len() != nb
            || task.quad_goals.len() != nq
        {
            return Err(invalid(
                "task",
                "mismatched lengths".into(),
                "one start and goal per body",
            ));
        }
        if !task.start.is_finite() {
            return Err(invalid("start", "non-finite".into(), "finite states"));
        }
        let g = model.world.gravity;
        finite_pos("gravity", g)?;
        let ground = model.world.ground;
        if !ground.is_finite() {
            return Err(invalid("ground", ground.to_string(), "finite"));
        }
        if !(task.duration_max.is_finite() && task.duration_max > 0.0 && task.duration_max <= 1e4) {
            return Err(invalid(
                "duration_max",
                task.duration_max.to_string(),
                "finite, in (0, 1e4]",
            ));
        }
        if !(task.duration_min.is_finite()
            && task.duration_min >= 0.0
            && task.duration_min <= task.duration_max)
        {
            return Err(invalid(
                "duration_min",
                task.duration_min.to_string(),
                "in [0, duration_max]",
            ));
        }
        for (i, q) in model.quads.iter().enumerate() {
            for (n, v) in [
                ("mass", q.mass),
                ("inertia", q.inertia),
                ("half_width", q.half_width),
                ("half_height", q.half_height),
                ("thrust_max", q.thrust_max),
                ("pitch_max", q.pitch_max),
            ] {
                finite_pos(&format!("quads[{i}].{n}"), v)?;
            }
            if q.pitch_max >= 1.5 {
                return Err(invalid(
                    &format!("quads[{i}].pitch_max"),
                    q.pitch_max.to_string(),
                    "< 1.5 rad",
                ));
            }
        }
        for (j, b) in model.balls.iter().enumerate() {
            for (n, v) in [("mass", b.mass), ("radius", b.radius)] {
                finite_pos(&format!("balls[{j}].{n}"), v)?;
            }
            if !(b.restitution > 0.0 && b.restitution <= 1.0) {
                return Err(invalid(
                    &format!("balls[{j}].restitution"),
                    b.restitution.to_string(),
                    "in (0, 1]",
                ));
            }
        }
        for (j, bg) in task.ball_goals.iter().enumerate() {
            let ok = bg.position.iter().all(|v| v.is_finite())
                && bg.tolerance.is_finite()
                && bg.tolerance >= 0.0
                && bg.velocity.is_none_or(|v| v.iter().all(|x| x.is_finite()))
                && bg.velocity_tolerance.is_finite()
                && bg.velocity_tolerance >= 0.0;
            if !ok {
                return Err(invalid(
                    &format!("ball_goals[{j}]"),
                    format!("{bg:?}"),
                    "finite, tolerances ≥ 0",
                ));
            }
        }
        for (i, qg) in task.quad_goals.iter().enumerate() {
            if qg.is_some_and(|q| q.iter().any(|v| !v.is_finite())) {
                return Err(invalid(
                    &format!("quad_goals[{i}]"),
                    "non-finite".into(),
                    "finite",
                ));
            }
        }

        // Time grid (see the crate docs): uniform, plus each ball's free-fall
        // time to each quad's starting contact height.
        let t_max = task.duration_max.min(set.knots as f64 * set.h_max);
        let delta = set.slot.max(task.duration_max / set.max_slots as f64);
        let mut pts: Vec<(f64, u8)> = vec![(0.0, 10)];
        for k in 1..=set.max_slots.max(1) * 2 {
            let t = k as f64 * delta;
            if t > t_max + 1e-9 {
                break;
            }
            pts.push((t.min(t_max), 1));
        }
        pts.push((t_max, 5));
        for (b, bs) in task.start.balls.iter().enumerate() {
            for (q, qs) in task.start.quads.iter().enumerate() {
                let y = qs[1] + model.quads[q].half_height + model.balls[b].radius;
                // y0 + v0 t − g t²/2 = y, the later (descending) root.
                let disc = bs[3] * bs[3] + 2.0 * g * (bs[1] - y);
                if disc >= 0.0 {
                    let t = (bs[3] + disc.sqrt()) / g;
                    if t > 1e-6 && t < t_max {
                        pts.push((t, 3));
                    }
                }
            }
        }
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut times_p: Vec<(f64, u8)> = Vec::with_capacity(pts.len());
        for pt in pts {
            match times_p.last_mut() {
                Some(last) if pt.0 - last.0 < 0.25 * delta => {
                    if pt.1 > last.1 && last.1 != 10 {
                        *last = pt;
                    }
                }
                _ => times_p.push(pt),
            }
        }
        let times: Vec<f64> = times_p.iter().map(|p| p.0).collect();
        let slots = times.len() - 1;
        let end_min = (1..=slots)
            .find(|&s| times[s] >= task.duration_min - 1e-9)
            .unwrap_or(slots + 1);
        let end_max = slots;
        if slots < 1 || end_min > end_max {
            return Ok(None);
        }
        let back: Vec<Option<usize>> = times
            .iter()
            .map(|&t| times.iter().rposition(|&u| u <= t - set.impact_gap + 1e-9))
            .collect();
        // Earliest slot of each rank (impacts at slots 1..S−1).
        let mut earliest = Vec::new();
        let mut s_k = 1;
        while s_k < slots && earliest.len() < set.max_impacts_per_ball.min(set.max_impacts) {
            earliest.push(s_k);
            let next = (s_k + 1..slots).find(|&s| back[s].is_some_and(|b| b >= s_k));
            match next {
                Some(n) => s_k = n,
                None => break,
            }
        }
        let ranks = earliest.len();

        // Space.
        let xs = task
            .start
            .quads
            .iter()
            .map(|q| q[0])
            .chain(task.start.balls.iter().map(|b| b[0]))
            .chain(task.ball_goals.iter().map(|b| b.position[0]))
            .chain(task.quad_goals.iter().flatten().map(|q| q[0]));
        let (mut x_lo, mut x_hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for x in xs {
            x_lo = x_lo.min(x);
            x_hi = x_hi.max(x);
        }
        x_lo -= set.arena_margin;
        x_hi += set.arena_margin;
        let ys = task
            .start
            .quads
            .iter()
            .map(|q| q[1])
            .chain(task.start.balls.iter().map(|b| b[1]))
            .chain(task.ball_goals.iter().map(|b| b.position[1]))
            .chain(task.quad_goals.iter().flatten().map(|q| q[1]));
        let y_cap = ys.fold(f64::NEG_INFINITY, f64::max) + set.apex_margin;

        let max_radius = model.balls.iter().map(|b| b.radius).fold(0.0, f64::max);
        let quads: Vec<QuadC> = model
            .quads
            .iter()
            .zip(&task.start.quads)
            .zip(&task.quad_goals)
            .map(|((p, s), goal)| {
                let tan_acc = p.pitch_max.tan();
                let a_n = (2.0 * p.thrust_max * set.thrust_fraction / p.mass * p.pitch_max.cos())
                    .max(g * 1.05);
                let y_min = (ground
                    + p.half_height * p.pitch_max.cos()
                    + p.half_width * p.pitch_max.sin()
                    + set.ground_clearance)
                    .min(s[1]);
                QuadC {
                    h: p.half_height,
                    w: p.half_width,
                    y_min,
                    y_max: (y_cap - p.half_height - max_radius).max(s[1]),
                    v_max: set.quad_speed_max.max(s[3].abs()).max(s[4].abs()),
                    a_n,
                    tan_acc,
                    tan_cone: (set.cone_fraction * p.pitch_max).tan(),
                    start: [s[0], s[1], s[3], s[4]],
                    goal: goal.map(|q| [q[0], q[1], q[3], q[4]]),
                }
            })
            .collect();
        let shrink = 1.0 - set.goal_margin;
        let balls: Vec<BallC> = model
            .balls
            .iter()
            .zip(&task.start.balls)
            .zip(&task.ball_goals)
            .map(|((p, s), goal)| {
                let y_min = (ground + p.radius + set.ground_clearance).min(s[1]);
                // Apexes stay below y_cap: launch and impact speeds are bounded by a
                // flight from y_cap to the lowest contact height.
                let y_hi = (s[1] + s[3].max(0.0).powi(2) / (2.0 * g)).max(y_cap);
                let v_fall = (2.0 * g * (y_hi - y_min).max(0.0)).sqrt();
                let v_up = (2.0 * g * (y_cap - y_min).max(0.0)).sqrt();
                BallC {
                    r: p.radius,
                    y_min,
                    y_hi,
                    u_max: set.ball_speed_max.max(s[2].abs()),
                    v_fall,
                    v_up,
                    start: [s[0], s[1], s[2], s[3]],
                    goal: [goal.position[0], goal.position[1]],
                    tol: goal.tolerance * shrink,
                    goal_vel: goal
                        .velocity
                        .map(|v| ([v[0], v[1]], goal.velocity_tolerance * shrink)),
                }
            })
            .collect();
        let law = model
            .quads
            .iter()
            .map(|q| {
                model
                    .balls
                    .iter()
                    .map(|b| {
                        (
                            (1.0 + b.restitution) * q.mass / (q.mass + b.mass),
                            b.mass / q.mass,
                        )
                    })
                    .collect()
            })
            .collect();

        // Fixed left-to-right order for pairs that start (and, where both
        // have goals, end) apart in x by their widths and the separation.
        let mut idx: Vec<usize> = (0..nq).collect();
        idx.sort_by(|&a, &b| quads[a].start[0].total_cmp(&quads[b].start[0]));
        let mut order = Vec::new();
        for (ia, &a) in idx.iter().enumerate() {
            for &b in &idx[ia + 1..] {
                let d = quads[a].w + quads[b].w + set.quad_separation;
                let starts_apart = quads[b].start[0] - quads[a].start[0] >= d - 1e-9;
                let ends_ok = match (quads[a].goal, quads[b].goal) {
                    (Some(ga), Some(gb)) => gb[0] - ga[0] >= d - 1e-9,
                    _ => true,
                };
                if starts_apart && ends_ok {
                    order.push((a, b, d));
                }
            }
        }
        let offset_max = match set.contact {
            ContactMode::Center => 0.0,
            ContactMode::Free => model
                .quads
                .iter()
                .map(|q| q.half_width - set.contact_margin)
                .fold(set.offset_max, f64::min)
                .max(0.0),
        };
        Ok(Some(Ctx {
            nq,
            nb,
            slots,
            times,
            back,
            earliest,
            end_min,
            end_max,
            ranks,
            max_impacts: set.max_impacts,
            g,
            quads,
            balls,
            law,
            x_lo,
            x_hi,
            y_cap,
            order,
            offset_max,
            w_min: set.approach_speed_min,
            clearance: set.clearance,
            set: set.clone(),
        }))
    }

    /// Time of slot `s`.
    pub fn t(&self, s: usize) -> f64 {
        self.times[s.min(self.slots)]
    }

    /// Length of the interval after slot `s`, s.
    pub fn dt(&self, s: usize) -> f64 {
        self.t(s + 1) - self.t(s)
    }

    /// The slot nearest to time `t`.
    pub fn slot_of(&self, t: f64) -> usize {
        let mut best = 0;
        for (s, &u) in self.times.iter().enumerate() {
            if (u - t).abs() < (self.times[best] - t).abs() {
                best = s;
            }
        }
        best
    }

    /// Whether `c` obeys the model's combinatorial rules (the same rules
    /// the MILP's rank rows encode): impacts at slots `1 ≤ s < end`, at
    /// most `ranks` per ball and `max_impacts` in all, and at least `gap`
    /// slots between two impacts of one quad and between two on one ball.
    pub fn valid(&self, c: &Choice) -> bool {
        if c.end < self.end_min || c.end > self.end_max || c.impacts.len() > self.max_impacts {
            return false;
        }
        let mut per_ball = vec![Vec::new(); self.nb];
        let mut per_quad = vec![Vec::new(); self.nq];
        for m in &c.impacts {
            if m.quad >= self.nq || m.ball >= self.nb || m.slot < 1 || m.slot >= c.end {
                return false;
            }
            per_ball[m.ball].push(m.slot);
            per_quad[m.quad].push(m.slot);
        }
        let gap = self.set.impact_gap - 1e-9;
        let spaced = |v: &mut Vec<usize>| {
            v.sort_unstable();
            v.windows(2).all(|w| self.t(w[1]) - self.t(w[0]) >= gap)
        };
        per_ball
            .iter_mut()
            .all(|v| v.len() <= self.ranks && spaced(v))
            && per_quad.iter_mut().all(spaced)
    }
}

/// Column indices of the abstract model's continuous variables.
#[derive(Debug, Clone)]
pub(crate) struct Layout {
    /// `[b][s]`: `[x, y, u, v]` (pre-impact).
    pub ball: Vec<Vec<[usize; 4]>>,
    /// `[q][s]`: `[x, y, ẋ, ẏ]` (pre-impact).
    pub quad: Vec<Vec<[usize; 4]>>,
    /// `[q][b][s]`: `[Δv_x, Δv_y, ξ, w]` where an impact may happen.
    pub triple: Vec<Vec<Vec<Option<[usize; 4]>>>>,
    /// The MILP's rank binaries `[b][k][q][s]`.
    pub rank: Vec<Vec<Vec<Vec<Option<usize>>>>>,
    /// The MILP's end binaries, per slot.
    pub end: Vec<Option<usize>>,
    /// `z[q][b][s]`: the impact indicator.
    pub z: Vec<Vec<Vec<Aff>>>,
}

impl Layout {
    fn ball_col(&self, b: usize, s: usize, k: usize) -> usize {
        self.ball[b][s][k]
    }
    fn quad_col(&self, q: usize, s: usize, k: usize) -> usize {
        self.quad[q][s][k]
    }
}

/// What the builder builds.
pub(crate) enum Mode<'a> {
    /// The MILP: rank and end binaries.
    Milp,
    /// The LP of one discrete choice.
    Fixed(&'a Choice),
}

/// Tangent points of the flight-cost envelope, per unit of the launch-speed bound.
const TANGENTS: [f64; 6] = [0.15, 0.3, 0.45, 0.6, 0.8, 1.0];

/// `lo·z ≤ x ≤ hi·z` (the perspective of a bound).
fn scaled_bounds(p: &mut Program, x: usize, z: &Aff, lo: f64, hi: f64) {
    let mut r = Aff::var(x);
    r.add_aff(z, -hi);
    p.le0(&r);
    let mut r = Aff::default();
    r.add(x, -1.0).add_aff(z, lo);
    p.le0(&r);
}

/// A fresh column `x` with `lo·z ≤ x ≤ hi·z`; for a constant `z` plain bounds.
fn scaled_col(p: &mut Program, z: &Aff, lo: f64, hi: f64) -> usize {
    if z.is_const() {
        return p.col(lo * z.c, hi * z.c);
    }
    let x = p.col(lo.min(0.0), hi.max(0.0));
    scaled_bounds(p, x, z, lo, hi);
    x
}

/// Builds the abstract model (the crate docs state it).
pub(crate) fn build(ctx: &Ctx, mode: &Mode) -> (Program, Layout) {
    let mut p = Program::default();
    let (nq, nb, n) = (ctx.nq, ctx.nb, ctx.slots);
    let g = ctx.g;

    // Discrete part: z[q][b][s], e[s].
    let mut rank = vec![vec![vec![vec![None; n + 1]; nq]; ctx.ranks]; nb];
    let mut end_cols = vec![None; n + 1];
    let mut z = vec![vec![vec![Aff::default(); n + 1]; nb]; nq];
    let mut e = vec![Aff::default(); n + 1];
    match mode {
        Mode::Fixed(c) => {
            for m in &c.impacts {
                z[m.quad][m.ball][m.slot] = Aff::konst(1.0);
            }
            e[c.end] = Aff::konst(1.0);
        }
        Mode::Milp => {
            for s in ctx.end_min..=ctx.end_max {
                let c = p.binary();
                end_cols[s] = Some(c);
                e[s] = Aff::var(c);
            }
            for (b, rb) in rank.iter_mut().enumerate() {
                for (k, rk) in rb.iter_mut().enumerate() {
                    for (q, rq) in rk.iter_mut().enumerate() {
                        for (s, cell) in rq.iter_mut().enumerate().take(n).skip(ctx.earliest[k]) {
                            let c = p.binary();
                            *cell = Some(c);
                            z[q][b][s].add(c, 1.0);
                        }
                    }
                }
            }
        }
    }
    let possible = |zi: &Aff| !(zi.is_const() && zi.c < 0.5);
    // A[s] = Σ_{s' ≤ s} e[s'] (the end is at or before s).
    let mut ended = vec![Aff::default(); n + 1];
    {
        let mut acc = Aff::default();
        for s in 0..=n {
            acc.add_aff(&e[s], 1.0);
            ended[s] = acc.clone();
        }
    }

    // Continuous states, with bounds valid over the whole horizon: impacts
    // only raise a ball's vertical speed, so `v(s) ≥ v0 − g t` and
    // `y(s) ≥ y0 + v0 t − g t²/2`.
    let mut ball = Vec::with_capacity(nb);
    for bc in &ctx.balls {
        let st = bc.start;
        let mut v = Vec::with_capacity(n + 1);
        for s in 0..=n {
            if s == 0 {
                v.push([
                    p.col(st[0], st[0]),
                    p.col(st[1], st[1]),
                    p.col(st[2], st[2]),
                    p.col(st[3], st[3]),
                ]);
            } else {
                let t = ctx.t(s);
                let y_lo = bc.y_min.min(st[1] + st[3] * t - 0.5 * g * t * t);
                v.push([
                    p.col(
                        ctx.x_lo.min(st[0]) - bc.u_max * t,
                        ctx.x_hi.max(st[0]) + bc.u_max * t,
                    ),
                    p.col(y_lo, bc.y_hi),
                    p.col(-bc.u_max, bc.u_max),
                    p.col((st[3] - g * t).min(-bc.v_fall), bc.v_up.max(st[3])),
                ]);
            }
        }
        ball.push(v);
    }
    let mut quad = Vec::with_capacity(nq);
    let mut acc = Vec::with_capacity(nq);
    for qc in &ctx.quads {
        let mut v = Vec::with_capacity(n + 1);
        let mut a = Vec::with_capacity(n);
        for s in 0..=n {
            if s == 0 {
                let st = qc.start;
                v.push([
                    p.col(st[0], st[0]),
                    p.col(st[1], st[1]),
                    p.col(st[2], st[2]),
                    p.col(st[3], st[3]),
                ]);
            } else {
                v.push([
                    p.col(ctx.x_lo.min(qc.start[0]), ctx.x_hi.max(qc.start[0])),
                    p.col(qc.y_min, qc.y_max),
                    p.col(-qc.v_max, qc.v_max),
                    p.col(-qc.v_max, qc.v_max),
                ]);
            }
            if s < n {
                let ax_max = qc.tan_acc * qc.a_n;
                let mut half = || [p.col(-ax_max, ax_max), p.col(-g, qc.a_n - g)];
                a.push([half(), half()]);
            }
        }
        quad.push(v);
        acc.push(a);
    }

    // Impacts, in convex-hull form: each possible impact (q, b, s) has its
    // own copies of the ball's and the quad's states at s, scaled by z, on
    // which the impact's rows are homogeneous; the states are the sum of the
    // copies and of a "no impact" copy scaled by 1 − Σ z.
    let mut triple = vec![vec![vec![None; n + 1]; nb]; nq];
    // Per ball and slot: Σ_q copies of (x, y, v); per quad and slot: Σ_b copies of (x, y, ẏ).
    let mut ball_parts = vec![vec![[Aff::default(), Aff::default(), Aff::default()]; n + 1]; nb];
    let mut quad_parts = vec![vec![[Aff::default(), Aff::default(), Aff::default()]; n + 1]; nq];
    let mut ball_z = vec![vec![Aff::default(); n + 1]; nb];
    let mut quad_z = vec![vec![Aff::default(); n + 1]; nq];
    for q in 0..nq {
        let qc = &ctx.quads[q];
        for b in 0..nb {
            let bc = &ctx.balls[b];
            let (c, _) = ctx.law[q][b];
            let w_max = qc.v_max + bc.v_fall;
            let dy_max = c * w_max;
            let tc = qc.tan_cone;
            for s in 1..n {
                let zi = z[q][b][s].clone();
                if !possible(&zi) {
                    continue;
                }
                ball_z[b][s].add_aff(&zi, 1.0);
                quad_z[q][s].add_aff(&zi, 1.0);
                let hr = qc.h + bc.r;
                let bx = scaled_col(&mut p, &zi, ctx.x_lo, ctx.x_hi);
                let by = scaled_col(&mut p, &zi, qc.y_min + hr, qc.y_max + hr);
                let bv = scaled_col(&mut p, &zi, -bc.v_fall, bc.v_up);
                let qx = scaled_col(&mut p, &zi, ctx.x_lo, ctx.x_hi);
                let qy = scaled_col(&mut p, &zi, qc.y_min, qc.y_max);
                let qv = scaled_col(&mut p, &zi, -qc.v_max, qc.v_max);
                for (k, col) in [bx, by, bv].into_iter().enumerate() {
                    ball_parts[b][s][k].add(col, 1.0);
                }
                for (k, col) in [qx, qy, qv].into_iter().enumerate() {
                    quad_parts[q][s][k].add(col, 1.0);
                }
                let dx = scaled_col(&mut p, &zi, -tc * dy_max, tc * dy_max);
                let dy = scaled_col(&mut p, &zi, 0.0, dy_max);
                let xi = scaled_col(&mut p, &zi, 0.0, tc * tc * dy_max);
                let w = scaled_col(&mut p, &zi, ctx.w_min, w_max);
                triple[q][b][s] = Some([dx, dy, xi, w]);
                // Geometry: the ball on the top face.
                let mut r = Aff::var(by);
                r.add(qy, -1.0).add_aff(&zi, -hr);
                p.eq0(&r);
                for sg in [1.0, -1.0] {
                    let mut r = Aff::default();
                    r.add(bx, sg).add(qx, -sg).add_aff(&zi, -ctx.offset_max);
                    p.le0(&r);
                }
                // Approach speed w = ẏ_q − v_b ≥ w_min (in the bounds).
                let mut r = Aff::var(w);
                r.add(qv, -1.0).add(bv, 1.0);
                p.eq0(&r);
                // Vertical law dy + ξ = c w; cone |dx| ≤ tc dy; tilt loss
                // tangents ξ ≥ ±2 r dx − r² dy and ξ ≤ tc² dy.
                let mut r = Aff::default();
                r.add(dy, 1.0).add(xi, 1.0).add(w, -c);
                p.eq0(&r);
                p.le0(Aff::var(dx).add(dy, -tc));
                p.le0(Aff::default().add(dx, -1.0).add(dy, -tc));
                p.le0(Aff::var(xi).add(dy, -tc * tc));
                for k in 1..=4 {
                    let rr = tc * k as f64 / 4.0;
                    for sg in [1.0, -1.0] {
                        let mut t = Aff::default();
                        t.add(dx, 2.0 * rr * sg).add(dy, -rr * rr).add(xi, -1.0);
                        p.le0(&t);
                    }
                }
                // Flight cost φ ≥ (2/3) v⁺³ / g, v⁺ = v_b + dy the launch
                // speed (perspective tangents).
                let phi = scaled_col(&mut p, &zi, 0.0, f64::INFINITY);
                let up = bc.v_up.max(1e-3);
                for f in TANGENTS {
                    let vi = f * up;
                    let mut t = Aff::default();
                    t.add(bv, 2.0 * vi * vi / g)
                        .add(dy, 2.0 * vi * vi / g)
                        .add_aff(&zi, -4.0 / 3.0 * vi * vi * vi / g)
                        .add(phi, -1.0);
                    p.le0(&t);
                }
                // Apex below y_cap: y + (v⁺)²/(2g) ≤ y_cap (tangents of the
                // parabola's height, in perspective form).
                for f in [0.25, 0.5, 0.75, 1.0] {
                    let vi = f * up;
                    let mut t = Aff::var(by);
                    t.add(bv, vi / g)
                        .add(dy, vi / g)
                        .add_aff(&zi, -vi * vi / (2.0 * g) - ctx.y_cap);
                    p.le0(&t);
                }
                p.cost(&Aff::var(phi), ctx.set.cost_flight);
                p.cost(&Aff::var(xi), ctx.set.cost_tilt);
                p.cost(&Aff::var(w), ctx.set.cost_hit);
                p.cost(&zi, ctx.set.cost_impact);
            }
        }
    }
    // States = impact copies + the no-impact copy.
    for b in 0..nb {
        for s in 1..n {
            let zs = &ball_z[b][s];
            if zs.terms.is_empty() && zs.c == 0.0 {
                continue;
            }
            let mut none = Aff::konst(1.0);
            none.add_aff(zs, -1.0);
            for k in 0..3 {
                let col = [ball[b][s][0], ball[b][s][1], ball[b][s][3]][k];
                let (lo, hi) = (p.cols[col].lo, p.cols[col].hi);
                let mut r = Aff::var(col);
                r.add_aff(&ball_parts[b][s][k], -1.0);
                if !none.is_const() || none.c > 0.5 {
                    let o = scaled_col(&mut p, &none, lo, hi);
                    r.add(o, -1.0);
                }
                p.eq0(&r);
            }
        }
    }
    for q in 0..nq {
        for s in 1..n {
            let zs = &quad_z[q][s];
            if zs.terms.is_empty() && zs.c == 0.0 {
                continue;
            }
            let mut none = Aff::konst(1.0);
            none.add_aff(zs, -1.0);
            for k in 0..3 {
                let col = [quad[q][s][0], quad[q][s][1], quad[q][s][3]][k];
                let (lo, hi) = (p.cols[col].lo, p.cols[col].hi);
                let mut r = Aff::var(col);
                r.add_aff(&quad_parts[q][s][k], -1.0);
                if !none.is_const() || none.c > 0.5 {
                    let o = scaled_col(&mut p, &none, lo, hi);
                    r.add(o, -1.0);
                }
                p.eq0(&r);
            }
        }
    }

    // Ball flights: exactly ballistic between slots, over the whole horizon.
    for b in 0..nb {
        for s in 0..n {
            let dt = ctx.dt(s);
            let [x0, y0, u0, v0] = ball[b][s];
            let [x1, y1, u1, v1] = ball[b][s + 1];
            let mut up = Aff::var(u0);
            let mut vp = Aff::var(v0);
            for tq in triple.iter() {
                if let Some([dx, dy, _, _]) = tq[b][s] {
                    up.add(dx, 1.0);
                    vp.add(dy, 1.0);
                }
            }
            let mut r = Aff::var(x1);
            r.add(x0, -1.0).add_aff(&up, -dt);
            p.eq0(&r);
            let mut r = Aff::var(y1);
            r.add(y0, -1.0).add_aff(&vp, -dt).add_c(0.5 * g * dt * dt);
            p.eq0(&r);
            let mut r = Aff::var(u1);
            r.add_aff(&up, -1.0);
            p.eq0(&r);
            let mut r = Aff::var(v1);
            r.add_aff(&vp, -1.0).add_c(g * dt);
            p.eq0(&r);
        }
    }
    // Quads: double integrators with recoil at impacts.
    for q in 0..nq {
        let qc = &ctx.quads[q];
        for s in 0..n {
            let dt = ctx.dt(s);
            let [x0, y0, u0, v0] = quad[q][s];
            let [x1, y1, u1, v1] = quad[q][s + 1];
            // Two accelerations per slot interval, one per half:
            // x(s+1) = x + δ ẋ⁺ + (3 a₁ + a₂) δ²/8, ẋ(s+1) = ẋ⁺ + (a₁ + a₂) δ/2.
            let [[ax1, ay1], [ax2, ay2]] = acc[q][s];
            let mut up = Aff::var(u0);
            let mut vp = Aff::var(v0);
            for b in 0..nb {
                if let Some([dx, dy, _, _]) = triple[q][b][s] {
                    let (_, rec) = ctx.law[q][b];
                    up.add(dx, -rec);
                    vp.add(dy, -rec);
                }
            }
            let d2 = dt * dt / 8.0;
            let mut r = Aff::var(x1);
            r.add(x0, -1.0)
                .add_aff(&up, -dt)
                .add(ax1, -3.0 * d2)
                .add(ax2, -d2);
            p.eq0(&r);
            let mut r = Aff::var(y1);
            r.add(y0, -1.0)
                .add_aff(&vp, -dt)
                .add(ay1, -3.0 * d2)
                .add(ay2, -d2);
            p.eq0(&r);
            let mut r = Aff::var(u1);
            r.add_aff(&up, -1.0).add(ax1, -0.5 * dt).add(ax2, -0.5 * dt);
            p.eq0(&r);
            let mut r = Aff::var(v1);
            r.add_aff(&vp, -1.0).add(ay1, -0.5 * dt).add(ay2, -0.5 * dt);
            p.eq0(&r);
            // Thrust cone: |a_x| ≤ tan(pitch_max) (a_y + g).
            for [ax, ay] in acc[q][s] {
                for sg in [1.0, -1.0] {
                    let mut r = Aff::default();
                    r.add(ax, sg).add(ay, -qc.tan_acc).add_c(-qc.tan_acc * g);
                    p.le0(&r);
                }
            }
        }
    }
    // Quads keep their left-to-right order.
    for &(a, b, d) in &ctx.order {
        for s in 1..=n {
            let mut r = Aff::var(quad[a][s][0]);
            r.add(quad[b][s][0], -1.0).add_c(d);
            p.le0(&r);
        }
    }
    // Goals at the end slot, in hull form: the state at s is the sum of a
    // copy in e_s·(goal box) and a copy in (1 − e_s)·(its bounds).
    for s in ctx.end_min..=ctx.end_max {
        let es = e[s].clone();
        if !possible(&es) {
            continue;
        }
        let mut not_e = Aff::konst(1.0);
        not_e.add_aff(&es, -1.0);
        for (b, bc) in ctx.balls.iter().enumerate() {
            let mut fin = [0usize; 4];
            for k in 0..4 {
                let col = ball[b][s][k];
                let (lo, hi) = (p.cols[col].lo, p.cols[col].hi);
                let (glo, ghi) = match k {
                    0 | 1 => (bc.goal[k] - bc.tol, bc.goal[k] + bc.tol),
                    _ => match bc.goal_vel {
                        Some((v, tol)) => (v[k - 2] - tol, v[k - 2] + tol),
                        None => (lo, hi),
                    },
                };
                let f = scaled_col(&mut p, &es, glo.max(lo), ghi.min(hi));
                fin[k] = f;
                let mut r = Aff::var(col);
                r.add(f, -1.0);
                if !not_e.is_const() || not_e.c > 0.5 {
                    let o = scaled_col(&mut p, &not_e, lo, hi);
                    r.add(o, -1.0);
                }
                p.eq0(&r);
            }
            // Final speed |u| + |v| (perspective: on the final copy).
            let sigma = scaled_col(&mut p, &es, 0.0, bc.u_max + bc.v_fall.max(bc.v_up) + 100.0);
            for su in [1.0, -1.0] {
                for sv in [1.0, -1.0] {
                    let mut r = Aff::default();
                    r.add(fin[2], su).add(fin[3], sv).add(sigma, -1.0);
                    p.le0(&r);
                }
            }
            p.cost(&Aff::var(sigma), ctx.set.cost_goal_speed);
        }
        for (q, qc) in ctx.quads.iter().enumerate() {
            if let Some(goal) = qc.goal {
                for k in 0..4 {
                    // x(s) − e_s goal ∈ (1 − e_s)·bounds.
                    let col = quad[q][s][k];
                    let (lo, hi) = (p.cols[col].lo, p.cols[col].hi);
                    let mut r = Aff::var(col);
                    r.add_aff(&es, -goal[k]);
                    let mut up = r.clone();
                    up.add_aff(&not_e, -hi);
                    p.le0(&up);
                    let mut dn = Aff::default();
                    dn.add_aff(&r, -1.0).add_aff(&not_e, lo);
                    p.le0(&dn);
                }
            }
        }
    }

    // Combinatorial rows of the MILP (a fixed choice obeys them by Ctx::valid).
    if let Mode::Milp = mode {
        let mut all = Aff::default();
        for q in 0..nq {
            for s in 1..n {
                // One ball per quad per slot, none at or after the end.
                let mut r = Aff::default();
                for zb in &z[q] {
                    r.add_aff(&zb[s], 1.0);
                }
                all.add_aff(&r, 1.0);
                r.add_aff(&ended[s], 1.0).add_c(-1.0);
                p.le0(&r);
                // A quad's impacts `impact_gap` apart.
                let mut w = Aff::default();
                for s2 in (s..n).take_while(|&s2| ctx.back[s2].is_none_or(|b| b < s)) {
                    for zb in &z[q] {
                        w.add_aff(&zb[s2], 1.0);
                    }
                }
                if w.terms.len() > 1 {
                    w.add_c(-1.0);
                    p.le0(&w);
                }
            }
        }
        all.add_c(-(ctx.max_impacts as f64));
        p.le0(&all);
        let mut one = Aff::default();
        for s in ctx.end_min..=ctx.end_max {
            one.add_aff(&e[s], 1.0);
        }
        one.add_c(-1.0);
        p.eq0(&one);
        for rb in &rank {
            // Rank 0 at most once.
            if let Some(r0) = rb.first() {
                let mut r = Aff::default();
                for rq in r0 {
                    for c in rq.iter().flatten() {
                        r.add(*c, 1.0);
                    }
                }
                r.add_c(-1.0);
                p.le0(&r);
            }
            // Rank k by slot s only if rank k−1 by slot back[s].
            for k in 1..rb.len() {
                for s in 1..n {
                    let mut r = Aff::default();
                    for rq in &rb[k] {
                        for c in rq.iter().take(s + 1).flatten() {
                            r.add(*c, 1.0);
                        }
                    }
                    if r.terms.is_empty() {
                        continue;
                    }
                    if let Some(bk) = ctx.back[s] {
                        for rq in &rb[k - 1] {
                            for c in rq.iter().take(bk + 1).flatten() {
                                r.add(*c, -1.0);
                            }
                        }
                    }
                    p.le0(&r);
                }
            }
        }
    }

    // Quad travel Σ |ẋ| + |ẏ| dt over the horizon.
    for (q, qc) in ctx.quads.iter().enumerate() {
        for s in 1..=n {
            for k in 2..4 {
                let t = p.col(0.0, qc.v_max);
                let x = quad[q][s][k];
                p.le0(Aff::var(x).add(t, -1.0));
                p.le0(Aff::default().add(x, -1.0).add(t, -1.0));
                // Trapezoid weight of slot s.
                let wgt = 0.5 * (ctx.dt(s - 1) + if s < n { ctx.dt(s) } else { 0.0 });
                p.cost(&Aff::var(t), ctx.set.cost_travel * wgt);
            }
        }
    }

    let layout = Layout {
        ball,
        quad,
        triple,
        rank,
        end: end_cols,
        z,
    };
    (p, layout)
}

/// One impact of an abstract solution, with its continuous values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ImpactValue {
    pub at: SlotImpact,
    /// Ball velocity change `(Δv_x, Δv_y)`.
    pub dv: [f64; 2],
    pub xi: f64,
    /// Approach speed `ẏ_q − v_b`.
    pub w: f64,
}

/// The continuous solution of the abstract model for one choice.
#[derive(Debug, Clone)]
pub(crate) struct AbstractSolution {
    pub choice: Choice,
    pub cost: f64,
    /// `[b][s]`: pre-impact `[x, y, u, v]`.
    pub balls: Vec<Vec<[f64; 4]>>,
    /// `[q][s]`: pre-impact `[x, y, ẋ, ẏ]`.
    pub quads: Vec<Vec<[f64; 4]>>,
    pub impacts: Vec<ImpactValue>,
}

impl AbstractSolution {
    pub(crate) fn decode(ctx: &Ctx, lay: &Layout, choice: Choice, x: &[f64], cost: f64) -> Self {
        let n = ctx.slots;
        let balls = (0..ctx.nb)
            .map(|b| {
                (0..=n)
                    .map(|s| std::array::from_fn(|k| x[lay.ball_col(b, s, k)]))
                    .collect()
            })
            .collect();
        let quads = (0..ctx.nq)
            .map(|q| {
                (0..=n)
                    .map(|s| std::array::from_fn(|k| x[lay.quad_col(q, s, k)]))
                    .collect()
            })
            .collect();
        let impacts = choice
            .impacts
            .iter()
            .map(|m| {
                let t = lay.triple[m.quad][m.ball][m.slot];
                let (dv, xi, w) = match t {
                    Some([dx, dy, xi, w]) => ([x[dx], x[dy]], x[xi], x[w]),
                    None => ([0.0, 0.0], 0.0, 0.0),
                };
                ImpactValue { at: *m, dv, xi, w }
            })
            .collect();
        Self {
            choice,
            cost,
            balls,
            quads,
            impacts,
        }
    }
}
