//! The one builder of the abstract model: the MILP (rank and end binaries)
//! and the LP of a fixed choice share every row.

// Index loops over (quad, ball, slot) read as the model's sums.
#![allow(clippy::needless_range_loop)]

use super::{Ctx, Layout, Mode};
use crate::program::{Aff, Program};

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

/// Ties a body's state at a slot to its convex-hull copies: each of the
/// three columns `cols` equals the sum of its impact copies `parts` plus a
/// no-impact copy scaled by `1 − Σ z` (`z`: the slot's impact indicators;
/// nothing to tie without any).
fn tie_copies(p: &mut Program, z: &Aff, cols: [usize; 3], parts: &[Aff; 3]) {
    if z.terms.is_empty() && z.c == 0.0 {
        return;
    }
    let mut none = Aff::konst(1.0);
    none.add_aff(z, -1.0);
    for (&col, part) in cols.iter().zip(parts) {
        let (lo, hi) = (p.cols[col].lo, p.cols[col].hi);
        let mut r = Aff::var(col);
        r.add_aff(part, -1.0);
        if !none.is_const() || none.c > 0.5 {
            let o = scaled_col(p, &none, lo, hi);
            r.add(o, -1.0);
        }
        p.eq0(&r);
    }
}

/// The discrete part: the impact indicators `z[q][b][s]` and end
/// indicators `e[s]` (constants for a fixed choice, sums of the MILP's
/// rank and end binaries otherwise), and `ended[s] = Σ_{s' ≤ s} e[s']`.
struct Discrete {
    rank: Vec<Vec<Vec<Vec<Option<usize>>>>>,
    end_cols: Vec<Option<usize>>,
    z: Vec<Vec<Vec<Aff>>>,
    e: Vec<Aff>,
    ended: Vec<Aff>,
}

/// Whether an indicator can be 1 (it is not the constant 0).
fn possible(zi: &Aff) -> bool {
    !(zi.is_const() && zi.c < 0.5)
}

fn discrete(p: &mut Program, ctx: &Ctx, mode: &Mode) -> Discrete {
    let (nq, nb, n) = (ctx.nq, ctx.nb, ctx.slots);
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
    // A[s] = Σ_{s' ≤ s} e[s'] (the end is at or before s).
    let mut ended = vec![Aff::default(); n + 1];
    let mut acc = Aff::default();
    for s in 0..=n {
        acc.add_aff(&e[s], 1.0);
        ended[s] = acc.clone();
    }
    Discrete {
        rank,
        end_cols,
        z,
        e,
        ended,
    }
}

/// The balls' state columns `[b][s]` `[x, y, u, v]`, with bounds valid over
/// the whole horizon: impacts only raise a ball's vertical speed, so
/// `v(s) ≥ v0 − g t` and `y(s) ≥ y0 + v0 t − g t²/2`.
fn ball_states(p: &mut Program, ctx: &Ctx) -> Vec<Vec<[usize; 4]>> {
    let (n, g) = (ctx.slots, ctx.g);
    let mut ball = Vec::with_capacity(ctx.nb);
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
    ball
}

/// A quad's two accelerations per slot interval `[[a_x, a_y]; 2]` (one per half).
type Accelerations = Vec<Vec<[[usize; 2]; 2]>>;

/// The quads' state columns `[q][s]` `[x, y, ẋ, ẏ]` and their
/// accelerations `[q][s]`, interleaved per slot.
fn quad_states(p: &mut Program, ctx: &Ctx) -> (Vec<Vec<[usize; 4]>>, Accelerations) {
    let (n, g) = (ctx.slots, ctx.g);
    let mut quad = Vec::with_capacity(ctx.nq);
    let mut acc = Vec::with_capacity(ctx.nq);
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
                let ax_max = qc.a_n * qc.tan_acc.atan().sin();
                let mut half = || [p.col(-ax_max, ax_max), p.col(-g, qc.a_n - g)];
                a.push([half(), half()]);
            }
        }
        quad.push(v);
        acc.push(a);
    }
    (quad, acc)
}

/// The copies of one possible impact's states: the ball's `(x, y, v)` and
/// the quad's `(x, y, ẏ)`.
struct Copies {
    ball: [usize; 3],
    quad: [usize; 3],
}

/// One possible impact `(q, b)` with indicator `zi`: its copies of the
/// ball's and the quad's states, scaled by `zi`, and its columns
/// `[Δv_x, Δv_y, ξ, w]` with every impact row (homogeneous in the copies)
/// and its costs.
fn impact(p: &mut Program, ctx: &Ctx, q: usize, b: usize, zi: &Aff) -> (Copies, [usize; 4]) {
    let g = ctx.g;
    let qc = &ctx.quads[q];
    let bc = &ctx.balls[b];
    let (c, _) = ctx.law[q][b];
    let w_max = qc.v_max + bc.v_fall;
    let dy_max = c * w_max;
    let tc = qc.tan_cone;
    let hr = ctx.gap[q][b];
    let bx = scaled_col(p, zi, ctx.x_lo, ctx.x_hi);
    let by = scaled_col(p, zi, qc.y_min + hr, qc.y_max + hr);
    let bv = scaled_col(p, zi, -bc.v_fall, bc.v_up);
    let qx = scaled_col(p, zi, ctx.x_lo, ctx.x_hi);
    let qy = scaled_col(p, zi, qc.y_min, qc.y_max);
    let qv = scaled_col(p, zi, -qc.v_max, qc.v_max);
    let dx = scaled_col(p, zi, -tc * dy_max, tc * dy_max);
    let dy = scaled_col(p, zi, 0.0, dy_max);
    let xi = scaled_col(p, zi, 0.0, tc * tc * dy_max);
    let w = scaled_col(p, zi, ctx.w_min, w_max);
    // Geometry: the ball on the top face.
    let mut r = Aff::var(by);
    r.add(qy, -1.0).add_aff(zi, -hr);
    p.eq0(&r);
    for sg in [1.0, -1.0] {
        let mut r = Aff::default();
        r.add(bx, sg).add(qx, -sg).add_aff(zi, -ctx.offset_max);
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
    let phi = scaled_col(p, zi, 0.0, f64::INFINITY);
    let up = bc.v_up.max(1e-3);
    for f in TANGENTS {
        let vi = f * up;
        let mut t = Aff::default();
        t.add(bv, 2.0 * vi * vi / g)
            .add(dy, 2.0 * vi * vi / g)
            .add_aff(zi, -4.0 / 3.0 * vi * vi * vi / g)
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
            .add_aff(zi, -vi * vi / (2.0 * g) - ctx.y_cap);
        p.le0(&t);
    }
    p.cost(&Aff::var(phi), ctx.set.cost_flight);
    p.cost(&Aff::var(xi), ctx.set.cost_tilt);
    p.cost(&Aff::var(w), ctx.set.cost_hit);
    p.cost(zi, ctx.set.cost_impact);
    let copies = Copies {
        ball: [bx, by, bv],
        quad: [qx, qy, qv],
    };
    (copies, [dx, dy, xi, w])
}

/// The impact columns `triple[q][b][s]`, in convex-hull form: each
/// possible impact (q, b, s) has its own copies of the ball's and the
/// quad's states at s, scaled by z, on which the impact's rows are
/// homogeneous; the states are the sum of the copies and of a "no impact"
/// copy scaled by 1 − Σ z.
fn impacts(
    p: &mut Program,
    ctx: &Ctx,
    z: &[Vec<Vec<Aff>>],
    ball: &[Vec<[usize; 4]>],
    quad: &[Vec<[usize; 4]>],
) -> Vec<Vec<Vec<Option<[usize; 4]>>>> {
    let (nq, nb, n) = (ctx.nq, ctx.nb, ctx.slots);
    let mut triple = vec![vec![vec![None; n + 1]; nb]; nq];
    // Per ball and slot: Σ_q copies of (x, y, v); per quad and slot: Σ_b copies of (x, y, ẏ).
    let mut ball_parts = vec![vec![[Aff::default(), Aff::default(), Aff::default()]; n + 1]; nb];
    let mut quad_parts = vec![vec![[Aff::default(), Aff::default(), Aff::default()]; n + 1]; nq];
    let mut ball_z = vec![vec![Aff::default(); n + 1]; nb];
    let mut quad_z = vec![vec![Aff::default(); n + 1]; nq];
    for q in 0..nq {
        for b in 0..nb {
            for s in 1..n {
                let zi = z[q][b][s].clone();
                if !possible(&zi) {
                    continue;
                }
                ball_z[b][s].add_aff(&zi, 1.0);
                quad_z[q][s].add_aff(&zi, 1.0);
                let (copies, cols) = impact(p, ctx, q, b, &zi);
                for (k, col) in copies.ball.into_iter().enumerate() {
                    ball_parts[b][s][k].add(col, 1.0);
                }
                for (k, col) in copies.quad.into_iter().enumerate() {
                    quad_parts[q][s][k].add(col, 1.0);
                }
                triple[q][b][s] = Some(cols);
            }
        }
    }
    // States = impact copies + the no-impact copy.
    for b in 0..nb {
        for s in 1..n {
            let cols = [ball[b][s][0], ball[b][s][1], ball[b][s][3]];
            tie_copies(p, &ball_z[b][s], cols, &ball_parts[b][s]);
        }
    }
    for q in 0..nq {
        for s in 1..n {
            let cols = [quad[q][s][0], quad[q][s][1], quad[q][s][3]];
            tie_copies(p, &quad_z[q][s], cols, &quad_parts[q][s]);
        }
    }
    triple
}

/// Ball flights: exactly ballistic between slots, over the whole horizon.
fn ball_flights(p: &mut Program, ctx: &Ctx, lay: &Layout) {
    let g = ctx.g;
    for b in 0..ctx.nb {
        for s in 0..ctx.slots {
            let dt = ctx.dt(s);
            let [x0, y0, u0, v0] = lay.ball[b][s];
            let [x1, y1, u1, v1] = lay.ball[b][s + 1];
            let mut up = Aff::var(u0);
            let mut vp = Aff::var(v0);
            for tq in lay.triple.iter() {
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
}

/// Quads: double integrators with recoil at impacts, and the thrust
/// sector's inner polygon on each acceleration.
fn quad_flights(p: &mut Program, ctx: &Ctx, lay: &Layout, acc: &Accelerations) {
    let g = ctx.g;
    for q in 0..ctx.nq {
        let qc = &ctx.quads[q];
        for s in 0..ctx.slots {
            let dt = ctx.dt(s);
            let [x0, y0, u0, v0] = lay.quad[q][s];
            let [x1, y1, u1, v1] = lay.quad[q][s + 1];
            // Two accelerations per slot interval, one per half:
            // x(s+1) = x + δ ẋ⁺ + (3 a₁ + a₂) δ²/8, ẋ(s+1) = ẋ⁺ + (a₁ + a₂) δ/2.
            let [[ax1, ay1], [ax2, ay2]] = acc[q][s];
            let mut up = Aff::var(u0);
            let mut vp = Aff::var(v0);
            for b in 0..ctx.nb {
                if let Some([dx, dy, _, _]) = lay.triple[q][b][s] {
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
            // Thrust sector, inner polygon: the cone |a_x| ≤ tan(pitch_max)
            // (a_y + g) and the chords of its arc.
            for [ax, ay] in acc[q][s] {
                for sg in [1.0, -1.0] {
                    let mut r = Aff::default();
                    r.add(ax, sg).add(ay, -qc.tan_acc).add_c(-qc.tan_acc * g);
                    p.le0(&r);
                }
                for &(sin, cos, c) in &qc.chords {
                    let mut r = Aff::default();
                    r.add(ax, sin).add(ay, cos).add_c(g * cos - c);
                    p.le0(&r);
                }
            }
        }
    }
}

/// Goals at the end slot, in hull form: the state at s is the sum of a
/// copy in e_s·(goal box) and a copy in (1 − e_s)·(its bounds); the balls'
/// final speed is charged.
fn goals(p: &mut Program, ctx: &Ctx, lay: &Layout, e: &[Aff]) {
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
                let col = lay.ball[b][s][k];
                let (lo, hi) = (p.cols[col].lo, p.cols[col].hi);
                let (glo, ghi) = match k {
                    0 | 1 => (bc.goal[k] - bc.tol, bc.goal[k] + bc.tol),
                    _ => match bc.goal_vel {
                        Some((v, tol)) => (v[k - 2] - tol, v[k - 2] + tol),
                        None => (lo, hi),
                    },
                };
                let f = scaled_col(p, &es, glo.max(lo), ghi.min(hi));
                fin[k] = f;
                let mut r = Aff::var(col);
                r.add(f, -1.0);
                if !not_e.is_const() || not_e.c > 0.5 {
                    let o = scaled_col(p, &not_e, lo, hi);
                    r.add(o, -1.0);
                }
                p.eq0(&r);
            }
            // Final speed |u| + |v| (perspective: on the final copy).
            let sigma = scaled_col(p, &es, 0.0, bc.u_max + bc.v_fall.max(bc.v_up) + 100.0);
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
                    let col = lay.quad[q][s][k];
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
}

/// Combinatorial rows of the MILP (a fixed choice obeys them by
/// `Ctx::valid`): one ball per quad per slot and none at or after the end,
/// a quad's impacts `quad_gap` apart, the impact budget, one end slot, and
/// the rank rows.
fn combinatorial(p: &mut Program, ctx: &Ctx, d: &Discrete) {
    let n = ctx.slots;
    let mut all = Aff::default();
    for q in 0..ctx.nq {
        for s in 1..n {
            // One ball per quad per slot, none at or after the end.
            let mut r = Aff::default();
            for zb in &d.z[q] {
                r.add_aff(&zb[s], 1.0);
            }
            all.add_aff(&r, 1.0);
            r.add_aff(&d.ended[s], 1.0).add_c(-1.0);
            p.le0(&r);
            // A quad's impacts `quad_gap` apart.
            let mut w = Aff::default();
            for s2 in (s..n).take_while(|&s2| ctx.back_quad[s2].is_none_or(|b| b < s)) {
                for zb in &d.z[q] {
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
        one.add_aff(&d.e[s], 1.0);
    }
    one.add_c(-1.0);
    p.eq0(&one);
    for rb in &d.rank {
        rank_rows(p, ctx, rb);
    }
}

/// The rank rows of one ball's binaries `rb[k][q][s]`: rank 0 at most
/// once; rank k by slot s only if rank k−1 by slot `back[s]`.
fn rank_rows(p: &mut Program, ctx: &Ctx, rb: &[Vec<Vec<Option<usize>>>]) {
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
        for s in 1..ctx.slots {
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

/// Quad travel `Σ |ẋ| + |ẏ| dt` over the horizon (trapezoid weights).
fn travel_cost(p: &mut Program, ctx: &Ctx, lay: &Layout) {
    let n = ctx.slots;
    for (q, qc) in ctx.quads.iter().enumerate() {
        for s in 1..=n {
            for k in 2..4 {
                let t = p.col(0.0, qc.v_max);
                let x = lay.quad[q][s][k];
                p.le0(Aff::var(x).add(t, -1.0));
                p.le0(Aff::default().add(x, -1.0).add(t, -1.0));
                // Trapezoid weight of slot s.
                let wgt = 0.5 * (ctx.dt(s - 1) + if s < n { ctx.dt(s) } else { 0.0 });
                p.cost(&Aff::var(t), ctx.set.cost_travel * wgt);
            }
        }
    }
}

/// Builds the abstract model (the crate docs state it): the MILP for
/// [`Mode::Milp`], the LP of one choice for [`Mode::Fixed`]. The columns
/// and rows come in one fixed order (CBC's path depends on it).
pub(crate) fn build(ctx: &Ctx, mode: &Mode) -> (Program, Layout) {
    let mut p = Program::default();
    let d = discrete(&mut p, ctx, mode);
    let ball = ball_states(&mut p, ctx);
    let (quad, acc) = quad_states(&mut p, ctx);
    let triple = impacts(&mut p, ctx, &d.z, &ball, &quad);
    let lay = Layout {
        ball,
        quad,
        triple,
        rank: Vec::new(),
        end: Vec::new(),
        z: Vec::new(),
    };
    ball_flights(&mut p, ctx, &lay);
    quad_flights(&mut p, ctx, &lay, &acc);
    // Quads keep their left-to-right order.
    for &(a, b, dist) in &ctx.order {
        for s in 1..=ctx.slots {
            let mut r = Aff::var(lay.quad[a][s][0]);
            r.add(lay.quad[b][s][0], -1.0).add_c(dist);
            p.le0(&r);
        }
    }
    goals(&mut p, ctx, &lay, &d.e);
    if let Mode::Milp = mode {
        combinatorial(&mut p, ctx, &d);
    }
    travel_cost(&mut p, ctx, &lay);
    let layout = Layout {
        rank: d.rank,
        end: d.end_cols,
        z: d.z,
        ..lay
    };
    (p, layout)
}
