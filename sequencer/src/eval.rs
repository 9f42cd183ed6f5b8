//! The LP of one discrete choice, and the lazily added keep-apart rows
//! (issue 14, item 4).

use crate::model::{build, AbstractSolution, Choice, Ctx, Layout, Mode};
use crate::program::{Aff, Ended, Limits, NoSolution, Program};
use crate::watch::Watch;

/// The other body of a keep-apart row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum Other {
    Ball(usize),
    Quad(usize),
}

/// Body `other` stays out of quad `quad`'s rectangle (grown by the
/// clearance) at slot `slot`; for a ball, where `gate` (quad, ball) has an
/// impact at that slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) struct Apart {
    pub quad: usize,
    pub other: Other,
    pub slot: usize,
    pub gate: Option<(usize, usize)>,
}

impl Apart {
    /// Half extents `(a_x, a_y)` of the forbidden box around the quad's centre.
    fn extents(&self, ctx: &Ctx) -> (f64, f64) {
        let qc = &ctx.quads[self.quad];
        match self.other {
            Other::Ball(b) => {
                let r = ctx.balls[b].r + ctx.clearance;
                (qc.w + r, qc.h + r)
            }
            Other::Quad(o) => {
                let oc = &ctx.quads[o];
                let sep = ctx.set.quad_separation;
                (qc.w + oc.w + sep, qc.h + oc.h + sep)
            }
        }
    }
    fn other_cols(&self, lay: &Layout) -> (usize, usize) {
        match self.other {
            Other::Ball(b) => (lay.ball[b][self.slot][0], lay.ball[b][self.slot][1]),
            Other::Quad(o) => (lay.quad[o][self.slot][0], lay.quad[o][self.slot][1]),
        }
    }
    /// The four sides as `expr ≤ 0`: right, left, above, below.
    fn sides(&self, ctx: &Ctx, lay: &Layout) -> [Aff; 4] {
        let (ax, ay) = self.extents(ctx);
        let (ox, oy) = self.other_cols(lay);
        let qx = lay.quad[self.quad][self.slot][0];
        let qy = lay.quad[self.quad][self.slot][1];
        let side = |o: usize, q: usize, sg: f64, a: f64| {
            // sg (o − q) ≥ a  ⇔  a − sg o + sg q ≤ 0
            let mut r = Aff::konst(a);
            r.add(o, -sg).add(q, sg);
            r
        };
        [
            side(ox, qx, 1.0, ax),
            side(ox, qx, -1.0, ax),
            side(oy, qy, 1.0, ay),
            side(oy, qy, -1.0, ay),
        ]
    }
    /// How far inside the forbidden box the solution is (> 0: violated).
    fn depth(&self, ctx: &Ctx, sol: &AbstractSolution) -> f64 {
        let (ax, ay) = self.extents(ctx);
        let q = sol.quads[self.quad][self.slot];
        let o = match self.other {
            Other::Ball(b) => sol.balls[b][self.slot],
            Other::Quad(o) => sol.quads[o][self.slot],
        };
        (ax - (o[0] - q[0]).abs()).min(ay - (o[1] - q[1]).abs())
    }
    /// Adds the row of the side the solution is nearest to (the LP's choice).
    pub(crate) fn add_side(
        &self,
        ctx: &Ctx,
        p: &mut Program,
        lay: &Layout,
        sol: &AbstractSolution,
    ) {
        let (ax, ay) = self.extents(ctx);
        let q = sol.quads[self.quad][self.slot];
        let o = match self.other {
            Other::Ball(b) => sol.balls[b][self.slot],
            Other::Quad(o) => sol.quads[o][self.slot],
        };
        let slack = [
            (o[0] - q[0]) - ax,
            (q[0] - o[0]) - ax,
            (o[1] - q[1]) - ay,
            (q[1] - o[1]) - ay,
        ];
        let mut best = 0;
        for k in 1..4 {
            if slack[k] > slack[best] {
                best = k;
            }
        }
        let side = self.sides(ctx, lay)[best].clone();
        p.le0(&side);
    }
    /// Adds the disjunction with four binaries (the MILP's form).
    pub(crate) fn add_disjunction(&self, ctx: &Ctx, p: &mut Program, lay: &Layout) {
        let gate = match self.gate {
            Some((q, b)) => lay.z[q][b][self.slot].clone(),
            None => Aff::konst(1.0),
        };
        let sides = self.sides(ctx, lay);
        let mut pick = gate;
        for side in &sides {
            let c = p.binary();
            pick.add(c, -1.0);
            p.gated_le(side, &Aff::var(c));
        }
        // Σ σ ≥ gate.
        p.le0(&pick);
    }
}

/// The keep-apart rows that `sol` violates: another ball inside an
/// impacting quad's grown rectangle at the impact slot, and two quads that
/// are not kept in order overlapping at a slot.
pub(crate) fn violations(ctx: &Ctx, sol: &AbstractSolution) -> Vec<Apart> {
    let mut v = Vec::new();
    if !ctx.set.keep_apart {
        return v;
    }
    if ctx.nb > 1 {
        for m in &sol.choice.impacts {
            for b in 0..ctx.nb {
                if b == m.ball {
                    continue;
                }
                let a = Apart {
                    quad: m.quad,
                    other: Other::Ball(b),
                    slot: m.slot,
                    gate: Some((m.quad, m.ball)),
                };
                if a.depth(ctx, sol) > 1e-6 {
                    v.push(a);
                }
            }
        }
    }
    for q1 in 0..ctx.nq {
        for q2 in q1 + 1..ctx.nq {
            if ctx
                .order
                .iter()
                .any(|&(a, b, _)| (a, b) == (q1, q2) || (a, b) == (q2, q1))
            {
                continue;
            }
            for s in 1..=sol.choice.end {
                let a = Apart {
                    quad: q1,
                    other: Other::Quad(q2),
                    slot: s,
                    gate: None,
                };
                if a.depth(ctx, sol) > 1e-6 {
                    v.push(a);
                }
            }
        }
    }
    v
}

/// Rounds of lazily added keep-apart rows at most.
pub(crate) const APART_ROUNDS: usize = 4;

/// The LP of `choice`: its optimal continuous rest and cost, or `None`
/// when the choice is infeasible or invalid (or the safety net `watch`
/// cut it, which the watch records). With `apart`, violated keep-apart
/// rows are added (nearest side) and the LP re-solved, at most
/// [`APART_ROUNDS`] times.
pub(crate) fn evaluate(
    ctx: &Ctx,
    choice: &Choice,
    watch: &Watch,
    apart: bool,
) -> Option<AbstractSolution> {
    if !ctx.valid(choice) {
        return None;
    }
    let (mut p, lay) = build(ctx, &Mode::Fixed(choice));
    for _ in 0..=APART_ROUNDS {
        if watch.expired() {
            return None;
        }
        let limits = Limits {
            seconds: watch.left().max(0.05),
            nodes: None,
        };
        let solved = match p.solve(limits, None) {
            Ok(s) => s,
            Err(NoSolution::NoIncumbent(_)) => {
                watch.mark();
                return None;
            }
            Err(NoSolution::Infeasible | NoSolution::Failed(_)) => return None,
        };
        if solved.ended == Ended::TimeLimit {
            watch.mark();
        }
        let sol = AbstractSolution::decode(ctx, &lay, choice.clone(), &solved.x, solved.objective);
        if !apart || !ctx.set.keep_apart {
            return Some(sol);
        }
        let v = violations(ctx, &sol);
        if v.is_empty() {
            return Some(sol);
        }
        for a in &v {
            a.add_side(ctx, &mut p, &lay, &sol);
        }
    }
    // Still violated after the rounds: not a clean solution.
    None
}
