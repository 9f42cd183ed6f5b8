//! `strobe.svg`: a stroboscopic figure, as robotics papers print them. The
//! quads and balls at every impact (labelled with its time) and at regular
//! intervals, to scale, fading from faint (early) to full (late), over the
//! balls' paths. From the simulated run, or the plan without one.

use sim::geometry::quad_corners;
use sim::QuadState;

use super::data::Data;
use super::legend::{Glyph, Legend};
use super::style::{Rgb, Stroke, INK};
use super::{title, world};

/// One instant of the figure.
struct Pose {
    t: f64,
    impact: bool,
    quads: Vec<QuadState>,
    balls: Vec<(f64, f64)>,
}

/// The interval between regular poses: the round step (1, 2, 2.5 or 5
/// times a power of ten) nearest to a sixth of the run.
fn interval(t_end: f64) -> f64 {
    let raw = t_end / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    if !(raw.is_finite() && raw > 0.0 && mag.is_finite() && mag > 0.0) {
        return t_end.max(1e-3);
    }
    [1.0, 2.0, 2.5, 5.0, 10.0]
        .into_iter()
        .map(|s| s * mag)
        .min_by(|a, b| (a / raw).ln().abs().total_cmp(&(b / raw).ln().abs()))
        .unwrap_or(raw)
}

/// The instants: every impact, and every multiple of the interval not
/// within 30 % of an interval of an impact.
fn instants(d: &Data<'_>) -> (Vec<(f64, bool)>, f64) {
    let t_end = d.t_end();
    let step = interval(t_end);
    let impacts: Vec<f64> = match d.log {
        Some(_) => d.simulated_impacts().iter().map(|m| m.2).collect(),
        None => d.followed_impacts().iter().map(|m| m.2).collect(),
    };
    let mut out: Vec<(f64, bool)> = impacts.iter().map(|&t| (t, true)).collect();
    let n = ((t_end / step).floor() as usize).min(200);
    for k in 0..=n {
        let t = k as f64 * step;
        if impacts.iter().all(|&ti| (ti - t).abs() > 0.3 * step) {
            out.push((t, false));
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out.dedup_by(|a, b| (a.0 - b.0).abs() < 1e-9);
    (out, step)
}

fn pose(d: &Data<'_>, t: f64, impact: bool) -> Pose {
    let quads = (0..d.n_quads)
        .map(|i| match d.log {
            Some(_) => d.quad_at(i, t).unwrap_or_else(QuadState::zeros),
            None => d
                .segment_at(t)
                .map_or_else(QuadState::zeros, |s| d.quad_reference(s, i, t)),
        })
        .collect();
    let balls = (0..d.n_balls)
        .map(|j| {
            let x = match d.log {
                Some(_) => d.ball_at(j, t),
                None => d
                    .segment_at(t)
                    .map(|s| d.ball_reference(s.trajectory, s.t0, j, t)),
            };
            x.map_or((f64::NAN, f64::NAN), |x| (x[0], x[1]))
        })
        .collect();
    Pose {
        t,
        impact,
        quads,
        balls,
    }
}

pub(super) fn draw(d: &Data<'_>) -> String {
    let model = &d.task.model;
    let p = &d.palette;
    let (times, step) = instants(d);
    let poses: Vec<Pose> = times.iter().map(|&(t, imp)| pose(d, t, imp)).collect();
    let t_end = d.t_end().max(1e-9);
    let paths: Vec<Vec<(f64, f64)>> = (0..d.n_balls)
        .map(|j| match (d.log, d.plan) {
            (Some(_), _) => d.simulated_ball_path(j),
            (None, Some(tr)) => d.planned_ball_path(tr, 0.0, j, 0.0, f64::INFINITY),
            (None, None) => Vec::new(),
        })
        .collect();

    let mut legend = Legend::new();
    world::agent_entries(d, &mut legend);
    let source = if d.log.is_some() {
        "simulated"
    } else {
        "planned"
    };
    legend.add(
        vec![Glyph::Quad(INK), Glyph::Ball(INK)],
        "pose at an impact (its time labelled)",
    );
    legend.add(
        vec![
            Glyph::Quad(Rgb(200, 200, 200)),
            Glyph::Ball(Rgb(200, 200, 200)),
        ],
        format!(
            "pose every {} s, faint early, full late",
            super::axes::tick_label(step, step)
        ),
    );
    legend.add(
        vec![Glyph::Line(Stroke::solid(INK, 1.0).with_opacity(0.4))],
        format!("ball path ({source})"),
    );
    legend.add(vec![Glyph::Goal(INK)], "goal box");

    let mut extent: Vec<(f64, f64)> = paths.iter().flatten().copied().collect();
    for ps in &poses {
        for (i, q) in ps.quads.iter().enumerate() {
            extent.extend(quad_corners(&model.quads[i], q).iter().map(|v| (v.x, v.y)));
        }
    }
    let what = if d.log.is_some() {
        "stroboscopic view of the simulated run, to scale"
    } else {
        "stroboscopic view of the plan, to scale"
    };
    let mut v = world::begin(d, &title(d, what), &legend, &extent);
    let f = v.frame;
    let per_m = f.x.per_unit();
    for (j, path) in paths.iter().enumerate() {
        v.svg.polyline(
            &f.map(path.iter().copied()),
            &Stroke::solid(p.ball(j), 1.0).with_opacity(0.4),
            &format!("path ball-{j}"),
        );
    }
    v.svg.open(&format!(
        r#"class="poses" data-step="{step:e}" data-count="{}""#,
        poses.len()
    ));
    for ps in &poses {
        let alpha = 0.2 + 0.8 * (ps.t / t_end).clamp(0.0, 1.0);
        let (width, kind) = if ps.impact {
            (1.6, "impact")
        } else {
            (0.8, "interval")
        };
        v.svg
            .open(&format!(r#"class="pose {kind}" data-t="{:e}""#, ps.t));
        for (i, q) in ps.quads.iter().enumerate() {
            let c = p.quad(i);
            let corners = quad_corners(&model.quads[i], q);
            let pts: Vec<(f64, f64)> = corners.iter().map(|v| f.px((v.x, v.y))).collect();
            v.svg.polygon(
                &pts,
                Some((c, 0.35 * alpha)),
                Some(&Stroke::solid(c, width).with_opacity(alpha)),
                &format!("quad quad-{i}"),
            );
            // The top face (the thrust side) heavier.
            v.svg.line(
                pts[2],
                pts[3],
                &Stroke::solid(c, width + 1.2).with_opacity(alpha),
                "top-face",
            );
        }
        for (j, b) in ps.balls.iter().enumerate() {
            let r = (model.balls[j].radius * per_m).max(1.5);
            let c = p.ball(j);
            v.svg.circle(
                f.px(*b),
                r,
                Some((c, 0.55 * alpha)),
                Some(&Stroke::solid(c, width).with_opacity(alpha)),
                &format!("ball ball-{j}"),
            );
        }
        v.svg.close();
    }
    v.svg.close();
    // Impact times, next to the ball hit, where they overlap nothing.
    for ps in poses.iter().filter(|ps| ps.impact) {
        for (j, b) in ps.balls.iter().enumerate() {
            let (x, y) = f.px(*b);
            let r = (model.balls[j].radius * per_m).max(1.5) + 1.0;
            v.placer.take((x - r, y - r, x + r, y + r));
        }
    }
    let hits: Vec<(usize, usize, f64)> = match d.log {
        Some(_) => d.simulated_impacts(),
        None => d.followed_impacts(),
    };
    for (_, j, t) in hits {
        let Some(ps) = poses.iter().find(|ps| ps.impact && (ps.t - t).abs() < 1e-9) else {
            continue;
        };
        let at = f.px(ps.balls[j]);
        let r = (model.balls[j].radius * per_m).max(1.5);
        let label = format!("{t:.2} s");
        if let Some(pos) = v.placer.place(at, &label, 11.0, r + 2.0) {
            v.svg.label(pos, &label, 11.0, p.ball(j));
        }
    }
    v.finish(d)
}
