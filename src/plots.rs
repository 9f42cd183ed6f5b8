//! Plots and a replay of a plan document, written next to `plan.json`.
//!
//! [`write_plots`] writes four files into a directory:
//!
//! * `ball_paths.svg`: every ball's planned path (the optimized knots, joined
//!   by the exact ballistic arcs the balls fly between knots) and its
//!   simulated path in the x–y plane, to scale (equal axes), with the planned
//!   impacts (open markers), the simulated quad–ball impacts (filled
//!   markers), the quads at the planned impacts (faint outlines), the goal
//!   boxes and the ground (the seed paper's Fig. 5).
//! * `quad_states.svg`: x, y and θ of every quad against time, plan (knots)
//!   against simulation, one row of three panels per quad (Fig. 6).
//! * `inputs.svg`: u1 and u2 of every quad against time, plan (linear between
//!   knots) against simulation (held from each sample on), with the thrust
//!   bound and the hover thrust.
//! * `replay.html`: a self-contained page (inline script and canvas, nothing
//!   fetched) that animates the simulated run to scale, with the planned ball
//!   paths faint behind it. A time slider, play/pause, a 0.25×/1× speed
//!   switch; `replay.html#t=0.8` opens it paused at t = 0.8 s. Without a
//!   simulation the page animates the plan's knots (linear in between). The
//!   data is embedded as JSON in `<script type="application/json"
//!   id="replay-data">`.
//!
//! Without a simulation the SVGs show the plan alone; without a trajectory,
//! the simulation alone.

use std::error::Error as StdError;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use serde_json::{json, Value};
use sim::hybrid::{Body, EventKind};

use crate::output::SimulationDoc;
use crate::plan::PlanDoc;
use trajopt::{Task, Trajectory};

/// The files [`write_plots`] writes, in order.
pub const PLOT_FILES: [&str; 4] = [
    "ball_paths.svg",
    "quad_states.svg",
    "inputs.svg",
    "replay.html",
];

/// Why the plots could not be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlotError {
    /// The document has neither a trajectory nor a simulation.
    #[error("nothing to plot: the document has neither a trajectory nor a simulation")]
    Empty,
    /// The document does not fit the scenario, or is ragged.
    #[error("{field}: {problem}")]
    Shape {
        /// Where in the document, e.g. `trajectory.balls[1]`.
        field: String,
        /// What is wrong with it.
        problem: String,
    },
    /// Drawing a plot failed.
    #[error("{}: cannot draw: {message}", .path.display())]
    Draw {
        /// The file being drawn.
        path: PathBuf,
        /// The backend's message.
        message: String,
    },
    /// A file could not be written.
    #[error("{}: cannot write: {error}", .path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// The replay's data could not be serialised.
    #[error("cannot serialise the replay data: {0}")]
    Json(#[from] serde_json::Error),
}

/// Writes `ball_paths.svg`, `quad_states.svg`, `inputs.svg` and
/// `replay.html` into `dir` (created if missing) and returns their paths, in
/// that order. See the module documentation for what they show.
pub fn write_plots(doc: &PlanDoc, task: &Task, dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    let data = Data::new(doc, task)?;
    std::fs::create_dir_all(dir).map_err(|error| PlotError::Write {
        path: dir.to_path_buf(),
        error,
    })?;
    let mut written = Vec::new();
    let [paths, states, inputs, replay] = PLOT_FILES;
    for (name, draw) in [
        (paths, draw_ball_paths as fn(&Data<'_>) -> DrawResult),
        (states, draw_quad_states),
        (inputs, draw_inputs),
    ] {
        let path = dir.join(name);
        let svg = draw(&data).map_err(|e| PlotError::Draw {
            path: path.clone(),
            message: e.to_string(),
        })?;
        write_file(&path, &svg)?;
        written.push(path);
    }
    let path = dir.join(replay);
    write_file(&path, &replay_html(&data)?)?;
    written.push(path);
    Ok(written)
}

/// Written atomically (a temporary sibling renamed over it), so a kill or
/// a full disk never leaves a truncated figure.
fn write_file(path: &Path, text: &str) -> Result<(), PlotError> {
    crate::output::write_atomic(path, text.as_bytes()).map_err(|e| match e {
        crate::output::OutputError::Write { path, error } => PlotError::Write { path, error },
        other => PlotError::Write {
            path: path.to_path_buf(),
            error: std::io::Error::other(other.to_string()),
        },
    })
}

type DrawResult = Result<String, Box<dyn StdError>>;

// ---------------------------------------------------------------------------
// The data, checked against the scenario.

/// The plan at its knots, with fixed-size states.
struct Plan<'a> {
    t: &'a [f64],
    quads: Vec<Vec<[f64; 6]>>,
    inputs: Vec<Vec<[f64; 2]>>,
    balls: Vec<Vec<[f64; 4]>>,
    impacts: Vec<Impact>,
}

/// A planned impact, checked.
struct Impact {
    quad: usize,
    ball: usize,
    knot: usize,
    t: f64,
    quad_pre: [f64; 6],
    ball_post: [f64; 4],
}

struct Data<'a> {
    scenario: &'a Task,
    name: &'a str,
    achieved: Option<bool>,
    failure: Option<&'a str>,
    plan: Option<Plan<'a>>,
    sim: Option<&'a SimulationDoc>,
    n_quads: usize,
    n_balls: usize,
}

fn shape(field: impl Into<String>, problem: impl Into<String>) -> PlotError {
    PlotError::Shape {
        field: field.into(),
        problem: problem.into(),
    }
}

fn series<const N: usize>(
    bodies: &[Vec<nalgebra::SVector<f64, N>>],
    count: usize,
    samples: usize,
    field: &str,
) -> Result<Vec<Vec<[f64; N]>>, PlotError> {
    if bodies.len() != count {
        return Err(shape(
            field,
            format!(
                "expected {count} bodies (the scenario's), found {}",
                bodies.len()
            ),
        ));
    }
    bodies
        .iter()
        .enumerate()
        .map(|(i, b)| {
            if b.len() != samples {
                return Err(shape(
                    format!("{field}[{i}]"),
                    format!("expected {samples} states, found {}", b.len()),
                ));
            }
            Ok(b.iter().map(|s| (*s).into()).collect())
        })
        .collect()
}

fn check_sim<const N: usize>(
    bodies: &[Vec<[f64; N]>],
    count: usize,
    samples: usize,
    field: &str,
) -> Result<(), PlotError> {
    if bodies.len() != count {
        return Err(shape(
            field,
            format!(
                "expected {count} bodies (the scenario's), found {}",
                bodies.len()
            ),
        ));
    }
    match bodies.iter().position(|b| b.len() != samples) {
        Some(i) => Err(shape(
            format!("{field}[{i}]"),
            format!("expected {samples} samples, found {}", bodies[i].len()),
        )),
        None => Ok(()),
    }
}

impl<'a> Data<'a> {
    fn new(doc: &'a PlanDoc, scenario: &'a Task) -> Result<Self, PlotError> {
        let n_quads = scenario.model.quads.len();
        let n_balls = scenario.model.balls.len();
        if scenario.ball_goals.len() != n_balls {
            return Err(shape("scenario.ball_goals", "expected one goal per ball"));
        }
        let plan = doc
            .trajectory
            .as_ref()
            .map(|t| Plan::new(t, n_quads, n_balls))
            .transpose()?;
        // A simulation without samples (the simulator could not start) is
        // drawn as no simulation.
        let sim = doc.simulation.as_ref().filter(|s| !s.t.is_empty());
        if let Some(s) = sim {
            let n = s.t.len();
            check_sim(&s.quads, n_quads, n, "simulation.quads")?;
            check_sim(&s.inputs, n_quads, n, "simulation.inputs")?;
            check_sim(&s.balls, n_balls, n, "simulation.balls")?;
        }
        if plan.is_none() && sim.is_none() {
            return Err(PlotError::Empty);
        }
        Ok(Self {
            scenario,
            name: &doc.scenario,
            achieved: doc.achieved,
            failure: doc.failure.as_deref(),
            plan,
            sim,
            n_quads,
            n_balls,
        })
    }

    fn gravity(&self) -> f64 {
        self.scenario.model.world.gravity
    }

    fn ground(&self) -> f64 {
        self.scenario.model.world.ground
    }

    /// The last time of the plan and of the simulation.
    fn t_end(&self) -> f64 {
        let p = self.plan.as_ref().and_then(|p| p.t.last().copied());
        let s = self.sim.and_then(|s| s.t.last().copied());
        p.into_iter().chain(s).fold(0.0, f64::max)
    }

    /// Ball j's planned path: the knots joined by the ballistic arcs.
    fn planned_ball_path(&self, j: usize) -> Vec<(f64, f64)> {
        const PER_INTERVAL: usize = 12;
        let Some(p) = &self.plan else {
            return Vec::new();
        };
        let g = self.gravity();
        let balls = &p.balls[j];
        let mut out = Vec::with_capacity(balls.len() * PER_INTERVAL);
        for k in 0..balls.len() {
            let from = p
                .impacts
                .iter()
                .rev()
                .find(|m| m.ball == j && m.knot == k)
                .map_or(balls[k], |m| m.ball_post);
            out.push((from[0], from[1]));
            if k + 1 == balls.len() {
                break;
            }
            let h = p.t[k + 1] - p.t[k];
            for i in 1..PER_INTERVAL {
                let s = h * i as f64 / PER_INTERVAL as f64;
                out.push((
                    from[0] + from[2] * s,
                    from[1] + from[3] * s - 0.5 * g * s * s,
                ));
            }
        }
        out
    }

    /// Ball j's simulated path, with the positions at its events inserted
    /// in time order (the kinks fall between samples).
    fn simulated_ball_path(&self, j: usize) -> Vec<(f64, f64)> {
        let Some(s) = self.sim else { return Vec::new() };
        let mut events = ball_events(s, j).into_iter().peekable();
        let mut out = Vec::with_capacity(s.t.len() + 8);
        for (t, x) in s.t.iter().zip(&s.balls[j]) {
            while let Some((_, e)) = events.next_if(|(te, _)| te <= t) {
                out.push(e);
            }
            out.push((x[0], x[1]));
        }
        out.extend(events.map(|(_, e)| e));
        out
    }

    /// Ball positions of the simulated quad–ball impacts of ball j.
    fn simulated_impacts(&self, j: usize) -> Vec<(f64, f64)> {
        let Some(s) = self.sim else { return Vec::new() };
        s.events
            .iter()
            .filter(|e| e.kind == EventKind::QuadBall)
            .filter_map(|e| body_position(e, Body::Ball(j)))
            .collect()
    }

    /// Times of the simulated quad–ball impacts of quad i.
    fn simulated_impact_times(&self, i: usize) -> Vec<f64> {
        let Some(s) = self.sim else { return Vec::new() };
        s.events
            .iter()
            .filter(|e| e.kind == EventKind::QuadBall && e.bodies.contains(&Body::Quad(i)))
            .map(|e| e.t)
            .collect()
    }

    fn planned_impact_times(&self, i: usize) -> Vec<f64> {
        self.plan
            .iter()
            .flat_map(|p| p.impacts.iter().filter(move |m| m.quad == i).map(|m| m.t))
            .collect()
    }
}

impl<'a> Plan<'a> {
    fn new(t: &'a Trajectory, n_quads: usize, n_balls: usize) -> Result<Self, PlotError> {
        let n = t.t.len();
        if n == 0 {
            return Err(shape("trajectory.t", "expected at least one knot"));
        }
        let quads = series(&t.quads, n_quads, n, "trajectory.quads")?;
        let inputs = series(&t.inputs, n_quads, n, "trajectory.inputs")?;
        let balls = series(&t.balls, n_balls, n, "trajectory.balls")?;
        let impacts = t
            .impacts
            .iter()
            .enumerate()
            .map(|(i, m)| {
                if m.quad >= n_quads || m.ball >= n_balls || m.knot >= n {
                    return Err(shape(
                        format!("trajectory.impacts[{i}]"),
                        format!(
                            "quad {}, ball {}, knot {} out of range",
                            m.quad, m.ball, m.knot
                        ),
                    ));
                }
                Ok(Impact {
                    quad: m.quad,
                    ball: m.ball,
                    knot: m.knot,
                    t: m.t,
                    quad_pre: m.quad_pre.into(),
                    ball_post: m.ball_post.into(),
                })
            })
            .collect::<Result<_, _>>()?;
        Ok(Self {
            t: &t.t,
            quads,
            inputs,
            balls,
            impacts,
        })
    }
}

/// (time, ball position) of every event of ball j.
fn ball_events(s: &SimulationDoc, j: usize) -> Vec<(f64, (f64, f64))> {
    s.events
        .iter()
        .filter_map(|e| body_position(e, Body::Ball(j)).map(|p| (e.t, p)))
        .collect()
}

fn body_position(e: &sim::hybrid::Event, body: Body) -> Option<(f64, f64)> {
    let i = e.bodies.iter().position(|b| *b == body)?;
    let x = e.pre.get(i)?;
    Some((*x.first()?, *x.get(1)?))
}

/// Corners of a quad's contact rectangle.
fn quad_corners(x: &[f64], hw: f64, hh: f64) -> Vec<(f64, f64)> {
    let (s, c) = x[2].sin_cos();
    [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
        .iter()
        .map(|(a, b)| {
            (
                x[0] + a * hw * c - b * hh * s,
                x[1] + a * hw * s + b * hh * c,
            )
        })
        .collect()
}

// ---------------------------------------------------------------------------
// Drawing helpers.

const FONT: &str = "sans-serif";
const BALL_COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];
const PLAN_COLOR: RGBColor = RGBColor(230, 110, 20);
const SIM_COLOR: RGBColor = RGBColor(31, 119, 180);
const GOAL_COLOR: RGBColor = RGBColor(40, 150, 60);
const GREY: RGBColor = RGBColor(130, 130, 130);
const REPLAN_COLOR: RGBColor = RGBColor(150, 60, 170);
const GROUND_COLOR: RGBColor = RGBColor(110, 80, 50);
const DASH: (u32, u32) = (7, 4);

fn ball_color(j: usize) -> RGBColor {
    BALL_COLORS[j % BALL_COLORS.len()]
}

/// A legend entry's sample.
#[derive(Clone, Copy)]
enum Key {
    Line(RGBColor),
    Dashed(RGBColor),
    DashedKnots(RGBColor),
    Open(RGBColor),
    Filled(RGBColor),
    Box(RGBColor),
    Outline(RGBColor),
    VLine(RGBColor, bool),
    HDashed(RGBColor),
}

const LEGEND_ROW: u32 = 24;

fn entry_width(label: &str) -> u32 {
    44 + (label.chars().count() as f64 * 7.6) as u32 + 22
}

/// Entries (indices) per row when the legend wraps at `width` pixels.
fn legend_rows(entries: &[(Key, String)], width: u32) -> Vec<Vec<usize>> {
    let mut rows: Vec<Vec<usize>> = vec![Vec::new()];
    let mut used = 0;
    for (i, (_, label)) in entries.iter().enumerate() {
        let w = entry_width(label);
        if used + w > width && used > 0 {
            rows.push(Vec::new());
            used = 0;
        }
        used += w;
        if let Some(r) = rows.last_mut() {
            r.push(i);
        }
    }
    rows
}

fn legend_height(entries: &[(Key, String)], width: u32) -> u32 {
    legend_rows(entries, width).len() as u32 * LEGEND_ROW + 6
}

fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(Key, String)],
    x0: i32,
) -> Result<(), Box<dyn StdError>>
where
    DB::ErrorType: 'static,
{
    let width = area.dim_in_pixel().0.saturating_sub(x0 as u32);
    for (r, row) in legend_rows(entries, width).iter().enumerate() {
        let y = r as i32 * LEGEND_ROW as i32 + LEGEND_ROW as i32 / 2;
        let mut x = x0;
        for &i in row {
            let (key, label) = &entries[i];
            let (a, b) = (x, x + 36);
            match *key {
                Key::Line(c) => {
                    area.draw(&PathElement::new(vec![(a, y), (b, y)], c.stroke_width(2)))?
                }
                Key::Dashed(c) => area.draw(&DashedPathElement::new(
                    vec![(a, y), (b, y)],
                    DASH.0,
                    DASH.1,
                    c.stroke_width(2),
                ))?,
                Key::DashedKnots(c) => {
                    area.draw(&DashedPathElement::new(
                        vec![(a, y), (b, y)],
                        DASH.0,
                        DASH.1,
                        c.stroke_width(2),
                    ))?;
                    area.draw(&Circle::new((a + 18, y), 2, c.filled()))?;
                }
                Key::Open(c) => area.draw(&Circle::new((a + 18, y), 5, c.stroke_width(2)))?,
                Key::Filled(c) => area.draw(&Circle::new((a + 18, y), 4, c.filled()))?,
                Key::Box(c) => {
                    area.draw(&Rectangle::new(
                        [(a + 8, y - 7), (b - 8, y + 7)],
                        c.mix(0.15).filled(),
                    ))?;
                    area.draw(&Rectangle::new(
                        [(a + 8, y - 7), (b - 8, y + 7)],
                        c.stroke_width(1),
                    ))?;
                }
                Key::Outline(c) => area.draw(&Rectangle::new(
                    [(a + 2, y - 3), (b - 2, y + 3)],
                    c.stroke_width(1),
                ))?,
                Key::HDashed(c) => area.draw(&DashedPathElement::new(
                    vec![(a, y), (b, y)],
                    3,
                    3,
                    c.stroke_width(1),
                ))?,
                Key::VLine(c, dashed) => {
                    let pts = vec![(a + 18, y - 8), (a + 18, y + 8)];
                    if dashed {
                        area.draw(&DashedPathElement::new(pts, 3, 3, c.stroke_width(1)))?;
                    } else {
                        area.draw(&PathElement::new(pts, c.stroke_width(1)))?;
                    }
                }
            }
            area.draw(&Text::new(
                label.clone(),
                (b + 8, y),
                TextStyle::from((FONT, 14).into_font()).pos(
                    plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Left,
                        plotters::style::text_anchor::VPos::Center,
                    ),
                ),
            ))?;
            x += entry_width(label) as i32;
        }
    }
    Ok(())
}

fn draw_title<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<(), Box<dyn StdError>>
where
    DB::ErrorType: 'static,
{
    area.draw(&Text::new(
        title.to_owned(),
        (12, 10),
        (FONT, 19).into_font(),
    ))?;
    Ok(())
}

/// A range padded by `pad` of its span (or by `min_pad` when it is tiny).
fn padded(lo: f64, hi: f64, pad: f64, min_pad: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) || lo > hi {
        return (-1.0, 1.0);
    }
    let p = ((hi - lo) * pad).max(min_pad);
    (lo - p, hi + p)
}

fn extent(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        })
}

/// A tick label: no float noise, no `-0`.
fn tick(v: f64) -> String {
    let r = (v * 1e9).round() / 1e9;
    if r == 0.0 {
        "0".to_owned()
    } else {
        format!("{r}")
    }
}

fn title_of(d: &Data<'_>, what: &str) -> String {
    let verdict = match (d.sim.is_some(), d.achieved) {
        (false, _) => "plan only".to_owned(),
        (true, Some(true)) => "achieved".to_owned(),
        (true, _) => "not achieved".to_owned(),
    };
    format!("{} — {what} ({verdict})", d.name)
}

// ---------------------------------------------------------------------------
// ball_paths.svg

fn draw_ball_paths(d: &Data<'_>) -> DrawResult {
    let planned: Vec<_> = (0..d.n_balls).map(|j| d.planned_ball_path(j)).collect();
    let simulated: Vec<_> = (0..d.n_balls).map(|j| d.simulated_ball_path(j)).collect();
    let model = &d.scenario.model;
    let quads_at_impacts: Vec<Vec<(f64, f64)>> = d
        .plan
        .iter()
        .flat_map(|p| p.impacts.iter())
        .map(|m| {
            let q = &model.quads[m.quad];
            quad_corners(&m.quad_pre, q.half_width, q.half_height)
        })
        .collect();

    // Bounds: paths, goal boxes, the quads at impact, the ground.
    let goals = &d.scenario.ball_goals;
    let all_x = planned.iter().chain(&simulated).flatten().map(|p| p.0);
    let all_y = planned.iter().chain(&simulated).flatten().map(|p| p.1);
    let goal_x = goals
        .iter()
        .flat_map(|g| [g.position.x - g.tolerance, g.position.x + g.tolerance]);
    let goal_y = goals
        .iter()
        .flat_map(|g| [g.position.y - g.tolerance, g.position.y + g.tolerance]);
    let quad_x = quads_at_impacts.iter().flatten().map(|p| p.0);
    let quad_y = quads_at_impacts.iter().flatten().map(|p| p.1);
    let (x_lo, x_hi) = extent(all_x.chain(goal_x).chain(quad_x));
    let (y_lo, y_hi) = extent(all_y.chain(goal_y).chain(quad_y).chain([d.ground()]));
    let (mut x_lo, mut x_hi) = padded(x_lo, x_hi, 0.04, 0.1);
    let (mut y_lo, mut y_hi) = padded(y_lo, y_hi, 0.06, 0.1);

    // Equal scaling: the plotting area's aspect follows the data's, within
    // limits; beyond them the shorter range is widened.
    const PLOT_W: u32 = 1000;
    const LEFT: u32 = 70;
    const BOTTOM: u32 = 50;
    const MARGIN: u32 = 12;
    let scale = f64::from(PLOT_W) / (x_hi - x_lo);
    let mut plot_h = ((y_hi - y_lo) * scale).round();
    let clamped = plot_h.clamp(260.0, 900.0);
    if clamped != plot_h {
        plot_h = clamped;
        let want_y = plot_h / scale;
        if want_y > y_hi - y_lo {
            let extra = want_y - (y_hi - y_lo);
            y_lo -= extra / 2.0;
            y_hi += extra / 2.0;
        } else {
            let want_x = (y_hi - y_lo) * f64::from(PLOT_W) / plot_h;
            let extra = want_x - (x_hi - x_lo);
            x_lo -= extra / 2.0;
            x_hi += extra / 2.0;
        }
    }
    let plot_h = plot_h as u32;

    let mut entries: Vec<(Key, String)> = Vec::new();
    let replanned = d.sim.is_some_and(|s| !s.replans.is_empty());
    let first = if replanned { " (first plan)" } else { "" };
    for j in 0..d.n_balls {
        if d.plan.is_some() {
            entries.push((
                Key::Dashed(ball_color(j)),
                format!("ball {j} planned{first}"),
            ));
        }
        if d.sim.is_some() {
            entries.push((Key::Line(ball_color(j)), format!("ball {j} simulated")));
        }
    }
    if d.plan.is_some() {
        entries.push((Key::Open(BLACK), "planned impact".into()));
        entries.push((Key::Outline(GREY), "quad at planned impact".into()));
    }
    if d.sim.is_some() {
        entries.push((Key::Filled(BLACK), "simulated impact".into()));
    }
    entries.push((Key::Box(GOAL_COLOR), "goal box (± tolerance)".into()));
    entries.push((Key::Line(GROUND_COLOR), "ground".into()));

    let width = LEFT + PLOT_W + 2 * MARGIN + 10;
    let title_h = 40;
    let legend_h = legend_height(&entries, width - 24);
    let height = title_h + legend_h + plot_h + BOTTOM + 2 * MARGIN;

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE)?;
        let (title, rest) = root.split_vertically(title_h);
        let (legend, body) = rest.split_vertically(legend_h);
        draw_title(
            &title,
            &title_of(d, "ball paths in the x–y plane, to scale"),
        )?;
        draw_legend(&legend, &entries, 12)?;
        let mut chart = ChartBuilder::on(&body)
            .margin(MARGIN)
            .margin_right(MARGIN + 10)
            .x_label_area_size(BOTTOM)
            .y_label_area_size(LEFT)
            .build_cartesian_2d(x_lo..x_hi, y_lo..y_hi)?;
        chart
            .configure_mesh()
            .x_desc("x [m]")
            .y_desc("y [m]")
            .axis_desc_style((FONT, 15))
            .label_style((FONT, 13))
            .x_label_formatter(&|v| tick(*v))
            .y_label_formatter(&|v| tick(*v))
            .max_light_lines(1)
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()?;

        // Ground: the line, shaded below.
        let g = d.ground();
        if g > y_lo {
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x_lo, y_lo), (x_hi, g)],
                GROUND_COLOR.mix(0.12).filled(),
            )))?;
        }
        chart.draw_series(LineSeries::new(
            [(x_lo, g), (x_hi, g)],
            GROUND_COLOR.stroke_width(2),
        ))?;

        for (j, goal) in goals.iter().enumerate() {
            let (x, y, r) = (goal.position.x, goal.position.y, goal.tolerance);
            let corners = [(x - r, y - r), (x + r, y + r)];
            chart.draw_series(std::iter::once(Rectangle::new(
                corners,
                GOAL_COLOR.mix(0.15).filled(),
            )))?;
            chart.draw_series(std::iter::once(Rectangle::new(
                corners,
                GOAL_COLOR.stroke_width(1),
            )))?;
            chart.draw_series(std::iter::once(Text::new(
                format!("goal {j}"),
                (x - r, y + r),
                TextStyle::from((FONT, 12).into_font())
                    .color(&GOAL_COLOR)
                    .pos(plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Left,
                        plotters::style::text_anchor::VPos::Bottom,
                    )),
            )))?;
        }

        for corners in &quads_at_impacts {
            chart.draw_series(std::iter::once(Polygon::new(
                corners.clone(),
                GREY.mix(0.12).filled(),
            )))?;
            let mut closed = corners.clone();
            closed.push(corners[0]);
            chart.draw_series(LineSeries::new(closed, GREY.mix(0.8).stroke_width(1)))?;
        }

        for j in 0..d.n_balls {
            let c = ball_color(j);
            if !simulated[j].is_empty() {
                chart.draw_series(LineSeries::new(
                    simulated[j].iter().copied(),
                    c.stroke_width(2),
                ))?;
            }
            if !planned[j].is_empty() {
                chart.draw_series(DashedLineSeries::new(
                    planned[j].iter().copied(),
                    DASH.0,
                    DASH.1,
                    c.mix(0.75).stroke_width(2),
                ))?;
            }
            // Start.
            if let Some(&p) = planned[j].first().or(simulated[j].first()) {
                chart.draw_series(std::iter::once(Text::new(
                    format!("ball {j}"),
                    p,
                    TextStyle::from((FONT, 13).into_font()).color(&c).pos(
                        plotters::style::text_anchor::Pos::new(
                            plotters::style::text_anchor::HPos::Left,
                            plotters::style::text_anchor::VPos::Bottom,
                        ),
                    ),
                )))?;
                chart.draw_series(std::iter::once(Cross::new(p, 4, c.stroke_width(2))))?;
            }
        }
        for j in 0..d.n_balls {
            let c = ball_color(j);
            if let Some(p) = &d.plan {
                let at = p
                    .impacts
                    .iter()
                    .filter(|m| m.ball == j)
                    .map(|m| (m.ball_post[0], m.ball_post[1]));
                chart.draw_series(at.map(|q| Circle::new(q, 6, c.stroke_width(2))))?;
            }
            chart.draw_series(
                d.simulated_impacts(j)
                    .into_iter()
                    .map(|q| Circle::new(q, 4, c.filled())),
            )?;
        }
        root.present()?;
    }
    Ok(svg)
}

// ---------------------------------------------------------------------------
// Time-series panels (quad_states.svg, inputs.svg)

/// One panel: a plan series (knots), a simulation series, impact times.
struct Panel {
    title: String,
    y_desc: String,
    plan: Vec<(f64, f64)>,
    sim: Vec<(f64, f64)>,
    planned_impacts: Vec<f64>,
    simulated_impacts: Vec<f64>,
    /// Horizontal reference lines (value, label).
    refs: Vec<(f64, String)>,
}

const PANEL_W: u32 = 440;
const PANEL_H: u32 = 270;

fn panel_entries(
    d: &Data<'_>,
    plan_label: &str,
    sim_label: &str,
    refs: bool,
) -> Vec<(Key, String)> {
    let mut entries = Vec::new();
    if d.plan.is_some() {
        entries.push((Key::DashedKnots(PLAN_COLOR), plan_label.to_owned()));
    }
    if d.sim.is_some() {
        entries.push((Key::Line(SIM_COLOR), sim_label.to_owned()));
    }
    if d.plan.is_some() {
        entries.push((Key::VLine(PLAN_COLOR, true), "planned impact".into()));
    }
    if d.sim.is_some() {
        entries.push((Key::VLine(SIM_COLOR, false), "simulated impact".into()));
    }
    if d.sim.is_some_and(|s| !s.replans.is_empty()) {
        entries.push((Key::VLine(REPLAN_COLOR, false), "re-plan".into()));
    }
    if refs {
        entries.push((Key::HDashed(GREY), "0, hover m g / 2, thrust_max".into()));
    }
    entries
}

fn draw_panels(
    d: &Data<'_>,
    what: &str,
    entries: &[(Key, String)],
    panels: &[Vec<Panel>],
) -> DrawResult {
    let cols = panels.iter().map(Vec::len).max().unwrap_or(1).max(1);
    let rows = panels.len().max(1);
    let width = cols as u32 * PANEL_W + 20;
    let title_h = 40;
    let legend_h = legend_height(entries, width - 24);
    let height = title_h + legend_h + rows as u32 * PANEL_H + 10;
    let t_end = d.t_end().max(1e-3);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE)?;
        let (title, rest) = root.split_vertically(title_h);
        let (legend, body) = rest.split_vertically(legend_h);
        draw_title(&title, &title_of(d, what))?;
        draw_legend(&legend, entries, 12)?;
        let body = body.margin(0, 10, 10, 10);
        let cells = body.split_evenly((rows, cols));
        for (r, row) in panels.iter().enumerate() {
            for (c, p) in row.iter().enumerate() {
                let area = &cells[r * cols + c];
                let values = p
                    .plan
                    .iter()
                    .chain(&p.sim)
                    .map(|v| v.1)
                    .chain(p.refs.iter().map(|v| v.0));
                let (lo, hi) = extent(values);
                let (lo, hi) = padded(lo, hi, 0.08, 0.02);
                let mut chart = ChartBuilder::on(area)
                    .caption(&p.title, (FONT, 15))
                    .margin(8)
                    .x_label_area_size(36)
                    .y_label_area_size(58)
                    .build_cartesian_2d(0.0..t_end, lo..hi)?;
                chart
                    .configure_mesh()
                    .x_desc("t [s]")
                    .y_desc(p.y_desc.as_str())
                    .axis_desc_style((FONT, 13))
                    .label_style((FONT, 12))
                    .x_labels(8)
                    .y_labels(6)
                    .x_label_formatter(&|v| tick(*v))
                    .y_label_formatter(&|v| tick(*v))
                    .max_light_lines(2)
                    .light_line_style(RGBColor(238, 238, 238))
                    .bold_line_style(RGBColor(220, 220, 220))
                    .draw()?;
                for (v, _) in &p.refs {
                    chart.draw_series(DashedLineSeries::new(
                        [(0.0, *v), (t_end, *v)],
                        3,
                        3,
                        GREY.stroke_width(1),
                    ))?;
                }
                for r in d.sim.iter().flat_map(|s| &s.replans) {
                    chart.draw_series(DashedLineSeries::new(
                        [(r.t, lo), (r.t, hi)],
                        1,
                        3,
                        REPLAN_COLOR.stroke_width(2),
                    ))?;
                }
                for &t in &p.planned_impacts {
                    chart.draw_series(DashedLineSeries::new(
                        [(t, lo), (t, hi)],
                        3,
                        3,
                        PLAN_COLOR.mix(0.7).stroke_width(1),
                    ))?;
                }
                for &t in &p.simulated_impacts {
                    chart.draw_series(LineSeries::new(
                        [(t, lo), (t, hi)],
                        SIM_COLOR.mix(0.45).stroke_width(1),
                    ))?;
                }
                if !p.sim.is_empty() {
                    chart.draw_series(LineSeries::new(
                        p.sim.iter().copied(),
                        SIM_COLOR.stroke_width(2),
                    ))?;
                }
                if !p.plan.is_empty() {
                    chart.draw_series(DashedLineSeries::new(
                        p.plan.iter().copied(),
                        DASH.0,
                        DASH.1,
                        PLAN_COLOR.stroke_width(2),
                    ))?;
                    chart.draw_series(
                        p.plan
                            .iter()
                            .map(|&q| Circle::new(q, 2, PLAN_COLOR.filled())),
                    )?;
                }
            }
        }
        root.present()?;
    }
    Ok(svg)
}

fn draw_quad_states(d: &Data<'_>) -> DrawResult {
    let labels = [("x", "x [m]"), ("y", "y [m]"), ("θ", "θ [rad]")];
    let panels: Vec<Vec<Panel>> = (0..d.n_quads)
        .map(|i| {
            labels
                .iter()
                .enumerate()
                .map(|(c, (name, unit))| Panel {
                    title: format!("quad {i}: {name}"),
                    y_desc: (*unit).to_owned(),
                    plan: d
                        .plan
                        .iter()
                        .flat_map(|p| p.t.iter().zip(&p.quads[i]).map(|(t, x)| (*t, x[c])))
                        .collect(),
                    sim: d
                        .sim
                        .iter()
                        .flat_map(|s| s.t.iter().zip(&s.quads[i]).map(|(t, x)| (*t, x[c])))
                        .collect(),
                    planned_impacts: d.planned_impact_times(i),
                    simulated_impacts: d.simulated_impact_times(i),
                    refs: Vec::new(),
                })
                .collect()
        })
        .collect();
    let plan_label = if d.sim.is_some_and(|s| !s.replans.is_empty()) {
        "first plan (knots)"
    } else {
        "plan (knots)"
    };
    let entries = panel_entries(d, plan_label, "simulation", false);
    draw_panels(d, "quad states x, y, θ", &entries, &panels)
}

fn draw_inputs(d: &Data<'_>) -> DrawResult {
    let model = &d.scenario.model;
    let g = d.gravity();
    let panels: Vec<Vec<Panel>> = (0..d.n_quads)
        .map(|i| {
            let q = &model.quads[i];
            (0..2)
                .map(|c| Panel {
                    title: format!("quad {i}: u{}", c + 1),
                    y_desc: format!("u{} [N]", c + 1),
                    plan: d
                        .plan
                        .iter()
                        .flat_map(|p| p.t.iter().zip(&p.inputs[i]).map(|(t, u)| (*t, u[c])))
                        .collect(),
                    sim: d
                        .sim
                        .iter()
                        .flat_map(|s| held(&s.t, &s.inputs[i], c))
                        .collect(),
                    planned_impacts: d.planned_impact_times(i),
                    simulated_impacts: d.simulated_impact_times(i),
                    refs: vec![
                        (q.thrust_max, "thrust_max".into()),
                        (0.0, "0".into()),
                        (q.mass * g / 2.0, "hover".into()),
                    ],
                })
                .collect()
        })
        .collect();
    let plan_label = if d.sim.is_some_and(|s| !s.replans.is_empty()) {
        "first plan (linear between knots)"
    } else {
        "plan (linear between knots)"
    };
    let entries = panel_entries(d, plan_label, "simulation (held)", true);
    draw_panels(d, "rotor thrusts u1, u2", &entries, &panels)
}

/// A zero-order-hold staircase of component c.
fn held(t: &[f64], u: &[[f64; 2]], c: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(2 * t.len());
    for (k, (tk, uk)) in t.iter().zip(u).enumerate() {
        out.push((*tk, uk[c]));
        if let Some(next) = t.get(k + 1) {
            out.push((*next, uk[c]));
        }
    }
    out
}

// ---------------------------------------------------------------------------
// replay.html

fn r5(v: f64) -> Value {
    // Five decimals: 10 µm, 10 µs, 1e-5 rad; non-finite numbers become null.
    json!((v * 1e5).round() / 1e5)
}

fn replay_data(d: &Data<'_>) -> Value {
    let model = &d.scenario.model;
    let (source, t, quads, balls): (&str, &[f64], Vec<Value>, Vec<Value>) = match (d.sim, &d.plan) {
        (Some(s), _) => (
            "simulation",
            &s.t,
            s.quads
                .iter()
                .map(|b| {
                    b.iter()
                        .map(|x| json!([r5(x[0]), r5(x[1]), r5(x[2])]))
                        .collect()
                })
                .collect(),
            s.balls
                .iter()
                .map(|b| b.iter().map(|x| json!([r5(x[0]), r5(x[1])])).collect())
                .collect(),
        ),
        (_, Some(p)) => (
            "plan",
            p.t,
            p.quads
                .iter()
                .map(|b| {
                    b.iter()
                        .map(|x| json!([r5(x[0]), r5(x[1]), r5(x[2])]))
                        .collect()
                })
                .collect(),
            p.balls
                .iter()
                .map(|b| b.iter().map(|x| json!([r5(x[0]), r5(x[1])])).collect())
                .collect(),
        ),
        // Data::new refuses documents with neither.
        _ => ("none", &[], Vec::new(), Vec::new()),
    };
    let events: Vec<Value> = match (source, d.sim) {
        ("simulation", Some(s)) => s
            .events
            .iter()
            .filter_map(|e| {
                let ball = e.bodies.iter().find(|b| matches!(b, Body::Ball(_))).copied()?;
                let (x, y) = body_position(e, ball)?;
                Some(json!({"t": r5(e.t), "kind": e.kind.as_str(), "x": r5(x), "y": r5(y)}))
            })
            .collect(),
        _ => d
            .plan
            .iter()
            .flat_map(|p| p.impacts.iter())
            .map(|m| json!({"t": r5(m.t), "kind": "quad-ball", "x": r5(m.ball_post[0]), "y": r5(m.ball_post[1])}))
            .collect(),
    };
    // Bounds: every drawn thing, the quads with their half-widths.
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = vec![d.ground()];
    let pos = |v: &Value, k: usize| v.get(k).and_then(Value::as_f64);
    for (i, b) in quads.iter().enumerate() {
        let hw = model.quads[i].half_width;
        for x in b.as_array().into_iter().flatten() {
            xs.extend(pos(x, 0).map(|v| [v - hw, v + hw]).into_iter().flatten());
            ys.extend(pos(x, 1).map(|v| [v - hw, v + hw]).into_iter().flatten());
        }
    }
    for (j, b) in balls.iter().enumerate() {
        let r = model.balls[j].radius;
        for x in b.as_array().into_iter().flatten() {
            xs.extend(pos(x, 0).map(|v| [v - r, v + r]).into_iter().flatten());
            ys.extend(pos(x, 1).map(|v| [v - r, v + r]).into_iter().flatten());
        }
    }
    let planned: Vec<Vec<(f64, f64)>> = (0..d.n_balls).map(|j| d.planned_ball_path(j)).collect();
    for p in planned.iter().flatten() {
        xs.push(p.0);
        ys.push(p.1);
    }
    for g in &d.scenario.ball_goals {
        xs.extend([g.position.x - g.tolerance, g.position.x + g.tolerance]);
        ys.extend([g.position.y - g.tolerance, g.position.y + g.tolerance]);
    }
    let (x_lo, x_hi) = padded(
        extent(xs.iter().copied()).0,
        extent(xs.iter().copied()).1,
        0.04,
        0.1,
    );
    let (y_lo, y_hi) = padded(
        extent(ys.iter().copied()).0,
        extent(ys.iter().copied()).1,
        0.06,
        0.1,
    );
    json!({
        "format": "volley-replay/1",
        "scenario": d.name,
        "source": source,
        "achieved": d.achieved,
        "failure": d.failure,
        "ground": d.ground(),
        "bounds": {"x": [x_lo, x_hi], "y": [y_lo, y_hi]},
        "quads": model.quads.iter().map(|q| json!({"half_width": q.half_width, "half_height": q.half_height})).collect::<Vec<_>>(),
        "balls": model.balls.iter().enumerate().map(|(j, b)| {
            let RGBColor(r, g, bl) = ball_color(j);
            json!({"radius": b.radius, "color": format!("#{r:02x}{g:02x}{bl:02x}")})
        }).collect::<Vec<_>>(),
        "goals": d.scenario.ball_goals.iter().map(|g| json!({"x": g.position.x, "y": g.position.y, "tolerance": g.tolerance})).collect::<Vec<_>>(),
        "planned_paths": planned.iter().map(|p| p.iter().map(|(x, y)| json!([r5(*x), r5(*y)])).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "frames": {"t": t.iter().map(|v| r5(*v)).collect::<Vec<_>>(), "quads": quads, "balls": balls},
        "events": events,
    })
}

fn replay_html(d: &Data<'_>) -> Result<String, PlotError> {
    let data = serde_json::to_string(&replay_data(d))?
        .replace('<', "\\u003c")
        .replace('>', "\\u003e")
        .replace('&', "\\u0026");
    let title = html_escape(&format!("{} — replay", d.name));
    Ok(REPLAY_TEMPLATE
        .replace("{{TITLE}}", &title)
        .replace("{{DATA}}", &data))
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

const REPLAY_TEMPLATE: &str = r##"<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{{TITLE}}</title>
<style>
  body { font: 14px sans-serif; margin: 12px; color: #222; background: #fafafa; }
  h1 { font-size: 18px; margin: 0 0 6px 0; }
  #info { margin-bottom: 6px; color: #444; }
  #controls { display: flex; align-items: center; gap: 10px; margin: 8px 0; }
  #slider { flex: 1; }
  #time { font-family: monospace; min-width: 14em; }
  canvas { background: #fff; border: 1px solid #ccc; display: block; }
  button { min-width: 5em; }
</style>
</head>
<body>
<h1>{{TITLE}}</h1>
<div id="info"></div>
<canvas id="view" width="1100" height="500"></canvas>
<div id="controls">
  <button id="play">Play</button>
  <label>speed <select id="speed"><option value="0.25">0.25×</option><option value="1" selected>1×</option></select></label>
  <input id="slider" type="range" min="0" max="1" step="0.001" value="0">
  <span id="time"></span>
</div>
<script type="application/json" id="replay-data">{{DATA}}</script>
<script>
"use strict";
const D = JSON.parse(document.getElementById("replay-data").textContent);
const F = D.frames, T = F.t;
const t0 = T.length ? T[0] : 0, t1 = T.length ? T[T.length - 1] : 0;
const canvas = document.getElementById("view"), ctx = canvas.getContext("2d");
const slider = document.getElementById("slider"), timeEl = document.getElementById("time");
const playBtn = document.getElementById("play"), speedSel = document.getElementById("speed");
slider.min = t0; slider.max = t1;
document.getElementById("info").textContent =
  (D.source === "simulation" ? "Simulated run" : "Plan knots (no simulation), linear between knots") +
  " · " + D.quads.length + " quads, " + D.balls.length + " balls · " +
  (D.achieved === true ? "achieved" : D.achieved === false ? "not achieved" : "not judged") +
  (D.failure ? " · " + D.failure : "");

// Equal scaling: the canvas's aspect follows the world bounds.
const PAD = 30;
const bx = D.bounds.x, by = D.bounds.y;
const W = Math.min(1100, Math.max(600, window.innerWidth - 40));
const scale = (W - 2 * PAD) / (bx[1] - bx[0]);
canvas.width = W;
canvas.height = Math.round((by[1] - by[0]) * scale + 2 * PAD);
const X = x => PAD + (x - bx[0]) * scale;
const Y = y => canvas.height - PAD - (y - by[0]) * scale;

// Index of the last sample at or before t (samples may repeat a time).
function index(t) {
  let lo = 0, hi = T.length - 1;
  if (t <= T[0]) return 0;
  while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (T[mid] <= t) lo = mid; else hi = mid - 1; }
  return lo;
}
function at(series, t) {
  const i = index(t), j = Math.min(i + 1, T.length - 1);
  const a = series[i], b = series[j], h = T[j] - T[i];
  const s = h > 0 ? Math.min(1, Math.max(0, (t - T[i]) / h)) : 0;
  return a.map((v, k) => v + s * (b[k] - v));
}

function drawWorld(t) {
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  // Grid, 0.5 m.
  ctx.strokeStyle = "#eee"; ctx.lineWidth = 1; ctx.fillStyle = "#999"; ctx.font = "11px sans-serif";
  for (let x = Math.ceil(bx[0] * 2) / 2; x <= bx[1]; x += 0.5) {
    ctx.beginPath(); ctx.moveTo(X(x), Y(by[0])); ctx.lineTo(X(x), Y(by[1])); ctx.stroke();
    ctx.fillText(x.toFixed(1), X(x) + 2, canvas.height - 4);
  }
  for (let y = Math.ceil(by[0] * 2) / 2; y <= by[1]; y += 0.5) {
    ctx.beginPath(); ctx.moveTo(X(bx[0]), Y(y)); ctx.lineTo(X(bx[1]), Y(y)); ctx.stroke();
    ctx.fillText(y.toFixed(1), 2, Y(y) - 2);
  }
  // Ground.
  ctx.fillStyle = "rgba(110,80,50,0.15)";
  ctx.fillRect(0, Y(D.ground), canvas.width, canvas.height - Y(D.ground));
  ctx.strokeStyle = "#6e5032"; ctx.lineWidth = 2;
  ctx.beginPath(); ctx.moveTo(0, Y(D.ground)); ctx.lineTo(canvas.width, Y(D.ground)); ctx.stroke();
  // Goal boxes.
  D.goals.forEach((g, j) => {
    ctx.fillStyle = "rgba(40,150,60,0.12)"; ctx.strokeStyle = "#28963c"; ctx.lineWidth = 1;
    const x = X(g.x - g.tolerance), y = Y(g.y + g.tolerance), s = 2 * g.tolerance * scale;
    ctx.fillRect(x, y, s, s); ctx.strokeRect(x, y, s, s);
    ctx.fillStyle = "#28963c"; ctx.fillText("goal " + j, x, y - 3);
  });
  // Planned ball paths, faint.
  D.planned_paths.forEach((p, j) => {
    if (!p.length) return;
    ctx.strokeStyle = D.balls[j].color; ctx.globalAlpha = 0.3; ctx.lineWidth = 1.5; ctx.setLineDash([6, 4]);
    ctx.beginPath(); p.forEach(([x, y], k) => k ? ctx.lineTo(X(x), Y(y)) : ctx.moveTo(X(x), Y(y))); ctx.stroke();
    ctx.setLineDash([]); ctx.globalAlpha = 1;
  });
  if (!T.length) return;
  const n = index(t);
  // Trails of the balls so far.
  F.balls.forEach((b, j) => {
    ctx.strokeStyle = D.balls[j].color; ctx.globalAlpha = 0.7; ctx.lineWidth = 1.5;
    ctx.beginPath();
    for (let k = 0; k <= n; k++) { const [x, y] = b[k]; k ? ctx.lineTo(X(x), Y(y)) : ctx.moveTo(X(x), Y(y)); }
    const [x, y] = at(b, t); ctx.lineTo(X(x), Y(y)); ctx.stroke(); ctx.globalAlpha = 1;
  });
  // Impacts so far.
  D.events.forEach(e => {
    if (e.t > t) return;
    const recent = t - e.t < 0.08;
    ctx.strokeStyle = e.kind === "quad-ball" ? "#000" : "#c00"; ctx.lineWidth = recent ? 2 : 1;
    ctx.beginPath(); ctx.arc(X(e.x), Y(e.y), recent ? 9 : 3, 0, 2 * Math.PI); ctx.stroke();
  });
  // Quads: rotated rectangles; the top face (thrust side) darker.
  F.quads.forEach((q, i) => {
    const [x, y, th] = at(q, t), hw = D.quads[i].half_width, hh = D.quads[i].half_height;
    ctx.save(); ctx.translate(X(x), Y(y)); ctx.rotate(-th);
    ctx.fillStyle = "#8a9bb0"; ctx.strokeStyle = "#2d3e50"; ctx.lineWidth = 1;
    ctx.fillRect(-hw * scale, -hh * scale, 2 * hw * scale, 2 * hh * scale);
    ctx.strokeRect(-hw * scale, -hh * scale, 2 * hw * scale, 2 * hh * scale);
    ctx.strokeStyle = "#111"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(-hw * scale, -hh * scale); ctx.lineTo(hw * scale, -hh * scale); ctx.stroke();
    ctx.restore();
    ctx.fillStyle = "#2d3e50"; ctx.fillText("quad " + i, X(x) - 18, Y(y) + hh * scale + 14);
  });
  // Balls: discs.
  F.balls.forEach((b, j) => {
    const [x, y] = at(b, t);
    ctx.fillStyle = D.balls[j].color; ctx.strokeStyle = "#000"; ctx.lineWidth = 1;
    ctx.beginPath(); ctx.arc(X(x), Y(y), Math.max(2, D.balls[j].radius * scale), 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
  });
}

let now = t0, playing = false, last = null;
function show() {
  slider.value = now;
  timeEl.textContent = "t = " + now.toFixed(3) + " s / " + t1.toFixed(3) + " s";
  drawWorld(now);
}
function frame(ts) {
  if (!playing) { last = null; return; }
  if (last !== null) now += (ts - last) / 1000 * parseFloat(speedSel.value);
  last = ts;
  if (now >= t1) { now = t1; playing = false; playBtn.textContent = "Play"; }
  show();
  if (playing) requestAnimationFrame(frame);
}
function setPlaying(p) {
  playing = p; playBtn.textContent = p ? "Pause" : "Play";
  if (p) { if (now >= t1) now = t0; last = null; requestAnimationFrame(frame); }
}
playBtn.addEventListener("click", () => setPlaying(!playing));
slider.addEventListener("input", () => { now = parseFloat(slider.value); show(); });
document.addEventListener("keydown", e => { if (e.key === " ") { e.preventDefault(); setPlaying(!playing); } });
// #t=0.8 opens paused at that time; otherwise the run plays from the start.
const m = /(?:^#|&)t=([0-9.eE+-]+)/.exec(location.hash);
if (m && isFinite(parseFloat(m[1]))) { now = Math.min(t1, Math.max(t0, parseFloat(m[1]))); show(); }
else { show(); setPlaying(true); }
</script>
</body>
</html>
"##;
