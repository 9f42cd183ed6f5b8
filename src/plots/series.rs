//! The time-series figures `quad_states.svg` and `inputs.svg`, and the grid
//! of panels sharing one time axis that `tracking.svg` uses too.
//!
//! On the time axis the three kinds of instant have three shapes at three
//! places, so that instants 10 ms apart stay apart: a simulated impact is a
//! thin line across the panel, a planned impact an open triangle on the top
//! edge, a re-plan a diamond on the bottom edge (open when it did not solve
//! and the previous plan was kept).

use super::axes::{extent, padded, Frame, Scale};
use super::data::Data;
use super::legend::{Glyph, Legend};
use super::style::{Dash, LineKind, Rgb, Stroke, INK, REPLAN};
use super::svg::{tick_stroke, Anchor, Marker, Svg};
use super::title;

/// A line of a panel.
pub(super) struct Line {
    pub pts: Vec<(f64, f64)>,
    pub stroke: Stroke,
    pub class: String,
}

/// One panel.
pub(super) struct Panel {
    pub title: String,
    pub y_title: String,
    pub lines: Vec<Line>,
    /// Horizontal reference lines (value, label, whether the y axis must
    /// reach it); the others are drawn when inside the data's range.
    pub refs: Vec<(f64, String, bool)>,
    /// (time, marker, colour).
    pub marks: Vec<(f64, Marker, Rgb)>,
    /// The smallest span of the y axis.
    pub min_span: f64,
}

const PANEL_W: f64 = 400.0;
const PANEL_H: f64 = 236.0;
const MARGIN: f64 = 16.0;
const TITLE_H: f64 = 34.0;

/// The instants of quad i's (or, with `ball`, ball j's) impacts and of the
/// re-plans, as panel marks.
pub(super) fn marks(
    d: &Data<'_>,
    quad: Option<usize>,
    ball: Option<usize>,
    color: Rgb,
) -> Vec<(f64, Marker, Rgb)> {
    let mine = |q: usize, b: usize| quad.is_none_or(|i| i == q) && ball.is_none_or(|j| j == b);
    let mut out: Vec<(f64, Marker, Rgb)> = d
        .simulated_impacts()
        .into_iter()
        .filter(|m| mine(m.0, m.1))
        .map(|m| (m.2, Marker::Tick, color))
        .collect();
    out.extend(
        d.followed_impacts()
            .into_iter()
            .filter(|m| mine(m.0, m.1))
            .map(|m| (m.2, Marker::Down, color)),
    );
    out.extend(d.replans.iter().map(|r| {
        (
            r.t,
            Marker::Diamond {
                filled: r.trajectory.is_some(),
            },
            REPLAN,
        )
    }));
    out
}

/// Legend entries of the marks shown.
pub(super) fn mark_entries(d: &Data<'_>, legend: &mut Legend) {
    if d.log.is_some() {
        legend.add(vec![Glyph::Marker(Marker::Tick, INK)], "simulated impact");
    }
    if d.plan.is_some() || d.replanned() {
        legend.add(vec![Glyph::Marker(Marker::Down, INK)], "planned impact");
    }
    if d.replans.iter().any(|r| r.trajectory.is_some()) {
        legend.add(
            vec![Glyph::Marker(Marker::Diamond { filled: true }, REPLAN)],
            "re-plan",
        );
    }
    if d.replans.iter().any(|r| r.trajectory.is_none()) {
        legend.add(
            vec![Glyph::Marker(Marker::Diamond { filled: false }, REPLAN)],
            "re-plan not solved (previous plan kept)",
        );
    }
}

/// Times at which to evaluate a plan between `from` and `to`: its knots and
/// six points in each knot interval (the reference is a cubic there).
fn plan_times(tr: &trajopt::Trajectory, t0: f64, from: f64, to: f64) -> Vec<f64> {
    let mut out = vec![from];
    for w in tr.t.windows(2) {
        let (a, b) = (t0 + w[0], t0 + w[1]);
        for k in 0..6 {
            let t = a + (b - a) * k as f64 / 6.0;
            if t > from && t < to {
                out.push(t);
            }
        }
    }
    out.push(to);
    out
}

/// The sample times of the run within `[from, to]`, with both ends.
fn sample_times(d: &Data<'_>, from: f64, to: f64) -> Vec<f64> {
    let mut out = vec![from];
    if let Some(l) = d.log {
        out.extend(l.t.iter().copied().filter(|&t| t > from && t < to));
    }
    out.push(to);
    out
}

/// Lines of the first plan and of the reference followed, component `c`
/// of quad i's state (`input`: of its input).
fn plan_lines(d: &Data<'_>, i: usize, c: usize, input: bool, color: Rgb) -> Vec<Line> {
    let mut out = Vec::new();
    if let (Some(first), Some(tr)) = (d.segments.first(), d.plan) {
        let end = tr.t.last().copied().unwrap_or(0.0);
        let pts = if input {
            tr.t.iter()
                .zip(&tr.inputs[i])
                .map(|(t, u)| (*t, u[c]))
                .collect()
        } else {
            plan_times(tr, 0.0, 0.0, end)
                .into_iter()
                .map(|t| {
                    let b = first.refs[i]
                        .planned_branch(t)
                        .min(first.refs[i].branches.len() - 1);
                    (t, first.refs[i].branches[b].eval(t).0[c])
                })
                .collect()
        };
        out.push(Line {
            pts,
            stroke: LineKind::FirstPlan.stroke(color),
            class: format!("plan quad-{i}"),
        });
    }
    if d.replanned() {
        for (k, s) in d.segments.iter().enumerate() {
            let pts = sample_times(d, s.on, s.off)
                .into_iter()
                .map(|t| {
                    let v = if input {
                        d.input_reference(s, i, t)[c]
                    } else {
                        d.quad_reference(s, i, t)[c]
                    };
                    (t, v)
                })
                .collect();
            out.push(Line {
                pts,
                stroke: LineKind::Followed.stroke(color),
                class: format!("followed quad-{i} segment-{k}"),
            });
        }
    }
    out
}

/// The legend of a figure of quad panels: the quads, the kinds of line
/// (`sim` and the plan's with `plan` after its name), an `extra` entry, the
/// marks.
fn legend(d: &Data<'_>, sim: &str, plan: &str, extra: Option<(Glyph, &str)>) -> Legend {
    let mut legend = Legend::new();
    for i in 0..d.n_quads {
        legend.add(vec![Glyph::Quad(d.palette.quad(i))], format!("quad {i}"));
    }
    if d.log.is_some() {
        legend.add(vec![Glyph::Line(LineKind::Simulated.stroke(INK))], sim);
    }
    if d.plan.is_some() {
        let what = if d.replanned() { "first plan" } else { "plan" };
        legend.add(
            vec![Glyph::Line(LineKind::FirstPlan.stroke(INK))],
            format!("{what}{plan}"),
        );
    }
    if d.replanned() {
        legend.add(
            vec![Glyph::Line(LineKind::Followed.stroke(INK))],
            "reference followed (each re-plan from when it took effect)",
        );
    }
    if let Some((g, label)) = extra {
        legend.add(vec![g], label);
    }
    mark_entries(d, &mut legend);
    legend
}

pub(super) fn quad_states(d: &Data<'_>) -> String {
    let names = [
        ("x", "x [m]", 0.02),
        ("y", "y [m]", 0.02),
        ("θ", "θ [rad]", 0.02),
    ];
    let rows: Vec<Vec<Panel>> = (0..d.n_quads)
        .map(|i| {
            let color = d.palette.quad(i);
            names
                .iter()
                .enumerate()
                .map(|(c, (name, unit, min_span))| {
                    let mut lines = Vec::new();
                    if let Some(l) = d.log {
                        lines.push(Line {
                            pts: l
                                .t
                                .iter()
                                .zip(&l.quads[i])
                                .map(|(t, x)| (*t, x[c]))
                                .collect(),
                            stroke: LineKind::Simulated.stroke(color),
                            class: format!("simulated quad-{i}"),
                        });
                    }
                    lines.extend(plan_lines(d, i, c, false, color));
                    Panel {
                        title: format!("quad {i}: {name}"),
                        y_title: (*unit).to_owned(),
                        lines,
                        refs: Vec::new(),
                        marks: marks(d, Some(i), None, color),
                        min_span: *min_span,
                    }
                })
                .collect()
        })
        .collect();
    let legend = legend(d, "simulated", " (Hermite spline between knots)", None);
    grid(d, &title(d, "quad states x, y, θ"), &legend, &rows)
}

pub(super) fn inputs(d: &Data<'_>) -> String {
    let model = &d.task.model;
    let rows: Vec<Vec<Panel>> = (0..d.n_quads)
        .map(|i| {
            let color = d.palette.quad(i);
            let q = &model.quads[i];
            (0..2)
                .map(|c| {
                    let mut lines = Vec::new();
                    if let Some(l) = d.log {
                        // Held from each sample on: a staircase.
                        let mut pts = Vec::with_capacity(2 * l.t.len());
                        for (k, (t, u)) in l.t.iter().zip(&l.inputs[i]).enumerate() {
                            pts.push((*t, u[c]));
                            if let Some(next) = l.t.get(k + 1) {
                                pts.push((*next, u[c]));
                            }
                        }
                        lines.push(Line {
                            pts,
                            stroke: LineKind::Simulated.stroke(color),
                            class: format!("simulated quad-{i}"),
                        });
                    }
                    lines.extend(plan_lines(d, i, c, true, color));
                    Panel {
                        title: format!("quad {i}: u{}", c + 1),
                        y_title: format!("u{} [N]", c + 1),
                        lines,
                        refs: vec![
                            (q.hover_thrust(&model.world), "hover".into(), true),
                            (q.thrust_max, "thrust_max".into(), false),
                            (0.0, "0".into(), false),
                        ],
                        marks: marks(d, Some(i), None, color),
                        min_span: 0.2,
                    }
                })
                .collect()
        })
        .collect();
    let hover = (
        Glyph::Line(Stroke {
            dash: Dash::Dotted,
            ..Stroke::solid(INK, 1.0)
        }),
        "hover thrust m g / 2 (and the bounds 0, thrust_max when in range)",
    );
    let legend = legend(
        d,
        "simulated (held each control period)",
        " (linear between knots)",
        Some(hover),
    );
    grid(d, &title(d, "rotor thrusts u1, u2"), &legend, &rows)
}

/// A figure that only says why it is empty.
pub(super) fn message(d: &Data<'_>, what: &str, text: &str) -> String {
    let mut svg = Svg::new(720.0, 120.0);
    svg.text((16.0, 24.0), &title(d, what), 17.0, Anchor::Start, INK);
    svg.text((16.0, 70.0), text, 14.0, Anchor::Start, INK);
    svg.finish()
}

/// Draws the rows of panels under a title and a legend.
pub(super) fn grid(d: &Data<'_>, title: &str, legend: &Legend, rows: &[Vec<Panel>]) -> String {
    let cols = rows.iter().map(Vec::len).max().unwrap_or(1).max(1);
    let width = cols as f64 * PANEL_W + 2.0 * MARGIN;
    let legend_h = legend.height(width - 2.0 * MARGIN);
    let top = TITLE_H + legend_h + 8.0;
    let height = top + rows.len().max(1) as f64 * PANEL_H + 8.0;
    let t_end = d.t_end().max(1e-3);
    let mut svg = Svg::new(width, height);
    svg.text((MARGIN, 24.0), title, 17.0, Anchor::Start, INK);
    legend.draw(&mut svg, MARGIN, TITLE_H, width - 2.0 * MARGIN);
    let mut clip = 0;
    for (r, row) in rows.iter().enumerate() {
        for (c, p) in row.iter().enumerate() {
            let (x0, y0) = (MARGIN + c as f64 * PANEL_W, top + r as f64 * PANEL_H);
            let values = p
                .lines
                .iter()
                .flat_map(|l| l.pts.iter().map(|q| q.1))
                .chain(p.refs.iter().filter(|r| r.2).map(|r| r.0));
            let (lo, hi) = padded(extent(values), 0.08, p.min_span);
            let frame = Frame {
                x: Scale {
                    lo: 0.0,
                    hi: t_end,
                    a: x0 + 62.0,
                    b: x0 + PANEL_W - 14.0,
                },
                y: Scale {
                    lo,
                    hi,
                    a: y0 + PANEL_H - 46.0,
                    b: y0 + 26.0,
                },
            };
            svg.text((x0 + 62.0, y0 + 17.0), &p.title, 13.0, Anchor::Start, INK);
            frame.axes(&mut svg, "t [s]", &p.y_title, 7, 5);
            let (l, t, rgt, b) = frame.bounds();
            clip += 1;
            svg.raw(&format!(
                r#"<clipPath id="panel-{clip}"><rect x="{}" y="{}" width="{}" height="{}"/></clipPath>"#,
                super::svg::num(l),
                super::svg::num(t),
                super::svg::num(rgt - l),
                super::svg::num(b - t)
            ));
            svg.open(&format!(
                r#"class="panel" clip-path="url(#panel-{clip})" {}"#,
                frame.data_attrs()
            ));
            for (v, label, _) in &p.refs {
                if *v < lo || *v > hi {
                    continue;
                }
                let y = frame.y.px(*v);
                let s = Stroke {
                    dash: Dash::Dotted,
                    ..Stroke::solid(INK, 1.0)
                }
                .with_opacity(0.7);
                svg.line((l, y), (rgt, y), &s, "reference-line");
                if !label.is_empty() {
                    svg.text((rgt - 4.0, y - 3.0), label, 10.0, Anchor::End, INK);
                }
            }
            for (tm, _, color) in p.marks.iter().filter(|m| m.1 == Marker::Tick) {
                let x = frame.x.px(*tm);
                svg.line((x, t), (x, b), &tick_stroke(*color), "simulated-impact");
            }
            for line in &p.lines {
                svg.polyline(
                    &frame.map(line.pts.iter().copied()),
                    &line.stroke,
                    &line.class,
                );
            }
            for (tm, m, color) in p.marks.iter().filter(|m| m.1 != Marker::Tick) {
                let x = frame.x.px(*tm);
                match m {
                    Marker::Down => svg.marker(*m, (x, t + 4.5), *color, "planned-impact"),
                    _ => svg.marker(*m, (x, b - 5.5), *color, "replan"),
                }
            }
            svg.close();
        }
    }
    svg.finish()
}
