//! A small linear (mixed-integer) program representation, solved by CBC
//! through good_lp.
//!
//! The abstract model is written once against this type ([`crate::model`]):
//! columns carry their bounds, so every big-M is computed from the bounds
//! of the expression it relaxes ([`Program::gated_le`]) and is as small as
//! the task allows. The same builder yields the MILP (binaries free) and the
//! LP of one discrete choice (binaries replaced by constants), so the two
//! agree exactly on every fixed choice — the property the oracle test checks.

use good_lp::solvers::coin_cbc::coin_cbc;
use good_lp::{variable, Expression, ProblemVariables, SolverModel};

/// An affine expression `Σ a_i x_i + c` over the program's columns.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Aff {
    pub terms: Vec<(usize, f64)>,
    pub c: f64,
}

impl Aff {
    /// The constant `c`.
    pub fn konst(c: f64) -> Self {
        Self {
            terms: Vec::new(),
            c,
        }
    }
    /// The column `x`.
    pub fn var(x: usize) -> Self {
        Self {
            terms: vec![(x, 1.0)],
            c: 0.0,
        }
    }
    /// `self += a x`.
    pub fn add(&mut self, x: usize, a: f64) -> &mut Self {
        if a != 0.0 {
            self.terms.push((x, a));
        }
        self
    }
    /// `self += s · other`.
    pub fn add_aff(&mut self, other: &Aff, s: f64) -> &mut Self {
        if s != 0.0 {
            self.terms
                .extend(other.terms.iter().map(|&(x, a)| (x, a * s)));
            self.c += other.c * s;
        }
        self
    }
    /// `self += c`.
    pub fn add_c(&mut self, c: f64) -> &mut Self {
        self.c += c;
        self
    }
    /// Whether it is a constant (no columns).
    pub fn is_const(&self) -> bool {
        self.terms.iter().all(|&(_, a)| a == 0.0)
    }
}

#[derive(Debug, Clone)]
pub(crate) struct Col {
    pub lo: f64,
    pub hi: f64,
    pub integer: bool,
    pub obj: f64,
}

#[derive(Debug, Clone)]
pub(crate) struct Row {
    pub terms: Vec<(usize, f64)>,
    pub lo: f64,
    pub hi: f64,
}

/// Columns with bounds, rows `lo ≤ Σ a x ≤ hi`, a linear objective to minimise.
#[derive(Debug, Clone, Default)]
pub(crate) struct Program {
    pub cols: Vec<Col>,
    pub rows: Vec<Row>,
    pub obj_c: f64,
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Ended {
    /// Proven optimal.
    Optimal,
    /// Stopped by the node limit (the work bound).
    NodeLimit,
    /// Stopped by the time limit (the wall-clock safety net).
    TimeLimit,
}

/// The limits of one solve: work (branch-and-bound nodes, for a MILP) and
/// wall clock (the safety net).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Limits {
    /// Wall-clock seconds (CBC's `sec`, elapsed time).
    pub seconds: f64,
    /// Branch-and-bound nodes at most (CBC's `maxNodes`); `None`: no bound.
    pub nodes: Option<usize>,
}

/// A solution: column values, objective, and (MILP) the best bound.
#[derive(Debug, Clone)]
pub(crate) struct Solved {
    pub x: Vec<f64>,
    pub objective: f64,
    pub bound: f64,
    pub ended: Ended,
    /// Simplex iterations CBC spent (all nodes).
    pub iterations: usize,
}

/// Why a solve gave no solution (not an error of the search: the choice is
/// infeasible, or a limit stopped it before an incumbent).
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum NoSolution {
    Infeasible,
    /// A limit ([`Ended::NodeLimit`] or [`Ended::TimeLimit`]) stopped it first.
    NoIncumbent(Ended),
    Failed(String),
}

/// CBC's status codes (`Cbc_status`, `Cbc_secondaryStatus`; coin_cbc's
/// `raw::Status` and `raw::SecondaryStatus`).
mod cbc_status {
    pub const STOPPED: i32 = 1;
    pub const ABANDONED: i32 = 2;
    pub const USER_EVENT: i32 = 5;
    pub const ON_NODES: i32 = 3;
    pub const ON_TIME: i32 = 4;
}

impl Program {
    /// A new continuous column in `[lo, hi]`.
    pub fn col(&mut self, lo: f64, hi: f64) -> usize {
        let (lo, hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        self.cols.push(Col {
            lo,
            hi,
            integer: false,
            obj: 0.0,
        });
        self.cols.len() - 1
    }
    /// A new binary column.
    pub fn binary(&mut self) -> usize {
        self.cols.push(Col {
            lo: 0.0,
            hi: 1.0,
            integer: true,
            obj: 0.0,
        });
        self.cols.len() - 1
    }
    /// Number of integer columns.
    pub fn binaries(&self) -> usize {
        self.cols.iter().filter(|c| c.integer).count()
    }
    /// Adds `a · e` to the objective.
    pub fn cost(&mut self, e: &Aff, a: f64) {
        for &(x, b) in &e.terms {
            self.cols[x].obj += a * b;
        }
        self.obj_c += a * e.c;
    }
    /// `lo ≤ e ≤ hi`.
    pub fn row(&mut self, e: &Aff, lo: f64, hi: f64) {
        if e.is_const() {
            return;
        }
        self.rows.push(Row {
            terms: e.terms.clone(),
            lo: lo - e.c,
            hi: hi - e.c,
        });
    }
    /// `e ≤ 0`.
    pub fn le0(&mut self, e: &Aff) {
        self.row(e, f64::NEG_INFINITY, 0.0);
    }
    /// `e = 0`.
    pub fn eq0(&mut self, e: &Aff) {
        self.row(e, 0.0, 0.0);
    }
    /// Largest value of `e` over the column bounds.
    pub fn sup(&self, e: &Aff) -> f64 {
        e.c + e
            .terms
            .iter()
            .map(|&(x, a)| {
                if a > 0.0 {
                    a * self.cols[x].hi
                } else {
                    a * self.cols[x].lo
                }
            })
            .sum::<f64>()
    }
    /// `e ≤ 0` where the indicator `g` (an affine expression of binaries,
    /// 0 or 1) is 1: `e ≤ M (1 − g)` with `M = sup e` from the bounds. A
    /// constant `g` gives the plain row or none.
    pub fn gated_le(&mut self, e: &Aff, g: &Aff) {
        if g.is_const() {
            if g.c > 0.5 {
                self.le0(e);
            }
            return;
        }
        let m = self.sup(e);
        if m <= 0.0 {
            return;
        }
        // e + M g ≤ M
        let mut r = e.clone();
        r.add_aff(g, m).add_c(-m);
        self.le0(&r);
    }
    /// Largest row violation of `x` (bounds included).
    pub fn violation(&self, x: &[f64]) -> f64 {
        let mut v: f64 = 0.0;
        for (c, &xi) in self.cols.iter().zip(x) {
            v = v.max(c.lo - xi).max(xi - c.hi);
        }
        for r in &self.rows {
            let a: f64 = r.terms.iter().map(|&(i, c)| c * x[i]).sum();
            v = v.max(r.lo - a).max(a - r.hi);
        }
        v
    }

    /// Objective at `x`.
    pub fn objective(&self, x: &[f64]) -> f64 {
        self.obj_c
            + self
                .cols
                .iter()
                .zip(x)
                .map(|(c, xi)| c.obj * xi)
                .sum::<f64>()
    }

    /// Solves with CBC through good_lp within `limits`, from the optional
    /// MIP start `start`.
    pub fn solve(&self, limits: Limits, start: Option<&[f64]>) -> Result<Solved, NoSolution> {
        let mut vars = ProblemVariables::new();
        let cols: Vec<good_lp::Variable> = self
            .cols
            .iter()
            .map(|c| {
                let mut d = variable().min(c.lo).max(c.hi);
                if c.integer {
                    d = d.integer();
                }
                vars.add(d)
            })
            .collect();
        let mut obj = Expression::with_capacity(self.cols.len());
        for (c, v) in self.cols.iter().zip(&cols) {
            if c.obj != 0.0 {
                obj.add_mul(c.obj, *v);
            }
        }
        let mut problem = vars.minimise(obj).using(coin_cbc);
        problem.set_parameter("log", "0");
        problem.set_parameter("timeMode", "elapsed");
        problem.set_parameter("sec", &format!("{:.3}", limits.seconds.max(0.01)));
        if let Some(n) = limits.nodes {
            problem.set_parameter("maxNodes", &n.to_string());
        }
        problem.set_parameter("ratioGap", "0");
        problem.set_parameter("allowableGap", "1e-7");
        // Measured on the abstract model: CBC's cut generators cost more
        // node time than they save; its primal heuristics too, once a MIP
        // start (the graph search's) gives an incumbent.
        problem.set_parameter("cuts", "off");
        if start.is_some() {
            problem.set_parameter("heuristics", "off");
        }
        for r in &self.rows {
            let mut e = Expression::with_capacity(r.terms.len());
            for &(i, a) in &r.terms {
                e.add_mul(a, cols[i]);
            }
            if r.lo == r.hi {
                problem.add_constraint(e.eq(r.lo));
            } else {
                if r.lo.is_finite() {
                    problem.add_constraint(e.clone().geq(r.lo));
                }
                if r.hi.is_finite() {
                    problem.add_constraint(e.leq(r.hi));
                }
            }
        }
        if let Some(s) = start {
            // CBC 2.10's preprocessing crashes (SIGSEGV) on some MIP starts
            // of this model (3×3×12 rotation); without it the start is used.
            problem.set_parameter("preprocess", "off");
            use good_lp::WithInitialSolution;
            problem = problem.with_initial_solution(cols.iter().copied().zip(s.iter().copied()));
        }
        // CBC's own model, solved directly: good_lp's `solve` reports a
        // stop on the node limit as an error and drops the incumbent.
        let solution = problem.as_inner().solve();
        let raw = solution.raw();
        let status = raw.status() as i32;
        let ended = Self::ended(status, raw.secondary_status() as i32)?;
        if status != cbc_status::STOPPED
            && (raw.is_continuous_unbounded() || raw.is_proven_infeasible())
        {
            return Err(NoSolution::Infeasible);
        }
        let iterations = usize::try_from(raw.iteration_count()).unwrap_or(0);
        let x: Vec<f64> = raw
            .col_solution()
            .iter()
            .take(cols.len())
            .copied()
            .collect();
        let integer = self.cols.iter().any(|c| c.integer);
        let stopped = ended != Ended::Optimal;
        let fractional = self
            .cols
            .iter()
            .zip(&x)
            .any(|(c, v)| c.integer && (v - v.round()).abs() > 1e-5);
        if x.len() != cols.len()
            || x.iter().any(|v| !v.is_finite())
            || fractional
            || self.violation(&x) > 1e-4
        {
            // A stop without an incumbent hands back an infeasible point.
            return Err(if stopped {
                NoSolution::NoIncumbent(ended)
            } else {
                NoSolution::Infeasible
            });
        }
        let objective = self.objective(&x);
        let bound = if integer && stopped {
            let b = raw.best_possible_value() + self.obj_c;
            if b.is_finite() {
                b.min(objective)
            } else {
                objective
            }
        } else {
            objective
        };
        Ok(Solved {
            x,
            objective,
            bound,
            ended,
            iterations,
        })
    }

    /// How CBC ended, from its status and secondary status (the mapping of
    /// good_lp's `coin_cbc` backend, plus the node limit).
    fn ended(status: i32, secondary: i32) -> Result<Ended, NoSolution> {
        use cbc_status::*;
        match (status, secondary) {
            (ABANDONED, _) => Err(NoSolution::Failed("CBC abandoned the problem".into())),
            (USER_EVENT, _) => Err(NoSolution::Failed("CBC stopped on a user event".into())),
            (_, ON_TIME) => Ok(Ended::TimeLimit),
            (_, ON_NODES) => Ok(Ended::NodeLimit),
            (STOPPED, s) => Err(NoSolution::Failed(format!(
                "CBC stopped (secondary status {s})"
            ))),
            // A stop on the gap (`ratioGap`, `allowableGap`) is optimal here.
            _ => Ok(Ended::Optimal),
        }
    }
}
