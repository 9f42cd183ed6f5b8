//! The task's constants in the abstract model: bodies, bounds, the slot
//! grid and the combinatorial rules a choice obeys.

use super::Choice;
use crate::{SequencerError, SequencerSettings};
use sim::dynamics::ball_time_to_height;
use sim::geometry::{contact_gap, contact_height, quad_height_above_lowest_corner};
use task::{ContactMode, Task};

#[derive(Debug, Clone)]
pub(crate) struct QuadC {
    pub h: f64,
    pub w: f64,
    pub y_min: f64,
    pub y_max: f64,
    pub v_max: f64,
    /// `U_max / m`: the largest thrust acceleration (the sector's radius).
    pub a_n: f64,
    /// `tan pitch_max`: the acceleration cone.
    pub tan_acc: f64,
    /// The chords of the sector's arc as `(sin φ, cos φ, c)`:
    /// `a_x sin φ + (a_y + g) cos φ ≤ c` (see [`sector_chords`]).
    pub chords: Vec<(f64, f64, f64)>,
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
    /// `back[s]`: the latest slot at least `impact_gap` before slot `s` (a ball's gap).
    pub back: Vec<Option<usize>>,
    /// `back_quad[s]`: the latest slot at least `quad_gap` before slot `s` (a quad's gap).
    pub back_quad: Vec<Option<usize>>,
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
    /// `[q][b]`: `h + R`, from the quad's centre to the ball's on its top
    /// face ([`sim::geometry::contact_gap`]).
    pub gap: Vec<Vec<f64>>,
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

impl QuadC {
    /// The largest upward acceleration at `a_x = 0` inside the polygon, m/s².
    pub fn a_up(&self, g: f64) -> f64 {
        let top = self
            .chords
            .iter()
            .map(|&(_, cos, c)| c / cos)
            .fold(self.a_n, f64::min);
        top - g
    }
}

/// Chords of the arc of the thrust sector `{a (sin θ, cos θ) : 0 ≤ a ≤ a_n,
/// |θ| ≤ pitch_max}` (the reachable `(a_x, a_y + g)`), [`SECTOR_CHORDS`] of
/// them over `[−pitch_max, pitch_max]`: with the cone's two sides they
/// bound the inscribed polygon, an inner approximation that keeps
/// `cos(pitch_max / SECTOR_CHORDS)` of the thrust in every direction
/// (0.99 at the default bodies; the inscribed triangle kept only
/// `cos pitch_max`, 0.83, of the vertical thrust).
fn sector_chords(a_n: f64, pitch_max: f64) -> Vec<(f64, f64, f64)> {
    let k = SECTOR_CHORDS as f64;
    let half = pitch_max / k;
    (0..SECTOR_CHORDS)
        .map(|i| {
            let mid = -pitch_max + (2.0 * i as f64 + 1.0) * half;
            (mid.sin(), mid.cos(), a_n * half.cos())
        })
        .collect()
}

/// Chords of the thrust sector's arc (see [`sector_chords`]).
pub(crate) const SECTOR_CHORDS: usize = 4;

/// The slot times (see the crate docs): a uniform grid of
/// `δ = max(slot, duration_max / max_slots)` up to
/// `min(duration_max, N·h_max)`, plus each ball's free-fall time to each
/// quad's starting contact height, points closer than `δ/4` merged (the
/// free-fall times win over the uniform points, never over 0).
fn slot_times(task: &Task, set: &SequencerSettings) -> Vec<f64> {
    let model = &task.model;
    let t_max = task.duration_max.min(set.knots as f64 * set.h_max);
    let delta = set.slot.max(task.duration_max / set.max_slots as f64);
    // (time, priority): 10 the start, 5 the horizon, 3 a first contact, 1 uniform.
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
            let y = contact_height(&model.quads[q], qs[1], &model.balls[b]);
            if let Some(t) = ball_time_to_height(&model.world, bs, y) {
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
    times_p.iter().map(|p| p.0).collect()
}

/// The earliest slot of each rank of a ball's impacts (impacts at slots
/// `1..S−1`, consecutive ranks `impact_gap` apart by `back`), at most
/// `min(max_impacts_per_ball, max_impacts)` ranks.
fn rank_slots(back: &[Option<usize>], slots: usize, set: &SequencerSettings) -> Vec<usize> {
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
    earliest
}

/// The arena: x within the starts' and goals' range ± `arena_margin`
/// (`x_lo`, `x_hi`), apexes below the highest start or goal plus
/// `apex_margin` (`y_cap`).
fn arena(task: &Task, set: &SequencerSettings) -> (f64, f64, f64) {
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
    (x_lo, x_hi, y_cap)
}

/// The quads' constants: heights between the lowest corner's floor at the
/// tilt bound and `y_cap`, speed and thrust bounds, cones, start and goal.
fn quad_consts(task: &Task, set: &SequencerSettings, y_cap: f64) -> Vec<QuadC> {
    let model = &task.model;
    let g = model.world.gravity;
    let ground = model.world.ground;
    let max_radius = model.balls.iter().map(|b| b.radius).fold(0.0, f64::max);
    model
        .quads
        .iter()
        .zip(&task.start.quads)
        .zip(&task.quad_goals)
        .map(|((p, s), goal)| {
            let tan_acc = p.pitch_max.tan();
            let a_n = (2.0 * p.thrust_max * set.thrust_fraction / p.mass).max(g * 1.05);
            // The lowest corner at the tilt bound above ground + ground_clearance.
            let y_min = (quad_height_above_lowest_corner(p, ground, p.pitch_max)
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
                chords: sector_chords(a_n, p.pitch_max),
                tan_cone: (set.cone_fraction * p.pitch_max).tan(),
                start: [s[0], s[1], s[3], s[4]],
                goal: goal.map(|q| [q[0], q[1], q[3], q[4]]),
            }
        })
        .collect()
}

/// The balls' constants: height and speed bounds (apexes below `y_cap`),
/// start, and the goal boxes shrunk by `1 − goal_margin`.
fn ball_consts(task: &Task, set: &SequencerSettings, y_cap: f64) -> Vec<BallC> {
    let model = &task.model;
    let g = model.world.gravity;
    let ground = model.world.ground;
    let shrink = 1.0 - set.goal_margin;
    model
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
        .collect()
}

/// The fixed left-to-right order for pairs of quads that start (and, where
/// both have goals, end) apart in x by their widths and the separation:
/// `(left, right, min centre distance)`.
fn quad_order(quads: &[QuadC], set: &SequencerSettings) -> Vec<(usize, usize, f64)> {
    let mut idx: Vec<usize> = (0..quads.len()).collect();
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
    order
}

impl Ctx {
    /// The constants of `task` under `set`; `Ok(None)` when the time grid
    /// has no room for a plan (then nothing is feasible).
    pub fn new(task: &Task, set: &SequencerSettings) -> Result<Option<Ctx>, SequencerError> {
        set.validate()?;
        task.validate()?;
        let bodies = task.model.quads.len() + task.model.balls.len();
        task::keys::check_grid_size(set.knots, bodies)?;
        let model = &task.model;
        let times = slot_times(task, set);
        let slots = times.len() - 1;
        let end_min = (1..=slots)
            .find(|&s| times[s] >= task.duration_min - 1e-9)
            .unwrap_or(slots + 1);
        let end_max = slots;
        if slots < 1 || end_min > end_max {
            return Ok(None);
        }
        let back_by = |gap: f64| -> Vec<Option<usize>> {
            times
                .iter()
                .map(|&t| times.iter().rposition(|&u| u <= t - gap + 1e-9))
                .collect()
        };
        let back = back_by(set.impact_gap);
        let back_quad = back_by(set.quad_gap);
        let earliest = rank_slots(&back, slots, set);
        let ranks = earliest.len();
        let (x_lo, x_hi, y_cap) = arena(task, set);
        let quads = quad_consts(task, set, y_cap);
        let balls = ball_consts(task, set, y_cap);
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
        let gap = model
            .quads
            .iter()
            .map(|q| model.balls.iter().map(|b| contact_gap(q, b)).collect())
            .collect();
        let order = quad_order(&quads, set);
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
            nq: model.quads.len(),
            nb: model.balls.len(),
            slots,
            times,
            back,
            back_quad,
            earliest,
            end_min,
            end_max,
            ranks,
            max_impacts: set.max_impacts,
            g: model.world.gravity,
            quads,
            balls,
            law,
            gap,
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
    /// most `ranks` per ball and `max_impacts` in all, at least `quad_gap`
    /// between two impacts of one quad and `impact_gap` between two on one
    /// ball.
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
        let spaced = |v: &mut Vec<usize>, gap: f64| {
            v.sort_unstable();
            v.windows(2)
                .all(|w| self.t(w[1]) - self.t(w[0]) >= gap - 1e-9)
        };
        per_ball
            .iter_mut()
            .all(|v| v.len() <= self.ranks && spaced(v, self.set.impact_gap))
            && per_quad.iter_mut().all(|v| spaced(v, self.set.quad_gap))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sector_polygon_is_inside_the_thrust_sector_and_keeps_its_chord_factor() {
        let (a_n, pm) = (17.28, 0.6);
        let chords = sector_chords(a_n, pm);
        assert_eq!(chords.len(), SECTOR_CHORDS);
        let tan = pm.tan();
        let inside = |ax: f64, an: f64| {
            ax.abs() <= tan * an + 1e-9
                && chords.iter().all(|&(s, c, r)| ax * s + an * c <= r + 1e-9)
        };
        // Every direction of the cone: the polygon reaches cos(pm / K) of
        // the sector's radius and never beyond the radius.
        for i in 0..=100 {
            let th = -pm + 2.0 * pm * i as f64 / 100.0;
            let (s, c) = th.sin_cos();
            let scale = (pm / SECTOR_CHORDS as f64).cos();
            assert!(inside(a_n * scale * s, a_n * scale * c), "θ = {th}");
            assert!(!inside(a_n * 1.001 * s, a_n * 1.001 * c), "θ = {th}");
        }
        // The arc's vertices (and straight up, an even K's middle vertex) are in.
        for i in 0..=SECTOR_CHORDS {
            let th = -pm + 2.0 * pm * i as f64 / SECTOR_CHORDS as f64;
            assert!(inside(a_n * th.sin(), a_n * th.cos()), "vertex {i}");
        }
        // Beyond the tilt bound it is out.
        assert!(!inside(
            a_n * 0.5 * (pm + 0.01).sin(),
            a_n * 0.5 * (pm + 0.01).cos()
        ));
    }
}
