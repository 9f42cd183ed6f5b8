//! `tracking.svg`: simulated minus planned, per quad x, y, θ and per ball
//! x, y, in mm and mrad. The reference is the one actually followed:
//! each plan from when it took effect, so the error restarts from zero at
//! each re-plan; beside it, faint, simulated minus the first plan.

use sim::hybrid::SimLog;

use super::data::{Data, Segment};
use super::legend::{Glyph, Legend};
use super::series::{grid, mark_entries, marks, message, Line, Panel};
use super::style::{LineKind, Rgb, Stroke, INK};
use super::title;

/// The stroke of the error against the reference followed.
fn error_stroke(c: Rgb) -> Stroke {
    Stroke::solid(c, 1.6)
}

/// What one panel shows: a body's component of simulated minus planned.
struct ErrorPanel<'e> {
    /// `quad-0`, `ball-1`: the lines' class.
    body: String,
    title: String,
    unit: &'static str,
    color: Rgb,
    /// The error at sample `n` against segment `s`, in mm or mrad.
    err: &'e dyn Fn(&Segment<'_>, usize) -> f64,
}

fn panel(
    d: &Data<'_>,
    l: &SimLog,
    p: &ErrorPanel<'_>,
    marks: Vec<(f64, super::svg::Marker, Rgb)>,
) -> Panel {
    let last = d.segments.len().saturating_sub(1);
    let mut lines: Vec<Line> = Vec::new();
    if d.replanned() && d.plan.is_some() {
        lines.push(Line {
            pts: (0..l.t.len())
                .map(|n| (l.t[n], (p.err)(&d.segments[0], n)))
                .collect(),
            stroke: LineKind::FirstPlan.stroke(p.color).with_opacity(0.6),
            class: format!("error-first {}", p.body),
        });
    }
    for (k, s) in d.segments.iter().enumerate() {
        let pts =
            l.t.iter()
                .enumerate()
                .filter(|(_, &t)| t >= s.on - 1e-12 && (t < s.off - 1e-12 || k == last))
                .map(|(n, &t)| (t, (p.err)(s, n)))
                .collect();
        lines.push(Line {
            pts,
            stroke: error_stroke(p.color),
            class: format!("error {} segment-{k}", p.body),
        });
    }
    Panel {
        title: p.title.clone(),
        y_title: p.unit.to_owned(),
        lines,
        refs: vec![(0.0, String::new(), true)],
        marks,
        min_span: 2.0,
    }
}

pub(super) fn draw(d: &Data<'_>) -> String {
    let Some(l) = d.log else {
        return message(
            d,
            "tracking error",
            "No closed-loop run: there is nothing to compare the plan with.",
        );
    };
    if d.segments.is_empty() {
        return message(
            d,
            "tracking error",
            "No plan: there is nothing to compare the run with.",
        );
    }
    let mut rows: Vec<Vec<Panel>> = Vec::new();
    for i in 0..d.n_quads {
        let color = d.palette.quad(i);
        let names = [("x", "Δx [mm]"), ("y", "Δy [mm]"), ("θ", "Δθ [mrad]")];
        let row = names.iter().enumerate().map(|(c, (name, unit))| {
            let err = |s: &Segment<'_>, n: usize| {
                1e3 * (l.quads[i][n][c] - d.quad_reference(s, i, l.t[n])[c])
            };
            let p = ErrorPanel {
                body: format!("quad-{i}"),
                title: format!("quad {i}: {name} simulated − planned"),
                unit,
                color,
                err: &err,
            };
            panel(d, l, &p, marks(d, Some(i), None, color))
        });
        rows.push(row.collect());
    }
    for j in 0..d.n_balls {
        let color = d.palette.ball(j);
        let row =
            [("x", "Δx [mm]"), ("y", "Δy [mm]")]
                .iter()
                .enumerate()
                .map(|(c, (name, unit))| {
                    let err = |s: &Segment<'_>, n: usize| {
                        1e3 * (l.balls[j][n][c]
                            - d.ball_reference(s.trajectory, s.t0, j, l.t[n])[c])
                    };
                    let p = ErrorPanel {
                        body: format!("ball-{j}"),
                        title: format!("ball {j}: {name} simulated − planned"),
                        unit,
                        color,
                        err: &err,
                    };
                    panel(d, l, &p, marks(d, None, Some(j), color))
                });
        rows.push(row.collect());
    }
    let mut legend = Legend::new();
    for i in 0..d.n_quads {
        legend.add(vec![Glyph::Quad(d.palette.quad(i))], format!("quad {i}"));
    }
    for j in 0..d.n_balls {
        legend.add(vec![Glyph::Ball(d.palette.ball(j))], format!("ball {j}"));
    }
    if d.replanned() && d.plan.is_some() {
        legend.add(
            vec![Glyph::Line(error_stroke(INK))],
            "simulated − reference followed (restarts at each re-plan)",
        );
        legend.add(
            vec![Glyph::Line(
                LineKind::FirstPlan.stroke(INK).with_opacity(0.6),
            )],
            "simulated − first plan",
        );
    } else {
        legend.add(vec![Glyph::Line(error_stroke(INK))], "simulated − plan");
    }
    mark_entries(d, &mut legend);
    grid(
        d,
        &title(d, "tracking error, simulated minus planned"),
        &legend,
        &rows,
    )
}
