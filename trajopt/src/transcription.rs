//! The collocation NLP: structure built once, values per call.
//!
//! Constraints, in row order:
//! 1. per interval `k`: each quad's Hermite–Simpson defect (6), each ball's (4);
//! 2. per impact: the reset `x⁺ − Δ(x⁻) = 0` (10, [`sim::reset`]'s top-face map)
//!    and the guards `s − σ = 0` (the contact at the offset variable `σ`),
//!    `δ = 0`, `v_n ≤ −approach_speed_min` (3);
//! 3. per knot `k ≥ 1` and quad: both lower corners above the ground (2);
//! 4. the duration window `duration_min ≤ Σ h_k ≤ duration_max`;
//! 5. the step ties (per-segment steps);
//! 6. per impact of a ball with an apex goal ([`task::BallGoal::apex`]): the
//!    apex of its flight after the impact, `x⁺ + ẋ⁺ẏ⁺/g` and `y⁺ + ẏ⁺²/2g`,
//!    inside the goal box shrunk by the margin (2), with `ẏ⁺ ≥ 0` a bound;
//! 7. per clearance group ([`crate::clearance`]): its separating-line rows `≥ 0`.
//!
//! Objective ([`crate::objective`]): the trapezoidal effort
//! `Σ_k h_k (|u_k − u_hover|² + |u_{k+1} − u_hover|²) / 2` over intervals
//! and quads (every knot's input counts); `w |p_N − goal|²` per ball in the
//! quadratic terminal mode; the goal-centring cost `c Σ_j |p_N,j −
//! goal_j|² / tol_j²` (`goal_weight`, default 1); and the robustness term
//! `ρ Σ_j τ_j²` over the balls' final free flights (`robustness_weight`,
//! default 0).

use crate::clearance::{samples, Group, Sample};
use crate::defects::{
    ball_defect, guards_hessian, guards_jacobian, quad_defect_hessian, quad_defect_jacobian,
    GUARDS, IMPACT_BLOCK, QUAD_BLOCK,
};
use crate::layout::{Layout, Row, IMPACT_ROWS, RESET_ROWS};
use crate::nlp::Nlp;
use crate::objective::Objective;
use crate::problem::{CollocationSettings, ContactMode, Impact, StepMode, Task, TerminalMode};
use nalgebra::SVector;
use rustc_hash::FxHashMap;
use sim::geometry::quad_lower_corners;
use sim::reset::{quad_ball_face_reset_hessian, quad_ball_face_reset_jacobian};

const INF: f64 = f64::INFINITY;

/// Lower-triangle index map of the Hessian, used while building the structure.
#[derive(Default)]
pub(crate) struct HessianBuilder {
    /// Entry of each `(row, col)` (a fast hash: the pattern of a re-plan
    /// is built at its instant).
    map: FxHashMap<(usize, usize), usize>,
    rows: Vec<usize>,
    cols: Vec<usize>,
}

impl HessianBuilder {
    /// The entry of `(a, b)` (either order), added if new.
    pub(crate) fn index(&mut self, a: usize, b: usize) -> usize {
        let key = (a.max(b), a.min(b));
        let next = self.rows.len();
        *self.map.entry(key).or_insert_with(|| {
            self.rows.push(key.0);
            self.cols.push(key.1);
            next
        })
    }

    /// Indices of the lower triangle (local `a ≥ b`) of a dense block over `vars`.
    pub(crate) fn block(&mut self, vars: &[usize]) -> Vec<usize> {
        let m = vars.len();
        let mut out = Vec::with_capacity(m * (m + 1) / 2);
        for a in 0..m {
            for b in 0..=a {
                out.push(self.index(vars[a], vars[b]));
            }
        }
        out
    }
}

/// The sparsity of the constraint Jacobian (triplets `jr`, `jc`) and of
/// the Lagrangian's Hessian, built row block by row block; `row` is the
/// next row.
#[derive(Default)]
struct Pattern {
    hb: HessianBuilder,
    jr: Vec<usize>,
    jc: Vec<usize>,
    row: usize,
}

/// The defect blocks' variables and Hessian entries.
struct DefectBlocks {
    quad_blocks: Vec<(usize, [usize; QUAD_BLOCK])>,
    ball_blocks: Vec<(usize, usize, [usize; 9])>,
    h_quad: Vec<Vec<usize>>,
    h_ball: Vec<[usize; 4]>,
}

/// The impacts' pre-impact variables and Hessian entries.
struct ImpactBlocks {
    pre: Vec<[usize; IMPACT_BLOCK]>,
    hessian: Vec<Vec<usize>>,
}

impl Pattern {
    /// Rows `row .. row + rows`, each over every variable of `vars`.
    fn dense(&mut self, rows: usize, vars: &[usize]) {
        for r in 0..rows {
            for &v in vars {
                self.jr.push(self.row + r);
                self.jc.push(v);
            }
        }
    }

    /// Rows 1: Interval defects: per interval, each quad's (6 rows) and each
    /// ball's (4).
    fn defects(&mut self, layout: &Layout, n: usize, nq: usize, nb: usize) -> DefectBlocks {
        let mut out = DefectBlocks {
            quad_blocks: Vec::new(),
            ball_blocks: Vec::new(),
            h_quad: Vec::new(),
            h_ball: Vec::new(),
        };
        for k in 0..n {
            for i in 0..nq {
                let mut vars = [0; QUAD_BLOCK];
                vars[0] = layout.step(k);
                let s = layout.quad_start(k, i);
                for a in 0..6 {
                    vars[1 + a] = s + a;
                    vars[9 + a] = layout.quad_x(k + 1, i) + a;
                }
                for a in 0..2 {
                    vars[7 + a] = layout.quad_u(k, i) + a;
                    vars[15 + a] = layout.quad_u(k + 1, i) + a;
                }
                self.dense(6, &vars);
                out.h_quad.push(self.hb.block(&vars));
                out.quad_blocks.push((i, vars));
                self.row += 6;
            }
            for j in 0..nb {
                let mut vars = [0; 9];
                vars[0] = layout.step(k);
                let s = layout.ball_start(k, j);
                for a in 0..4 {
                    vars[1 + a] = s + a;
                    vars[5 + a] = layout.ball_x(k + 1, j) + a;
                }
                self.dense(4, &vars);
                // Bilinear h·v terms of the position rows.
                out.h_ball.push([
                    self.hb.index(vars[0], vars[3]),
                    self.hb.index(vars[0], vars[4]),
                    self.hb.index(vars[0], vars[7]),
                    self.hb.index(vars[0], vars[8]),
                ]);
                out.ball_blocks.push((k, j, vars));
                self.row += 4;
            }
        }
        out
    }

    /// Rows 2: Impacts: the reset ([`RESET_ROWS`], over the post-impact and the
    /// pre-impact states) and the guards ([`GUARDS`], over the pre-impact
    /// states; the first also over the offset `σ`).
    fn impacts(&mut self, layout: &Layout) -> ImpactBlocks {
        let mut out = ImpactBlocks {
            pre: Vec::new(),
            hessian: Vec::new(),
        };
        for (m, imp) in layout.impacts.iter().enumerate() {
            let (xq, xb) = (
                layout.quad_x(imp.knot, imp.quad),
                layout.ball_x(imp.knot, imp.ball),
            );
            let pre: [usize; IMPACT_BLOCK] =
                std::array::from_fn(|a| if a < 6 { xq + a } else { xb + a - 6 });
            for r in 0..RESET_ROWS {
                self.jr.push(self.row + r);
                self.jc.push(layout.post(m) + r);
                for &v in &pre {
                    self.jr.push(self.row + r);
                    self.jc.push(v);
                }
            }
            let guards = self.row + RESET_ROWS;
            for r in 0..GUARDS {
                for &v in &pre {
                    self.jr.push(guards + r);
                    self.jc.push(v);
                }
                if r == 0 {
                    // s − σ: the offset variable.
                    self.jr.push(guards);
                    self.jc.push(layout.offset(m));
                }
            }
            out.hessian.push(self.hb.block(&pre));
            out.pre.push(pre);
            self.row += IMPACT_ROWS;
        }
        out
    }

    /// Rows 3: Ground clearance of both lower corners of every quad at every
    /// knot `k ≥ 1` (over `y` and `θ`); returns the `θθ` Hessian entries.
    fn ground(&mut self, layout: &Layout, n: usize, nq: usize) -> Vec<usize> {
        let mut h_ground = Vec::new();
        for k in 1..=n {
            for i in 0..nq {
                let x = layout.quad_x(k, i);
                for r in 0..2 {
                    self.jr.push(self.row + r);
                    self.jc.push(x + 1);
                    self.jr.push(self.row + r);
                    self.jc.push(x + 2);
                }
                h_ground.push(self.hb.index(x + 2, x + 2));
                self.row += 2;
            }
        }
        h_ground
    }

    /// Rows 4: the duration row over every step; and the step ties
    /// `h_k − h_{k+1} = 0` (rows 5).
    fn duration_and_ties(&mut self, layout: &Layout, n: usize) {
        for k in 0..n {
            self.jr.push(self.row);
            self.jc.push(layout.step(k));
        }
        self.row += 1;
        for &k in layout.ties() {
            self.jr.push(self.row);
            self.jc.push(layout.step(k));
            self.jr.push(self.row);
            self.jc.push(layout.step(k + 1));
            self.row += 1;
        }
    }

    /// Rows 6: the apex rows of each impact in [`Layout::apex_impacts`]:
    /// x over the ball's post-impact `x, ẋ, ẏ`, y over its `y, ẏ`; returns
    /// per such impact the Hessian entries `(ẋ, ẏ)` and `(ẏ, ẏ)`.
    fn apex(&mut self, layout: &Layout) -> Vec<[usize; 2]> {
        let mut out = Vec::new();
        for &m in layout.apex_impacts() {
            let b = layout.post(m) + 6;
            for v in [b, b + 2, b + 3] {
                self.jr.push(self.row);
                self.jc.push(v);
            }
            for v in [b + 1, b + 3] {
                self.jr.push(self.row + 1);
                self.jc.push(v);
            }
            out.push([self.hb.index(b + 2, b + 3), self.hb.index(b + 3, b + 3)]);
            self.row += 2;
        }
        out
    }

    /// Rows 7: Clearance groups: each sample's rows, dense over its variables.
    fn clearance(
        &mut self,
        task: &Task,
        settings: &CollocationSettings,
        layout: &Layout,
    ) -> Vec<Sample> {
        let mut clearance = Vec::new();
        for g in 0..layout.groups().len() {
            for mut sample in samples(task, &layout.impacts, settings, layout, g) {
                debug_assert_eq!(sample.row, self.row, "clearance rows in layout order");
                sample.jac = self.jr.len();
                self.dense(sample.rows(), &sample.vars);
                sample.hess = self.hb.block(&sample.vars);
                self.row += sample.rows();
                clearance.push(sample);
            }
        }
        clearance
    }
}

/// The transcribed problem, implementing [`Nlp`].
pub struct Transcription<'a> {
    task: &'a Task,
    settings: CollocationSettings,
    /// Variable layout.
    pub layout: Layout,
    n_cons: usize,
    lower: Vec<f64>,
    upper: Vec<f64>,
    g_lower: Vec<f64>,
    g_upper: Vec<f64>,
    x0: Vec<f64>,
    warm: Option<(Vec<f64>, Vec<f64>, Vec<f64>)>,
    quad_blocks: Vec<(usize, [usize; QUAD_BLOCK])>,
    ball_blocks: Vec<(usize, usize, [usize; 9])>,
    impact_pre: Vec<[usize; IMPACT_BLOCK]>,
    jac_rows: Vec<usize>,
    jac_cols: Vec<usize>,
    hess_rows: Vec<usize>,
    hess_cols: Vec<usize>,
    h_quad: Vec<Vec<usize>>,
    h_impact: Vec<Vec<usize>>,
    /// Per effort term: (step variable, input variable, quad, Hessian entries).
    objective: Objective,
    h_ball: Vec<[usize; 4]>,
    h_ground: Vec<usize>,
    /// Per apex impact, the Hessian entries `(ẋ⁺, ẏ⁺)` and `(ẏ⁺, ẏ⁺)`.
    h_apex: Vec<[usize; 2]>,
    /// The clearance groups' samples, in row order.
    clearance: Vec<Sample>,
    row_impacts: usize,
    row_ground: usize,
    row_duration: usize,
    row_apex: usize,
    row_clearance: usize,
}

impl<'a> Transcription<'a> {
    /// Builds the structure of the NLP for a task, an impact sequence and an
    /// initial guess, without clearance groups.
    pub fn new(
        task: &'a Task,
        impacts: &[Impact],
        settings: &CollocationSettings,
        guess: Vec<f64>,
    ) -> Self {
        Self::with_groups(task, impacts, settings, &[], guess)
    }

    /// Builds the structure of the NLP with the rows of the given clearance
    /// groups (the guess has their line variables, [`Layout::line`]): the
    /// sparsity of every row block in the order of the module docs
    /// ([`Pattern`]), then the bounds.
    pub fn with_groups(
        task: &'a Task,
        impacts: &[Impact],
        settings: &CollocationSettings,
        groups: &[Group],
        guess: Vec<f64>,
    ) -> Self {
        let n = settings.knots;
        let nq = task.model.quads.len();
        let nb = task.model.balls.len();
        let layout = Layout::of_task(task, n, impacts)
            .with_step_ties(settings.steps == StepMode::PerSegment)
            .with_groups(groups);
        let nv = layout.len();
        let mut p = Pattern::default();
        let defects = p.defects(&layout, n, nq, nb);
        let row_impacts = p.row;
        let impact_blocks = p.impacts(&layout);
        let row_ground = p.row;
        let h_ground = p.ground(&layout, n, nq);
        let row_duration = p.row;
        p.duration_and_ties(&layout, n);
        let row_apex = p.row;
        let h_apex = p.apex(&layout);
        let row_clearance = p.row;
        let clearance = p.clearance(task, settings, &layout);
        let n_cons = p.row;
        debug_assert_eq!(
            n_cons,
            layout.rows(),
            "row layout of Layout::row matches the transcription"
        );

        let objective = Objective::new(task, &layout, settings, &mut p.hb);

        let mut t = Self {
            task,
            settings: settings.clone(),
            layout,
            n_cons,
            lower: vec![-INF; nv],
            upper: vec![INF; nv],
            g_lower: vec![0.0; n_cons],
            g_upper: vec![0.0; n_cons],
            x0: guess,
            warm: None,
            quad_blocks: defects.quad_blocks,
            ball_blocks: defects.ball_blocks,
            impact_pre: impact_blocks.pre,
            jac_rows: p.jr,
            jac_cols: p.jc,
            hess_rows: p.hb.rows,
            hess_cols: p.hb.cols,
            h_quad: defects.h_quad,
            h_impact: impact_blocks.hessian,
            objective,
            h_ball: defects.h_ball,
            h_ground,
            h_apex,
            clearance,
            row_impacts,
            row_ground,
            row_duration,
            row_apex,
            row_clearance,
        };
        t.fill_bounds();
        t
    }

    /// Sets primal–dual warm-start values (multipliers of the constraints and bounds).
    pub fn set_warm_start(&mut self, lambda: Vec<f64>, z_lower: Vec<f64>, z_upper: Vec<f64>) {
        if lambda.len() == self.n_cons
            && z_lower.len() == self.lower.len()
            && z_upper.len() == self.upper.len()
        {
            self.warm = Some((lambda, z_lower, z_upper));
        }
    }

    /// The collocation settings it was built with.
    pub fn settings(&self) -> &CollocationSettings {
        &self.settings
    }

    /// Lower and upper variable bounds.
    pub fn bounds(&self) -> (&[f64], &[f64]) {
        (&self.lower, &self.upper)
    }

    fn fill_bounds(&mut self) {
        let task = self.task;
        let l = self.layout.clone();
        let n = l.knots;
        let w = &task.model.world;
        for k in 0..=n {
            for (i, q) in task.model.quads.iter().enumerate() {
                let x = l.quad_x(k, i);
                let u = l.quad_u(k, i);
                for a in 0..2 {
                    self.lower[u + a] = 0.0;
                    self.upper[u + a] = q.thrust_max;
                }
                self.lower[x + 2] = -q.pitch_max;
                self.upper[x + 2] = q.pitch_max;
                if k == 0 {
                    for a in 0..6 {
                        self.lower[x + a] = task.start.quads[i][a];
                        self.upper[x + a] = task.start.quads[i][a];
                    }
                }
                if k == n {
                    if let Some(goal) = &task.quad_goals[i] {
                        for a in 0..6 {
                            self.lower[x + a] = goal[a];
                            self.upper[x + a] = goal[a];
                        }
                    }
                }
            }
            for (j, b) in task.model.balls.iter().enumerate() {
                let x = l.ball_x(k, j);
                if k == 0 {
                    for a in 0..4 {
                        self.lower[x + a] = task.start.balls[j][a];
                        self.upper[x + a] = task.start.balls[j][a];
                    }
                    continue;
                }
                self.lower[x + 1] = w.ground + b.radius + self.settings.ground_clearance;
                if k == n && !task.ball_goals[j].apex {
                    // The plan aims for the goal boxes shrunk by the margin.
                    let goal = &task.ball_goals[j];
                    let keep = 1.0 - self.settings.goal_margin;
                    let (tol, vtol) = (goal.tolerance * keep, goal.velocity_tolerance * keep);
                    if self.settings.terminal == TerminalMode::Box {
                        for a in 0..2 {
                            self.lower[x + a] = self.lower[x + a].max(goal.position[a] - tol);
                            self.upper[x + a] = goal.position[a] + tol;
                        }
                    }
                    if let Some(v) = goal.velocity {
                        for a in 0..2 {
                            self.lower[x + 2 + a] = v[a] - vtol;
                            self.upper[x + 2 + a] = v[a] + vtol;
                        }
                    }
                }
            }
        }
        for k in 0..n {
            self.lower[l.step(k)] = self.settings.h_min;
            self.upper[l.step(k)] = self.settings.h_max;
        }
        for (m, imp) in l.impacts.iter().enumerate() {
            let q = &task.model.quads[imp.quad];
            let p = l.post(m);
            self.lower[p + 2] = -q.pitch_max;
            self.upper[p + 2] = q.pitch_max;
            // The contact offset: pinned, central, or anywhere on the face
            // at least `contact_margin` inside its ends.
            let (lo, hi) = match (imp.offset, self.settings.contact) {
                (Some(s), _) => (s, s),
                (None, ContactMode::Center) => (0.0, 0.0),
                (None, ContactMode::Free) => {
                    let s = (q.half_width - self.settings.contact_margin).max(0.0);
                    (-s, s)
                }
            };
            self.lower[l.offset(m)] = lo;
            self.upper[l.offset(m)] = hi;
        }
        // Constraint bounds.
        for m in 0..l.impacts.len() {
            let r = self.row_impacts + IMPACT_ROWS * m;
            self.g_lower[r + 12] = -INF;
            self.g_upper[r + 12] = -self.settings.approach_speed_min;
        }
        for r in self.row_ground..self.row_duration {
            self.g_lower[r] = w.ground + self.settings.ground_clearance;
            self.g_upper[r] = INF;
        }
        self.g_lower[self.row_duration] = task.duration_min;
        self.g_upper[self.row_duration] = task.duration_max;
        // Apex rows: the goal box shrunk by the margin; the ball leaves
        // its impact upwards.
        for (p, &m) in l.apex_impacts().iter().enumerate() {
            let goal = &task.ball_goals[l.impacts[m].ball];
            let tol = goal.tolerance * (1.0 - self.settings.goal_margin);
            for c in 0..2 {
                self.g_lower[self.row_apex + 2 * p + c] = goal.position[c] - tol;
                self.g_upper[self.row_apex + 2 * p + c] = goal.position[c] + tol;
            }
            let vy = l.post(m) + 9;
            self.lower[vy] = self.lower[vy].max(0.0);
            // The velocity box's x holds the apex's (the flight's) ẋ.
            if let Some(v) = goal.velocity {
                let vtol = goal.velocity_tolerance * (1.0 - self.settings.goal_margin);
                self.lower[vy - 1] = v[0] - vtol;
                self.upper[vy - 1] = v[0] + vtol;
            }
        }
        for r in self.row_clearance..self.n_cons {
            self.g_lower[r] = 0.0;
            self.g_upper[r] = INF;
        }
    }

    /// Why a sensitivity correction of this problem was refused, with the
    /// variable or row named ([`Transcription::describe_row`],
    /// [`Layout::describe_variable`]).
    pub fn explain(&self, why: &crate::sensitivity::Rejection) -> String {
        use crate::sensitivity::Rejection;
        match *why {
            Rejection::BoundCrossed { variable } => format!(
                "variable {variable} ({}) crossed a bound",
                self.layout.describe_variable(variable)
            ),
            Rejection::RowViolated { row } if row < self.n_cons => format!(
                "inactive row {row} ({}) became violated",
                self.describe_row(row)
            ),
            Rejection::MultiplierSign {
                row: Some(row),
                variable: None,
            } if row < self.n_cons => format!(
                "the multiplier of active row {row} ({}) changed sign",
                self.describe_row(row)
            ),
            Rejection::MultiplierSign {
                row: None,
                variable: Some(v),
            } => format!(
                "the bound multiplier of variable {v} ({}) changed sign",
                self.layout.describe_variable(v)
            ),
            ref other => other.to_string(),
        }
    }

    /// A sentence naming constraint row `row` (for failure reports).
    pub fn describe_row(&self, row: usize) -> String {
        let l = &self.layout;
        match l.row(row) {
            Row::QuadDefect { k, i, c } => {
                format!("collocation defect of quad {i} on interval {k} (component {c})")
            }
            Row::BallDefect { k, j, c } => {
                format!("collocation defect of ball {j} on interval {k} (component {c})")
            }
            Row::Impact { m, c } => {
                let imp = l.impacts[m];
                let what = match c {
                    c if c < RESET_ROWS => format!("reset map (component {c})"),
                    c if c == RESET_ROWS => {
                        "guard: contact at the offset, (p_b − p_q)·e_x = σ".to_string()
                    }
                    c if c == RESET_ROWS + 1 => "guard: contact gap = 0".to_string(),
                    _ => "guard: approach speed".to_string(),
                };
                format!(
                    "impact {m} (quad {}, ball {}, knot {}): {what}",
                    imp.quad, imp.ball, imp.knot
                )
            }
            Row::Ground { k, i, .. } => format!("ground clearance of quad {i} at knot {k}"),
            Row::Duration => "duration window".to_string(),
            Row::StepTie { k } => format!("equal steps on intervals {k} and {}", k + 1),
            Row::Apex { m, c } => {
                let imp = l.impacts[m];
                format!(
                    "impact {m} (quad {}, ball {}, knot {}): apex {} inside the station",
                    imp.quad,
                    imp.ball,
                    imp.knot,
                    ["x", "y"][c]
                )
            }
            Row::Clearance { g, r } => l.groups()[g].describe_row(r),
        }
    }

    fn gather<const M: usize>(x: &[f64], vars: &[usize; M]) -> SVector<f64, M> {
        SVector::<f64, M>::from_fn(|a, _| x[vars[a]])
    }
}

impl Nlp for Transcription<'_> {
    fn num_variables(&self) -> usize {
        self.lower.len()
    }

    fn num_constraints(&self) -> usize {
        self.n_cons
    }

    fn variable_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.copy_from_slice(&self.lower);
        upper.copy_from_slice(&self.upper);
    }

    fn constraint_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.copy_from_slice(&self.g_lower);
        upper.copy_from_slice(&self.g_upper);
    }

    fn initial_point(&self, x: &mut [f64]) {
        for (k, v) in x.iter_mut().enumerate() {
            *v = v_clamp(self.x0[k], self.lower[k], self.upper[k]);
        }
    }

    fn initial_multipliers(
        &self,
        lambda: &mut [f64],
        z_lower: &mut [f64],
        z_upper: &mut [f64],
    ) -> bool {
        match &self.warm {
            Some((l, zl, zu)) => {
                lambda.copy_from_slice(l);
                z_lower.copy_from_slice(zl);
                z_upper.copy_from_slice(zu);
                true
            }
            None => false,
        }
    }

    fn objective(&mut self, x: &[f64]) -> f64 {
        self.objective.value(x)
    }

    fn objective_gradient(&mut self, x: &[f64], grad: &mut [f64]) {
        self.objective.gradient(x, grad);
    }

    fn constraints(&mut self, x: &[f64], g: &mut [f64]) {
        let model = &self.task.model;
        let mut row = 0;
        let mut qb = self.quad_blocks.iter();
        let mut bb = self.ball_blocks.iter();
        for _k in 0..self.layout.knots {
            for _ in 0..self.layout.quads {
                let Some((i, vars)) = qb.next() else { return };
                let z = Self::gather(x, vars);
                let d = crate::defects::quad_defect_generic(&model.quads[*i], &model.world, &z);
                g[row..row + 6].copy_from_slice(d.as_slice());
                row += 6;
            }
            for _ in 0..self.layout.balls {
                let Some((_, _, vars)) = bb.next() else {
                    return;
                };
                let (d, _) = ball_defect(
                    &model.world,
                    x[vars[0]],
                    &gv(x, &vars[1..5]),
                    &gv(x, &vars[5..9]),
                );
                g[row..row + 4].copy_from_slice(&d);
                row += 4;
            }
        }
        for (m, imp) in self.layout.impacts.iter().enumerate() {
            let (q, b) = (&model.quads[imp.quad], &model.balls[imp.ball]);
            let z = Self::gather(x, &self.impact_pre[m]);
            let xq = z.fixed_rows::<6>(0).into_owned();
            let xb = z.fixed_rows::<4>(6).into_owned();
            let (pq, pb) = sim::reset::quad_ball_face_reset(q, b, &xq, &xb);
            let post = self.layout.post(m);
            for a in 0..6 {
                g[row + a] = x[post + a] - pq[a];
            }
            for a in 0..4 {
                g[row + 6 + a] = x[post + 6 + a] - pb[a];
            }
            let gd = crate::defects::guards_generic(q, b, &z);
            g[row + RESET_ROWS..row + IMPACT_ROWS].copy_from_slice(gd.as_slice());
            g[row + RESET_ROWS] -= x[self.layout.offset(m)];
            row += IMPACT_ROWS;
        }
        for k in 1..=self.layout.knots {
            for (i, q) in model.quads.iter().enumerate() {
                let xi = self.layout.quad_x(k, i);
                let corners = quad_lower_corners(q, x[xi + 1], x[xi + 2]);
                g[row] = corners[0].height;
                g[row + 1] = corners[1].height;
                row += 2;
            }
        }
        g[row] = (0..self.layout.knots).map(|k| x[self.layout.step(k)]).sum();
        for (p, &k) in self.layout.ties().iter().enumerate() {
            g[row + 1 + p] = x[self.layout.step(k)] - x[self.layout.step(k + 1)];
        }
        let grav = model.world.gravity;
        for (p, &m) in self.layout.apex_impacts().iter().enumerate() {
            let (a, _) = sim::dynamics::ball_apex(grav, &gv4(x, self.layout.post(m) + 6));
            g[self.row_apex + 2 * p..self.row_apex + 2 * p + 2].copy_from_slice(&a);
        }
        for sample in &self.clearance {
            sample.values(x, g);
        }
    }

    fn jacobian_nonzeros(&self) -> usize {
        self.jac_rows.len()
    }

    fn jacobian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        rows.copy_from_slice(&self.jac_rows);
        cols.copy_from_slice(&self.jac_cols);
    }

    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) {
        let model = &self.task.model;
        let mut e = 0;
        let mut qb = self.quad_blocks.iter();
        let mut bb = self.ball_blocks.iter();
        for _k in 0..self.layout.knots {
            for _ in 0..self.layout.quads {
                let Some((i, vars)) = qb.next() else { return };
                let z = Self::gather(x, vars);
                let (_, j) = quad_defect_jacobian(&model.quads[*i], &model.world, &z);
                for r in 0..6 {
                    for c in 0..QUAD_BLOCK {
                        values[e] = j[(r, c)];
                        e += 1;
                    }
                }
            }
            for _ in 0..self.layout.balls {
                let Some((_, _, vars)) = bb.next() else {
                    return;
                };
                let (_, j) = ball_defect(
                    &model.world,
                    x[vars[0]],
                    &gv(x, &vars[1..5]),
                    &gv(x, &vars[5..9]),
                );
                for row in &j {
                    for v in row {
                        values[e] = *v;
                        e += 1;
                    }
                }
            }
        }
        for (m, imp) in self.layout.impacts.iter().enumerate() {
            let (q, b) = (&model.quads[imp.quad], &model.balls[imp.ball]);
            let z = Self::gather(x, &self.impact_pre[m]);
            let xq = z.fixed_rows::<6>(0).into_owned();
            let xb = z.fixed_rows::<4>(6).into_owned();
            let (_, jr) = quad_ball_face_reset_jacobian(q, b, &xq, &xb);
            for r in 0..RESET_ROWS {
                values[e] = 1.0;
                e += 1;
                for c in 0..IMPACT_BLOCK {
                    values[e] = -jr[(r, c)];
                    e += 1;
                }
            }
            let (_, jg) = guards_jacobian(q, b, &z);
            for r in 0..GUARDS {
                for c in 0..IMPACT_BLOCK {
                    values[e] = jg[(r, c)];
                    e += 1;
                }
                if r == 0 {
                    values[e] = -1.0;
                    e += 1;
                }
            }
        }
        for k in 1..=self.layout.knots {
            for (i, q) in model.quads.iter().enumerate() {
                let xi = self.layout.quad_x(k, i);
                let corners = quad_lower_corners(q, x[xi + 1], x[xi + 2]);
                values[e] = 1.0;
                values[e + 1] = corners[0].d_theta;
                values[e + 2] = 1.0;
                values[e + 3] = corners[1].d_theta;
                e += 4;
            }
        }
        for _ in 0..self.layout.knots {
            values[e] = 1.0;
            e += 1;
        }
        for _ in self.layout.ties() {
            values[e] = 1.0;
            values[e + 1] = -1.0;
            e += 2;
        }
        let grav = model.world.gravity;
        for &m in self.layout.apex_impacts() {
            let (_, d) = sim::dynamics::ball_apex(grav, &gv4(x, self.layout.post(m) + 6));
            // The apex's x over (x, ẋ, ẏ), its y over (y, ẏ).
            values[e..e + 5].copy_from_slice(&[d[0][0], d[0][2], d[0][3], d[1][1], d[1][3]]);
            e += 5;
        }
        for sample in &self.clearance {
            debug_assert_eq!(sample.jac, e, "clearance entries in structure order");
            sample.jacobian(x, values);
            e += sample.rows() * sample.vars.len();
        }
    }

    fn hessian_nonzeros(&self) -> usize {
        self.hess_rows.len()
    }

    fn hessian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        rows.copy_from_slice(&self.hess_rows);
        cols.copy_from_slice(&self.hess_cols);
    }

    fn hessian_values(&mut self, x: &[f64], obj_factor: f64, lambda: &[f64], values: &mut [f64]) {
        values.fill(0.0);
        let model = &self.task.model;
        let l = &self.layout;
        self.objective.hessian(x, obj_factor, values);
        // Defects.
        let mut row = 0;
        let (mut qn, mut bn) = (0, 0);
        for _k in 0..l.knots {
            for _ in 0..l.quads {
                let (i, vars) = &self.quad_blocks[qn];
                let z = Self::gather(x, vars);
                let lam = SVector::<f64, 6>::from_column_slice(&lambda[row..row + 6]);
                let hm = quad_defect_hessian(&model.quads[*i], &model.world, &z, &lam);
                let idx = &self.h_quad[qn];
                let mut e = 0;
                for a in 0..QUAD_BLOCK {
                    for b in 0..=a {
                        values[idx[e]] += hm[(a, b)];
                        e += 1;
                    }
                }
                qn += 1;
                row += 6;
            }
            for _ in 0..l.balls {
                let [hv0x, hv0y, hv1x, hv1y] = self.h_ball[bn];
                // ∂²(λ_px (−h/2)(v0x + v1x))/∂h∂v = −λ_px / 2, likewise y.
                values[hv0x] += -0.5 * lambda[row];
                values[hv1x] += -0.5 * lambda[row];
                values[hv0y] += -0.5 * lambda[row + 1];
                values[hv1y] += -0.5 * lambda[row + 1];
                bn += 1;
                row += 4;
            }
        }
        for (m, imp) in l.impacts.iter().enumerate() {
            let (q, b) = (&model.quads[imp.quad], &model.balls[imp.ball]);
            let z = Self::gather(x, &self.impact_pre[m]);
            let xq = z.fixed_rows::<6>(0).into_owned();
            let xb = z.fixed_rows::<4>(6).into_owned();
            let mu = SVector::<f64, RESET_ROWS>::from_column_slice(&lambda[row..row + RESET_ROWS]);
            let hr = quad_ball_face_reset_hessian(q, b, &xq, &xb, &mu);
            let mg = SVector::<f64, GUARDS>::from_column_slice(
                &lambda[row + RESET_ROWS..row + IMPACT_ROWS],
            );
            let hg = guards_hessian(q, b, &z, &mg);
            let idx = &self.h_impact[m];
            let mut e = 0;
            for a in 0..IMPACT_BLOCK {
                for c in 0..=a {
                    values[idx[e]] += hg[(a, c)] - hr[(a, c)];
                    e += 1;
                }
            }
            row += IMPACT_ROWS;
        }
        let mut gn = 0;
        for k in 1..=l.knots {
            for (i, q) in model.quads.iter().enumerate() {
                let xi = l.quad_x(k, i);
                let corners = quad_lower_corners(q, x[xi + 1], x[xi + 2]);
                values[self.h_ground[gn]] +=
                    lambda[row] * corners[0].dd_theta + lambda[row + 1] * corners[1].dd_theta;
                gn += 1;
                row += 2;
            }
        }
        debug_assert_eq!(row, self.row_duration);
        let grav = model.world.gravity;
        for (p, idx) in self.h_apex.iter().enumerate() {
            let (lx, ly) = (
                lambda[self.row_apex + 2 * p],
                lambda[self.row_apex + 2 * p + 1],
            );
            values[idx[0]] += lx / grav;
            values[idx[1]] += ly / grav;
        }
        for sample in &self.clearance {
            sample.hessian(x, lambda, values);
        }
    }
}

fn v_clamp(v: f64, lo: f64, hi: f64) -> f64 {
    if v.is_finite() {
        v.max(lo).min(hi)
    } else if lo.is_finite() {
        lo
    } else if hi.is_finite() {
        hi
    } else {
        0.0
    }
}

/// The four values of `x` from index `b` (a ball's state).
fn gv4(x: &[f64], b: usize) -> [f64; 4] {
    [x[b], x[b + 1], x[b + 2], x[b + 3]]
}

fn gv(x: &[f64], vars: &[usize]) -> [f64; 4] {
    [x[vars[0]], x[vars[1]], x[vars[2]], x[vars[3]]]
}
