//! The abstract model (see the crate docs for its equations): a discrete
//! choice ([`Choice`]), its structure ([`Structure`]), the task's constants
//! ([`Ctx`], `ctx.rs`), the one builder ([`build`], `build.rs`) of the MILP
//! and of the LP of a fixed choice, and the decoded continuous solution
//! ([`AbstractSolution`]).

mod build;
mod ctx;

pub(crate) use build::build;
pub(crate) use ctx::Ctx;

use crate::program::Aff;
use serde::{Deserialize, Serialize};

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
