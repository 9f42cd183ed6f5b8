//! The graph-search sequencer: per ball a layered graph (petgraph) of
//! feasible (slot, quad) impacts with exact ballistic vertical flights, a
//! best-first merge of the balls' best paths that resolves quad conflicts
//! (one quad needed at two places, or too soon), and the exact LP of the
//! abstract model on the most promising conflict-free choices.

use crate::candidate::{from_solution, Candidate, Source};
use crate::eval::evaluate;
use crate::model::{AbstractSolution, Choice, Ctx, SlotImpact, Structure};
use crate::watch::Watch;
use crate::{Sequencer, SequencerError, SequencerSettings};
use petgraph::graph::{DiGraph, NodeIndex};
use petgraph::visit::EdgeRef;
use std::cmp::Ordering;
use std::collections::{BTreeMap, BinaryHeap, HashMap, HashSet};
use std::time::Instant;
use task::Task;

/// The graph-search sequencer (see the crate docs).
#[derive(Debug, Clone, Copy, Default)]
pub struct GraphSearch;

/// What a graph search did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GraphReport {
    /// End slots searched.
    pub end_slots: usize,
    /// Complete per-ball paths found (all end slots).
    pub ball_paths: usize,
    /// Combinations popped in the merge.
    pub expansions: usize,
    /// Conflict-free combinations found.
    pub combinations: usize,
    /// Exact LP evaluations, and how many were feasible.
    pub evaluations: usize,
    /// Feasible LP evaluations.
    pub feasible: usize,
    /// Total wall-clock time, s.
    pub seconds: f64,
    /// Whether the wall clock (`time_limit`, the safety net) cut the
    /// search before its work bounds did: then its candidates depend on
    /// the machine's speed and load.
    pub cut_by_time: bool,
}

/// The choice of `c` on `ctx`'s slot grid (times matched to slots).
pub(crate) fn choice_of(ctx: &Ctx, c: &Candidate) -> Option<Choice> {
    let slot = |t: f64| -> Option<usize> {
        let s = ctx.slot_of(t);
        ((ctx.t(s) - t).abs() < 0.5 * ctx.set.slot.max(1e-6)).then_some(s)
    };
    let impacts = c
        .sequence
        .iter()
        .zip(&c.guess.impacts)
        .map(|(m, g)| {
            Some(SlotImpact {
                slot: slot(g.t)?,
                quad: m.quad,
                ball: m.ball,
            })
        })
        .collect::<Option<Vec<_>>>()?;
    let ch = Choice {
        impacts,
        end: slot(c.guess.final_time)?,
    }
    .normalized();
    ctx.valid(&ch).then_some(ch)
}

#[derive(Debug, Clone, Copy)]
enum Node {
    Start,
    Impact { quad: usize, slot: usize },
    End,
}

/// A partial path of one ball: where it is at its last node.
#[derive(Debug, Clone)]
struct Label {
    cost: f64,
    /// Height and vertical speed (pre-impact) at the node.
    y: f64,
    v: f64,
    /// Impacts so far: (slot, quad, Δv_y).
    hits: Vec<(usize, usize, f64)>,
}

/// The layered graph of one ball and one end slot, with what its
/// dynamic programme needs.
struct Layered {
    graph: DiGraph<Node, ()>,
    start: NodeIndex,
    ball: usize,
    end: usize,
    t_end: f64,
    start_label: Label,
}

/// A complete path of one ball to the end slot.
#[derive(Debug, Clone)]
struct BallPath {
    cost: f64,
    hits: Vec<(usize, usize, f64)>,
    /// Estimated x of the ball at each hit.
    xs: Vec<f64>,
}

/// Distance a body starting at rest-relative speed covers in `t` with
/// acceleration `a` and speed bound `v`.
fn reach(t: f64, a: f64, v: f64) -> f64 {
    if a <= 0.0 {
        return v * t;
    }
    let t1 = v / a;
    if t <= t1 {
        0.5 * a * t * t
    } else {
        v * t - 0.5 * v * v / a
    }
}

struct Search<'a> {
    ctx: &'a Ctx,
}

impl Search<'_> {
    /// The ball's height at an impact of quad `q` at its starting height
    /// (within its height bounds): the top face plus the radius.
    fn contact_height(&self, q: usize, b: usize) -> f64 {
        let qc = &self.ctx.quads[q];
        let hr = self.ctx.gap[q][b];
        (qc.start[1] + hr).clamp(qc.y_min + hr, qc.y_max + hr)
    }

    /// The kick at an impact from pre-impact `v` to launch `vp`: its cost
    /// (hit speed) and whether the quad can give it.
    fn kick(&self, q: usize, b: usize, v: f64, vp: f64) -> Option<f64> {
        let ctx = self.ctx;
        let (c, _) = ctx.law[q][b];
        let dy = vp - v;
        let w = dy / c;
        let wq = v + w;
        if w < ctx.w_min - 1e-9 || wq.abs() > ctx.quads[q].v_max || v > 0.0 {
            return None;
        }
        Some(ctx.set.cost_hit * w + ctx.set.cost_impact)
    }

    /// A flight launched at `vp` from height `y` over `tau`: its cost, or
    /// `None` above the apex bound.
    fn flight(&self, y: f64, vp: f64) -> Option<f64> {
        let ctx = self.ctx;
        let apex = if vp > 0.0 {
            y + vp * vp / (2.0 * ctx.g)
        } else {
            y
        };
        if apex > ctx.y_cap + 1e-9 {
            return None;
        }
        Some(ctx.set.cost_flight * 2.0 / 3.0 * vp.max(0.0).powi(3) / ctx.g)
    }

    /// The balls' complete paths to end slot `end`, best first (at most
    /// `keep`, at most two per structure).
    fn ball_paths(&self, b: usize, end: usize, keep: usize) -> Vec<BallPath> {
        let lay = self.layered_graph(b, end);
        let mut done = self.dynamic_programme(&lay);
        done.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        let mut per: HashMap<Vec<usize>, usize> = HashMap::new();
        done.retain(|p| {
            let k = per.entry(p.hits.iter().map(|h| h.1).collect()).or_default();
            *k += 1;
            *k <= 2
        });
        done.truncate(keep);
        done
    }

    /// Nominal straight-line x of ball `b` at time `t` towards its goal at `t_end`, for the quads' reach.
    fn x_nominal(&self, b: usize, t: f64, t_end: f64) -> f64 {
        let bc = &self.ctx.balls[b];
        bc.start[0] + (bc.goal[0] - bc.start[0]) * (t / t_end).min(1.0)
    }

    /// Ball `b`'s free flight from its start, `(y, v)` at time `t`.
    fn free_flight(&self, b: usize, t: f64) -> (f64, f64) {
        let bc = &self.ctx.balls[b];
        let g = self.ctx.g;
        (
            bc.start[1] + bc.start[3] * t - 0.5 * g * t * t,
            bc.start[3] - g * t,
        )
    }

    /// The layered DAG of ball `b`'s feasible impacts up to end slot `end`:
    /// a node per (quad, slot) within the quad's reach of the ball's
    /// nominal x, edges from the start where the free fall meets the quad's
    /// vertical reach, between impacts `impact_gap` apart, and to the end.
    fn layered_graph(&self, b: usize, end: usize) -> Layered {
        let ctx = self.ctx;
        let bc = &ctx.balls[b];
        let g = ctx.g;
        let t_end = ctx.t(end);
        let mut graph: DiGraph<Node, ()> = DiGraph::new();
        let start = graph.add_node(Node::Start);
        let mut nodes: Vec<(NodeIndex, usize, usize)> = Vec::new();
        for s in 1..end {
            for q in 0..ctx.nq {
                let qc = &ctx.quads[q];
                let t = ctx.t(s);
                let ax = qc.tan_acc * g;
                let dx = (self.x_nominal(b, t, t_end) - qc.start[0]).abs();
                if dx > reach(t, ax, qc.v_max) + qc.w + 0.5 {
                    continue;
                }
                let n = graph.add_node(Node::Impact { quad: q, slot: s });
                nodes.push((n, q, s));
            }
        }
        let end_n = graph.add_node(Node::End);
        graph.add_edge(start, end_n, ());
        for &(n, q, s) in &nodes {
            let qc = &ctx.quads[q];
            // First impact: the ball's free fall, the quad's vertical reach.
            let (y, _) = self.free_flight(b, ctx.t(s));
            let hr = ctx.gap[q][b];
            if y - hr >= qc.y_min
                && y - hr <= qc.y_max
                && (y - hr - qc.start[1]).abs() <= reach(ctx.t(s), qc.a_up(g), qc.v_max)
            {
                graph.add_edge(start, n, ());
            }
            graph.add_edge(n, end_n, ());
            for &(m, _, s2) in &nodes {
                if s2 > s && ctx.back[s2].is_some_and(|bk| bk >= s) {
                    graph.add_edge(n, m, ());
                }
            }
        }
        Layered {
            graph,
            start,
            ball: b,
            end,
            t_end,
            start_label: Label {
                cost: 0.0,
                y: bc.start[1],
                v: bc.start[3],
                hits: Vec::new(),
            },
        }
    }

    /// The dynamic programme over the layered graph in node order (a
    /// topological order by construction), keeping the best `graph_paths`
    /// labels per node: the complete paths that reach the end.
    fn dynamic_programme(&self, lay: &Layered) -> Vec<BallPath> {
        let ctx = self.ctx;
        let graph = &lay.graph;
        let mut labels: HashMap<NodeIndex, Vec<Label>> = HashMap::new();
        labels.insert(lay.start, vec![lay.start_label.clone()]);
        let mut done: Vec<BallPath> = Vec::new();
        let order: Vec<NodeIndex> = graph.node_indices().collect();
        for u in order {
            let Some(mut here) = labels.remove(&u) else {
                continue;
            };
            here.sort_by(|a, b| a.cost.total_cmp(&b.cost));
            here.truncate(ctx.set.graph_paths);
            let from = match graph[u] {
                Node::Impact { quad, slot } => Some((quad, slot)),
                Node::Start => None,
                Node::End => continue,
            };
            for e in graph.edges(u) {
                let v = e.target();
                for l in &here {
                    if l.hits.len() >= ctx.ranks && !matches!(graph[v], Node::End) {
                        continue;
                    }
                    match (from, graph[v]) {
                        (None, Node::Impact { quad, slot }) => {
                            labels
                                .entry(v)
                                .or_default()
                                .push(self.first_impact(lay, quad, slot));
                        }
                        (Some(u), Node::Impact { quad, slot }) => {
                            if let Some(next) = self.next_impact(lay, l, u, (quad, slot)) {
                                labels.entry(v).or_default().push(next);
                            }
                        }
                        (_, Node::End) => done.extend(self.to_end(lay, l, from)),
                        _ => {}
                    }
                }
            }
        }
        done
    }

    /// The label at a first impact of quad `quad` at `slot`: the free fall
    /// there, costing the quad's travel to the ball's nominal x.
    fn first_impact(&self, lay: &Layered, quad: usize, slot: usize) -> Label {
        let ctx = self.ctx;
        let t = ctx.t(slot);
        let (y, v) = self.free_flight(lay.ball, t);
        Label {
            cost: ctx.set.cost_travel
                * (self.x_nominal(lay.ball, t, lay.t_end) - ctx.quads[quad].start[0]).abs(),
            y,
            v,
            hits: Vec::new(),
        }
    }

    /// Label `l` at the impact of `(quad, slot)` = `from` carried on to the
    /// impact `to`: the exact vertical flight between the contact heights,
    /// or `None` when the kick or the flight is out of bounds.
    fn next_impact(
        &self,
        lay: &Layered,
        l: &Label,
        from: (usize, usize),
        to: (usize, usize),
    ) -> Option<Label> {
        let ctx = self.ctx;
        let g = ctx.g;
        let ((q, us), (quad, slot)) = (from, to);
        let tau = ctx.t(slot) - ctx.t(us);
        let y2 = self.contact_height(quad, lay.ball);
        let vp = (y2 - l.y) / tau + 0.5 * g * tau;
        let kc = self.kick(q, lay.ball, l.v, vp)?;
        let fc = self.flight(l.y, vp)?;
        let mut hits = l.hits.clone();
        hits.push((us, q, vp - l.v));
        let travel = ctx.set.cost_travel
            * (self.x_nominal(lay.ball, ctx.t(slot), lay.t_end) - ctx.quads[quad].start[0]).abs();
        Some(Label {
            cost: l.cost + kc + fc + travel,
            y: y2,
            v: vp - g * tau,
            hits,
        })
    }

    /// The complete path of label `l` (at the start, or at the impact
    /// `from`) flown on to the goal at the end slot, with its horizontal
    /// channel; `None` when the goal's height or speed is missed.
    fn to_end(&self, lay: &Layered, l: &Label, from: Option<(usize, usize)>) -> Option<BallPath> {
        let ctx = self.ctx;
        let g = ctx.g;
        let bc = &ctx.balls[lay.ball];
        let us = from.map_or(0, |f| f.1);
        let tau = lay.t_end - ctx.t(us);
        let (hits, fc, vend) = match from {
            None => {
                // No impact: the free flight itself.
                let (y, v) = self.free_flight(lay.ball, tau);
                if (y - bc.goal[1]).abs() > bc.tol {
                    return None;
                }
                (Vec::new(), 0.0, v)
            }
            Some((q, _)) => {
                let vp = (bc.goal[1] - l.y) / tau + 0.5 * g * tau;
                let kc = self.kick(q, lay.ball, l.v, vp)?;
                let fc = self.flight(l.y, vp)?;
                let mut hits = l.hits.clone();
                hits.push((us, q, vp - l.v));
                (hits, kc + fc, vp - g * tau)
            }
        };
        if let Some((gv, tol)) = bc.goal_vel {
            if (vend - gv[1]).abs() > tol {
                return None;
            }
        }
        self.horizontal(lay.ball, lay.end, &hits, l.cost + fc, vend)
    }

    /// The horizontal channel of a complete path: the kicks that carry the
    /// ball to its goal x with the least tilt loss (`Δv_x,k ∝ Δv_y,k (T − t_k)`),
    /// within the cone; the cost of the path with it, and the ball's x at each hit.
    fn horizontal(
        &self,
        b: usize,
        end: usize,
        hits: &[(usize, usize, f64)],
        cost: f64,
        vend: f64,
    ) -> Option<BallPath> {
        let ctx = self.ctx;
        let bc = &ctx.balls[b];
        let t_end = ctx.t(end);
        let free = bc.start[0] + bc.start[2] * t_end;
        let d = bc.goal[0] - free;
        let d_eff = if d.abs() <= bc.tol {
            0.0
        } else {
            d - bc.tol * d.signum()
        };
        let denom: f64 = hits
            .iter()
            .map(|&(s, _, dy)| dy * (t_end - ctx.t(s)).powi(2))
            .sum();
        let lambda = if d_eff == 0.0 {
            0.0
        } else if denom > 1e-12 {
            d_eff / denom
        } else {
            return None;
        };
        let mut xi = 0.0;
        let mut u = bc.start[2];
        let mut xs = Vec::with_capacity(hits.len());
        let mut x = bc.start[0];
        let mut t_prev = 0.0;
        for &(s, q, dy) in hits {
            let t = ctx.t(s);
            x += u * (t - t_prev);
            t_prev = t;
            xs.push(x);
            let dvx = lambda * dy * (t_end - t);
            if dvx.abs() > ctx.quads[q].tan_cone * dy * 0.95 {
                return None;
            }
            xi += dvx * dvx / dy.max(1e-9);
            u += dvx;
        }
        if u.abs() > bc.u_max {
            return None;
        }
        if let Some((gv, tol)) = bc.goal_vel {
            if (u - gv[0]).abs() > tol {
                return None;
            }
        }
        let speed = u.abs() + vend.abs();
        Some(BallPath {
            cost: cost + ctx.set.cost_tilt * xi + ctx.set.cost_goal_speed * speed,
            hits: hits.to_vec(),
            xs,
        })
    }
}

/// A combination of per-ball paths in the merge's heap.
#[derive(Debug, Clone, PartialEq)]
struct Combo {
    cost: f64,
    idx: Vec<usize>,
}
impl Eq for Combo {}
impl Ord for Combo {
    fn cmp(&self, o: &Self) -> Ordering {
        o.cost
            .total_cmp(&self.cost)
            .then_with(|| o.idx.cmp(&self.idx))
    }
}
impl PartialOrd for Combo {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// Whether the paths' impacts are compatible: the impact budget, each
/// quad's impacts `quad_gap` apart, and each quad able to fly between
/// the estimated ball positions of its consecutive impacts.
fn compatible(ctx: &Ctx, paths: &[&BallPath]) -> bool {
    let total: usize = paths.iter().map(|p| p.hits.len()).sum();
    if total > ctx.max_impacts {
        return false;
    }
    for q in 0..ctx.nq {
        let qc = &ctx.quads[q];
        let mut mine: Vec<(f64, f64)> = paths
            .iter()
            .flat_map(|p| {
                p.hits
                    .iter()
                    .zip(&p.xs)
                    .filter(|(h, _)| h.1 == q)
                    .map(|(h, &x)| (ctx.t(h.0), x))
            })
            .collect();
        mine.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut prev = (0.0, qc.start[0]);
        for (i, &(t, x)) in mine.iter().enumerate() {
            if i > 0 && t - prev.0 < ctx.set.quad_gap - 1e-9 {
                return false;
            }
            let slack = 2.0 * ctx.offset_max + 0.1;
            if (x - prev.1).abs() > reach(t - prev.0, qc.tan_acc * ctx.g, qc.v_max) + slack {
                return false;
            }
            prev = (t, x);
        }
    }
    true
}

impl GraphSearch {
    /// Runs the search; also returns what it did.
    pub fn run(
        &self,
        task: &Task,
        settings: &SequencerSettings,
    ) -> Result<(Vec<Candidate>, GraphReport), SequencerError> {
        let watch = Watch::new(settings.time_limit);
        let Some(ctx) = Ctx::new(task, settings)? else {
            return Ok((Vec::new(), GraphReport::default()));
        };
        Ok(self.run_in(&ctx, &watch))
    }

    /// [`GraphSearch::run`] on a built model under the safety net `watch`.
    pub(crate) fn run_in(&self, ctx: &Ctx, watch: &Watch) -> (Vec<Candidate>, GraphReport) {
        let t0 = Instant::now();
        let mut report = GraphReport::default();
        let sols = self.solutions(ctx, watch, &mut report);
        report.seconds = t0.elapsed().as_secs_f64();
        report.cut_by_time = watch.cut();
        let out = sols
            .iter()
            .filter_map(|s| from_solution(ctx, s, Source::Graph))
            .collect();
        (out, report)
    }

    /// The end slots searched: at most `graph_end_slots`, evenly spread,
    /// the last always included.
    fn end_slots(ctx: &Ctx) -> Vec<usize> {
        let span = ctx.end_max + 1 - ctx.end_min;
        let count = span.min(ctx.set.graph_end_slots);
        let mut ends: Vec<usize> = (0..count)
            .map(|i| ctx.end_max - (i * (span - 1)) / count.max(2).saturating_sub(1).max(1))
            .filter(|&s| s >= ctx.end_min)
            .collect();
        ends.sort_unstable();
        ends.dedup();
        ends
    }

    /// The best-first merge of the balls' path lists for end slot `end`
    /// (a heap over index tuples, at most `budget` pops, at most
    /// `graph_evaluations` conflict-free finds): the valid choices found,
    /// with their estimated costs, and the pops spent.
    fn merge(
        ctx: &Ctx,
        lists: &[Vec<BallPath>],
        end: usize,
        budget: usize,
    ) -> (Vec<(f64, Choice)>, usize) {
        let mut combos = Vec::new();
        let mut heap = BinaryHeap::new();
        let mut seen: HashSet<Vec<usize>> = HashSet::new();
        let first = vec![0usize; ctx.nb];
        heap.push(Combo {
            cost: lists.iter().map(|l| l[0].cost).sum(),
            idx: first.clone(),
        });
        seen.insert(first);
        let mut pops = 0;
        let mut found = 0;
        while let Some(c) = heap.pop() {
            pops += 1;
            if pops > budget || found >= ctx.set.graph_evaluations {
                break;
            }
            let paths: Vec<&BallPath> = c
                .idx
                .iter()
                .enumerate()
                .map(|(b, &i)| &lists[b][i])
                .collect();
            if compatible(ctx, &paths) {
                found += 1;
                let impacts = paths
                    .iter()
                    .enumerate()
                    .flat_map(|(b, p)| {
                        p.hits.iter().map(move |h| SlotImpact {
                            slot: h.0,
                            quad: h.1,
                            ball: b,
                        })
                    })
                    .collect();
                let ch = Choice { impacts, end }.normalized();
                if ctx.valid(&ch) {
                    combos.push((c.cost, ch));
                }
            }
            for b in 0..ctx.nb {
                let mut idx = c.idx.clone();
                idx[b] += 1;
                if idx[b] < lists[b].len() && seen.insert(idx.clone()) {
                    let cost = c.cost - lists[b][idx[b] - 1].cost + lists[b][idx[b]].cost;
                    heap.push(Combo { cost, idx });
                }
            }
        }
        (combos, pops)
    }

    pub(crate) fn solutions(
        &self,
        ctx: &Ctx,
        watch: &Watch,
        report: &mut GraphReport,
    ) -> Vec<AbstractSolution> {
        let set = &ctx.set;
        let search = Search { ctx };
        let ends = Self::end_slots(ctx);
        report.end_slots = ends.len();
        let keep = set.graph_paths * 2;
        let mut combos: Vec<(f64, Choice)> = Vec::new();
        let per_end_budget = (set.graph_expansions / ends.len().max(1)).max(1);
        for &end in &ends {
            if watch.expired() {
                break;
            }
            let lists: Vec<Vec<BallPath>> = (0..ctx.nb)
                .map(|b| search.ball_paths(b, end, keep))
                .collect();
            report.ball_paths += lists.iter().map(Vec::len).sum::<usize>();
            if lists.iter().any(Vec::is_empty) {
                continue;
            }
            let (found, pops) = Self::merge(ctx, &lists, end, per_end_budget);
            combos.extend(found);
            report.expansions += pops;
        }
        report.combinations = combos.len();
        combos.sort_by(|a, b| a.0.total_cmp(&b.0));
        // Exact LPs, best estimate first, one feasible solution per structure.
        let mut best: BTreeMap<Structure, AbstractSolution> = BTreeMap::new();
        let mut tried_per: HashMap<Structure, usize> = HashMap::new();
        for (_, ch) in combos {
            if report.evaluations >= set.graph_evaluations
                || best.len() >= set.candidates + 3
                || watch.expired()
            {
                break;
            }
            let st = ch.structure(ctx.nb);
            if best.contains_key(&st) {
                continue;
            }
            let tries = tried_per.entry(st.clone()).or_default();
            if *tries >= 3 {
                continue;
            }
            *tries += 1;
            report.evaluations += 1;
            if let Some(sol) = evaluate(ctx, &ch, watch, true) {
                report.feasible += 1;
                best.insert(st, sol);
            }
        }
        let mut out: Vec<AbstractSolution> = best.into_values().collect();
        out.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        out.truncate(set.candidates);
        out
    }
}

impl Sequencer for GraphSearch {
    fn propose(
        &self,
        task: &Task,
        settings: &SequencerSettings,
    ) -> Result<Vec<Candidate>, SequencerError> {
        Ok(self.run(task, settings)?.0)
    }
}
