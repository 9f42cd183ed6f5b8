//! Variable layout of the collocation NLP.
//!
//! Knot-major: at each knot `k = 0..=N`, for each quad `[x (6), u (2)]`,
//! then for each ball `[x (4)]`; then the `N` time steps `h_k`; then, for
//! each impact `m`, the post-impact states `[x_q⁺ (6), x_b⁺ (4)]`; then one
//! contact offset `σ_m` per impact; then the separating lines of the
//! clearance groups ([`crate::clearance`]), one or two variables per group.
//!
//! Rows: the interval defects, the impacts, the ground rows, the duration,
//! the step ties, the apex rows (two per impact of a ball whose goal is
//! an apex box, [`task::BallGoal::apex`]), then the clearance groups' rows. Clearance groups (their
//! lines and rows) come last so that adding groups appends variables and
//! rows: a point of the smaller problem is a prefix of the larger one's.

use crate::clearance::Group;
use crate::problem::Impact;

/// Index arithmetic of the decision vector.
#[derive(Debug, Clone)]
pub struct Layout {
    /// Knot intervals N.
    pub knots: usize,
    /// Number of quads.
    pub quads: usize,
    /// Number of balls.
    pub balls: usize,
    per_knot: usize,
    steps: usize,
    posts: usize,
    /// Impacts, sorted by knot.
    pub impacts: Vec<Impact>,
    quad_impact: Vec<Option<usize>>,
    ball_impact: Vec<Option<usize>>,
    /// Intervals `k` whose step is tied to the next one (`h_k = h_{k+1}`).
    ties: Vec<usize>,
    offsets: usize,
    lines: usize,
    groups: Vec<Group>,
    /// Per group, its first line variable (from `lines`) and first row
    /// (from the first clearance row); one more entry for the totals.
    group_line: Vec<usize>,
    group_row: Vec<usize>,
    /// The impacts with apex rows (their ball's goal is an apex box), in
    /// impact order.
    apex: Vec<usize>,
}

impl Layout {
    /// The layout for `knots` intervals and the given impacts.
    pub fn new(knots: usize, quads: usize, balls: usize, impacts: &[Impact]) -> Self {
        let per_knot = 8 * quads + 4 * balls;
        let steps = (knots + 1) * per_knot;
        let posts = steps + knots;
        let mut impacts = impacts.to_vec();
        impacts.sort_by_key(|m| m.knot);
        let mut quad_impact = vec![None; (knots + 1) * quads];
        let mut ball_impact = vec![None; (knots + 1) * balls];
        for (m, imp) in impacts.iter().enumerate() {
            quad_impact[imp.knot * quads + imp.quad] = Some(m);
            ball_impact[imp.knot * balls + imp.ball] = Some(m);
        }
        let offsets = posts + 10 * impacts.len();
        let lines = offsets + impacts.len();
        Self {
            knots,
            quads,
            balls,
            per_knot,
            steps,
            posts,
            impacts,
            quad_impact,
            ball_impact,
            ties: Vec::new(),
            offsets,
            lines,
            groups: Vec::new(),
            group_line: vec![0],
            group_row: vec![0],
            apex: Vec::new(),
        }
    }

    /// Gives every impact of a ball `j` with `apex[j]` its two apex rows
    /// (a task's [`task::BallGoal::apex`] per ball; missing entries are
    /// false).
    #[must_use]
    pub fn with_apex(mut self, apex: &[bool]) -> Self {
        self.apex = (0..self.impacts.len())
            .filter(|&m| apex.get(self.impacts[m].ball).copied().unwrap_or(false))
            .collect();
        self
    }

    /// The layout of `task`'s problem with `knots` intervals and `impacts`
    /// (its apex rows per [`Layout::with_apex`]).
    pub fn of_task(task: &crate::problem::Task, knots: usize, impacts: &[Impact]) -> Self {
        let apex: Vec<bool> = task.ball_goals.iter().map(|g| g.apex).collect();
        Self::new(
            knots,
            task.model.quads.len(),
            task.model.balls.len(),
            impacts,
        )
        .with_apex(&apex)
    }

    /// The impacts with apex rows, in row order.
    pub fn apex_impacts(&self) -> &[usize] {
        &self.apex
    }

    /// Adds clearance groups (after any already there): their separating
    /// lines and rows ([`crate::clearance`]).
    #[must_use]
    pub fn with_groups(mut self, groups: &[Group]) -> Self {
        for g in groups {
            let (l, r) = (self.n_lines(), self.n_group_rows());
            self.groups.push(*g);
            self.group_line.push(l + g.lines());
            self.group_row.push(r + g.rows());
        }
        self
    }

    /// The clearance groups, in variable and row order.
    pub fn groups(&self) -> &[Group] {
        &self.groups
    }

    fn n_lines(&self) -> usize {
        self.group_line[self.groups.len()]
    }

    fn n_group_rows(&self) -> usize {
        self.group_row[self.groups.len()]
    }

    /// Ties the steps inside each segment between consecutive impact knots
    /// (of any body): `h_k = h_{k+1}` unless knot `k + 1` is an impact knot.
    #[must_use]
    pub fn with_step_ties(mut self, tie: bool) -> Self {
        self.ties = if tie {
            (0..self.knots.saturating_sub(1))
                .filter(|&k| !self.impacts.iter().any(|m| m.knot == k + 1))
                .collect()
        } else {
            Vec::new()
        };
        self
    }

    /// The tied intervals (see [`Layout::with_step_ties`]).
    pub fn ties(&self) -> &[usize] {
        &self.ties
    }

    /// Total number of variables.
    pub fn len(&self) -> usize {
        self.lines + self.n_lines()
    }

    /// Always false (there is at least one knot).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// First index of quad `i`'s state at knot `k`.
    pub fn quad_x(&self, k: usize, i: usize) -> usize {
        k * self.per_knot + 8 * i
    }

    /// First index of quad `i`'s input at knot `k`.
    pub fn quad_u(&self, k: usize, i: usize) -> usize {
        k * self.per_knot + 8 * i + 6
    }

    /// First index of ball `j`'s state at knot `k` (pre-impact at impact knots).
    pub fn ball_x(&self, k: usize, j: usize) -> usize {
        k * self.per_knot + 8 * self.quads + 4 * j
    }

    /// Index of the time step `h_k`.
    pub fn step(&self, k: usize) -> usize {
        self.steps + k
    }

    /// First index of impact `m`'s post-impact quad state (the ball's follows at +6).
    pub fn post(&self, m: usize) -> usize {
        self.posts + 10 * m
    }

    /// Index of impact `m`'s contact offset `σ_m` along the quad's top face.
    pub fn offset(&self, m: usize) -> usize {
        self.offsets + m
    }

    /// First index of group `g`'s separating line: its angle `φ`, then
    /// (quad–quad groups) its offset `β`.
    pub fn line(&self, g: usize) -> usize {
        self.lines + self.group_line[g]
    }

    /// The first row of group `g` (its rows follow).
    pub fn group_first_row(&self, g: usize) -> usize {
        self.row_starts()[4] + self.group_row[g]
    }

    /// The first apex row (impact `apex_impacts()[p]` has rows `2p`, `2p + 1`
    /// after it: its apex x and y).
    pub fn apex_first_row(&self) -> usize {
        self.row_starts()[3]
    }

    /// The impact of quad `i` at knot `k`, if any.
    pub fn quad_impact(&self, k: usize, i: usize) -> Option<usize> {
        self.quad_impact[k * self.quads + i]
    }

    /// The impact of ball `j` at knot `k`, if any.
    pub fn ball_impact(&self, k: usize, j: usize) -> Option<usize> {
        self.ball_impact[k * self.balls + j]
    }

    /// Where interval `k` starts for quad `i`: the post-impact state if knot `k` is its impact knot.
    pub fn quad_start(&self, k: usize, i: usize) -> usize {
        self.quad_impact(k, i)
            .map_or(self.quad_x(k, i), |m| self.post(m))
    }

    /// Where interval `k` starts for ball `j`.
    pub fn ball_start(&self, k: usize, j: usize) -> usize {
        self.ball_impact(k, j)
            .map_or(self.ball_x(k, j), |m| self.post(m) + 6)
    }
}

/// What a constraint row of the NLP is (see [`crate::transcription`] for the order).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Row {
    /// Component `c` of quad `i`'s defect on interval `k`.
    QuadDefect {
        /// Interval.
        k: usize,
        /// Quad.
        i: usize,
        /// Component 0..6.
        c: usize,
    },
    /// Component `c` of ball `j`'s defect on interval `k`.
    BallDefect {
        /// Interval.
        k: usize,
        /// Ball.
        j: usize,
        /// Component 0..4.
        c: usize,
    },
    /// Row `c` of impact `m`: 0..10 the reset map, 10..13 the guards.
    Impact {
        /// Impact index (knot order).
        m: usize,
        /// Row within the impact block.
        c: usize,
    },
    /// Corner `c` (0, 1) ground clearance of quad `i` at knot `k ≥ 1`.
    Ground {
        /// Knot.
        k: usize,
        /// Quad.
        i: usize,
        /// Lower corner.
        c: usize,
    },
    /// The duration window.
    Duration,
    /// `h_k − h_{k+1} = 0` (steps tied within a segment).
    StepTie {
        /// Interval.
        k: usize,
    },
    /// Apex row `c` (0: x, 1: y) of impact `m`: the apex of the ball's
    /// flight after it, from its post-impact state.
    Apex {
        /// Impact index (knot order).
        m: usize,
        /// 0 for the apex's x, 1 for its y.
        c: usize,
    },
    /// Row `r` of clearance group `g` ([`crate::clearance::Group::rows`]).
    Clearance {
        /// Group index (layout order).
        g: usize,
        /// Row within the group.
        r: usize,
    },
}

/// Rows of an impact's reset `x⁺ − Δ(x⁻) = 0`: a quad's 6 and a ball's 4
/// post-impact states.
pub const RESET_ROWS: usize = 10;

/// Rows per impact: the reset ([`RESET_ROWS`]) and the guards
/// ([`crate::defects::GUARDS`]).
pub const IMPACT_ROWS: usize = RESET_ROWS + crate::defects::GUARDS;

impl Layout {
    /// A phrase naming variable `v` (for diagnostics), e.g. "quad 3's
    /// pitch at knot 79".
    pub fn describe_variable(&self, v: usize) -> String {
        const QUAD: [&str; 8] = [
            "x",
            "y",
            "pitch",
            "x velocity",
            "y velocity",
            "pitch rate",
            "left thrust",
            "right thrust",
        ];
        const BALL: [&str; 4] = ["x", "y", "x velocity", "y velocity"];
        if v < self.steps {
            let (k, r) = (v / self.per_knot, v % self.per_knot);
            return if r < 8 * self.quads {
                format!("quad {}'s {} at knot {k}", r / 8, QUAD[r % 8])
            } else {
                let r = r - 8 * self.quads;
                format!("ball {}'s {} at knot {k}", r / 4, BALL[r % 4])
            };
        }
        if v < self.posts {
            return format!("the time step of interval {}", v - self.steps);
        }
        if v < self.offsets {
            let (m, r) = ((v - self.posts) / 10, (v - self.posts) % 10);
            return if r < 6 {
                format!("impact {m}'s post-impact quad {}", QUAD[r])
            } else {
                format!("impact {m}'s post-impact ball {}", BALL[r - 6])
            };
        }
        if v < self.lines {
            return format!("impact {}'s contact offset", v - self.offsets);
        }
        if v < self.len() {
            let line = v - self.lines;
            let g = self.group_line.partition_point(|&first| first <= line) - 1;
            return format!(
                "clearance group {g}'s separating line (variable {})",
                line - self.group_line[g]
            );
        }
        format!("variable {v} (out of range)")
    }
}

impl Layout {
    /// First rows of: the impacts, the ground rows, the duration row, the
    /// apex rows (after the step ties), the clearance rows.
    fn row_starts(&self) -> [usize; 5] {
        let intervals = self.knots * (6 * self.quads + 4 * self.balls);
        let impacts = intervals + IMPACT_ROWS * self.impacts.len();
        let ground = impacts + 2 * self.knots * self.quads;
        let apex = ground + 1 + self.ties.len();
        [intervals, impacts, ground, apex, apex + 2 * self.apex.len()]
    }

    /// Number of constraint rows.
    pub fn rows(&self) -> usize {
        self.row_starts()[4] + self.n_group_rows()
    }

    /// What constraint row `row` is.
    pub fn row(&self, row: usize) -> Row {
        let [r_imp, r_ground, r_dur, r_apex, r_clear] = self.row_starts();
        if row < r_imp {
            let per = 6 * self.quads + 4 * self.balls;
            let (k, r) = (row / per, row % per);
            return if r < 6 * self.quads {
                Row::QuadDefect {
                    k,
                    i: r / 6,
                    c: r % 6,
                }
            } else {
                let r = r - 6 * self.quads;
                Row::BallDefect {
                    k,
                    j: r / 4,
                    c: r % 4,
                }
            };
        }
        if row < r_ground {
            let r = row - r_imp;
            return Row::Impact {
                m: r / IMPACT_ROWS,
                c: r % IMPACT_ROWS,
            };
        }
        if row < r_dur {
            let r = row - r_ground;
            return Row::Ground {
                k: 1 + r / (2 * self.quads),
                i: (r / 2) % self.quads,
                c: r % 2,
            };
        }
        if row >= r_clear {
            let r = row - r_clear;
            let g = self.group_row.partition_point(|&first| first <= r) - 1;
            return Row::Clearance {
                g,
                r: r - self.group_row[g],
            };
        }
        if row >= r_apex {
            let r = row - r_apex;
            return Row::Apex {
                m: self.apex[r / 2],
                c: r % 2,
            };
        }
        match self.ties.get(row.wrapping_sub(r_dur + 1)) {
            Some(&k) => Row::StepTie { k },
            None => Row::Duration,
        }
    }

    /// The index of a row (inverse of [`Layout::row`]), if it exists here.
    pub fn row_index(&self, row: Row) -> Option<usize> {
        let [r_imp, r_ground, r_dur, r_apex, r_clear] = self.row_starts();
        let (n, nq, nb) = (self.knots, self.quads, self.balls);
        match row {
            Row::QuadDefect { k, i, c } if k < n && i < nq && c < 6 => {
                Some(k * (6 * nq + 4 * nb) + 6 * i + c)
            }
            Row::BallDefect { k, j, c } if k < n && j < nb && c < 4 => {
                Some(k * (6 * nq + 4 * nb) + 6 * nq + 4 * j + c)
            }
            Row::Impact { m, c } if m < self.impacts.len() && c < IMPACT_ROWS => {
                Some(r_imp + IMPACT_ROWS * m + c)
            }
            Row::Ground { k, i, c } if (1..=n).contains(&k) && i < nq && c < 2 => {
                Some(r_ground + 2 * ((k - 1) * nq + i) + c)
            }
            Row::Duration => Some(r_dur),
            Row::StepTie { k } => self
                .ties
                .iter()
                .position(|&t| t == k)
                .map(|p| r_dur + 1 + p),
            Row::Clearance { g, r } if g < self.groups.len() && r < self.groups[g].rows() => {
                Some(r_clear + self.group_row[g] + r)
            }
            Row::Apex { m, c } if c < 2 => self
                .apex
                .iter()
                .position(|&a| a == m)
                .map(|p| r_apex + 2 * p + c),
            _ => None,
        }
    }

    /// The index of the group of `pair` on interval `interval`, if any.
    pub fn group_index(&self, group: &Group) -> Option<usize> {
        self.groups.iter().position(|g| g == group)
    }

    /// For a problem that starts at knot `shift` of `old` (re-planning),
    /// the old index of each new variable and of each new constraint row
    /// (`None` where there is no counterpart).
    pub fn shift_map(
        &self,
        old: &Layout,
        shift: usize,
    ) -> (Vec<Option<usize>>, Vec<Option<usize>>) {
        let mut vars = vec![None; self.len()];
        for j in 0..=self.knots {
            let k = j + shift;
            if k > old.knots {
                break;
            }
            for i in 0..self.quads {
                for a in 0..8 {
                    vars[self.quad_x(j, i) + a] = Some(old.quad_x(k, i) + a);
                }
            }
            for b in 0..self.balls {
                for a in 0..4 {
                    vars[self.ball_x(j, b) + a] = Some(old.ball_x(k, b) + a);
                }
            }
            if j < self.knots && k < old.knots {
                vars[self.step(j)] = Some(old.step(k));
            }
        }
        let old_impact = |m: usize| {
            let imp = self.impacts[m];
            old.quad_impact(imp.knot + shift, imp.quad)
        };
        for m in 0..self.impacts.len() {
            if let Some(mo) = old_impact(m) {
                for a in 0..10 {
                    vars[self.post(m) + a] = Some(old.post(mo) + a);
                }
                vars[self.offset(m)] = Some(old.offset(mo));
            }
        }
        let old_group = |g: usize| {
            let group = self.groups[g];
            old.group_index(&Group {
                interval: group.interval + shift,
                ..group
            })
        };
        for g in 0..self.groups.len() {
            if let Some(go) = old_group(g) {
                for a in 0..self.groups[g].lines() {
                    vars[self.line(g) + a] = Some(old.line(go) + a);
                }
            }
        }
        let rows = (0..self.rows())
            .map(|r| {
                let shifted = match self.row(r) {
                    Row::QuadDefect { k, i, c } => Row::QuadDefect { k: k + shift, i, c },
                    Row::BallDefect { k, j, c } => Row::BallDefect { k: k + shift, j, c },
                    Row::Impact { m, c } => Row::Impact {
                        m: old_impact(m)?,
                        c,
                    },
                    Row::Ground { k, i, c } => Row::Ground { k: k + shift, i, c },
                    Row::Duration => Row::Duration,
                    Row::StepTie { k } => Row::StepTie { k: k + shift },
                    Row::Apex { m, c } => Row::Apex {
                        m: old_impact(m)?,
                        c,
                    },
                    Row::Clearance { g, r } => Row::Clearance {
                        g: old_group(g)?,
                        r,
                    },
                };
                old.row_index(shifted)
            })
            .collect();
        (vars, rows)
    }
}
