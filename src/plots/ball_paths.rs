//! `ball_paths.svg`: the balls' planned and simulated paths in the x–y
//! plane, to scale (the seed paper's Fig. 5).

use sim::geometry::quad_corners;

use super::data::{event_position, Data};
use super::legend::{Glyph, Legend};
use super::style::{LineKind, INK};
use super::svg::Marker;
use super::title;
use super::world::{self, quad_outline};
use sim::hybrid::{Body, EventKind};

pub(super) fn draw(d: &Data<'_>) -> String {
    let model = &d.task.model;
    let p = &d.palette;
    let planned: Vec<Vec<(f64, f64)>> = (0..d.n_balls)
        .map(|j| match d.plan {
            Some(tr) => d.planned_ball_path(tr, 0.0, j, 0.0, f64::INFINITY),
            None => Vec::new(),
        })
        .collect();
    let simulated: Vec<Vec<(f64, f64)>> =
        (0..d.n_balls).map(|j| d.simulated_ball_path(j)).collect();
    let quads_at_impacts: Vec<(usize, Vec<(f64, f64)>)> = d
        .plan
        .iter()
        .flat_map(|tr| &tr.impacts)
        .map(|m| {
            let c = quad_corners(&model.quads[m.quad], &m.quad_pre);
            (m.quad, c.iter().map(|v| (v.x, v.y)).collect())
        })
        .collect();
    let sim_impacts: Vec<(usize, (f64, f64))> = d
        .log
        .iter()
        .flat_map(|l| &l.events)
        .filter(|e| e.kind == EventKind::QuadBall)
        .filter_map(|e| match e.bodies[..] {
            [_, Body::Ball(j)] => event_position(e, Body::Ball(j)).map(|q| (j, q)),
            _ => None,
        })
        .collect();

    let mut legend = Legend::new();
    world::agent_entries(d, &mut legend);
    if d.log.is_some() {
        legend.add(
            vec![Glyph::Line(LineKind::Simulated.stroke(INK))],
            "simulated",
        );
    }
    if d.plan.is_some() {
        let what = if d.replanned() {
            "first plan"
        } else {
            "planned"
        };
        legend.add(vec![Glyph::Line(LineKind::FirstPlan.stroke(INK))], what);
        legend.add(vec![Glyph::Marker(Marker::Ring, INK)], "planned impact");
        legend.add(vec![Glyph::QuadOutline(INK)], "quad at a planned impact");
    }
    if d.log.is_some() {
        legend.add(vec![Glyph::Marker(Marker::Dot, INK)], "simulated impact");
    }
    legend.add(vec![Glyph::Marker(Marker::Cross, INK)], "ball start");
    legend.add(vec![Glyph::Goal(INK)], "goal box (± tolerance)");
    legend.add(vec![Glyph::Ground], "ground");

    let all: Vec<(f64, f64)> = planned
        .iter()
        .chain(&simulated)
        .flatten()
        .copied()
        .chain(quads_at_impacts.iter().flat_map(|(_, c)| c.iter().copied()))
        .collect();
    let mut v = world::begin(
        d,
        &title(d, "ball paths in the x–y plane, to scale"),
        &legend,
        &all,
    );
    let f = v.frame;
    for (i, corners) in &quads_at_impacts {
        let c = p.quad(*i);
        v.svg.polygon(
            &f.map(corners.iter().copied()),
            Some((c, 0.10)),
            Some(&quad_outline(c).with_opacity(0.8)),
            &format!("quad-at-impact quad-{i}"),
        );
    }
    for (j, path) in simulated.iter().enumerate() {
        let s = LineKind::Simulated.stroke(p.ball(j));
        v.svg.polyline(
            &f.map(path.iter().copied()),
            &s,
            &format!("simulated ball-{j}"),
        );
    }
    for (j, path) in planned.iter().enumerate() {
        let s = LineKind::FirstPlan.stroke(p.ball(j));
        v.svg
            .polyline(&f.map(path.iter().copied()), &s, &format!("plan ball-{j}"));
    }
    for m in d.plan.iter().flat_map(|tr| &tr.impacts) {
        let at = f.px((m.ball_post[0], m.ball_post[1]));
        v.svg.marker(
            Marker::Ring,
            at,
            p.ball(m.ball),
            &format!("planned-impact ball-{}", m.ball),
        );
    }
    for (j, q) in &sim_impacts {
        v.svg.marker(
            Marker::Dot,
            f.px(*q),
            p.ball(*j),
            &format!("simulated-impact ball-{j}"),
        );
    }
    // Starts, and their labels where they overlap nothing.
    let starts: Vec<(usize, (f64, f64))> = (0..d.n_balls)
        .filter_map(|j| {
            planned[j]
                .first()
                .or(simulated[j].first())
                .map(|q| (j, f.px(*q)))
        })
        .collect();
    for (j, at) in &starts {
        v.svg
            .marker(Marker::Cross, *at, p.ball(*j), &format!("start ball-{j}"));
        v.placer
            .take((at.0 - 5.0, at.1 - 5.0, at.0 + 5.0, at.1 + 5.0));
    }
    for (j, at) in &starts {
        let label = format!("ball {j}");
        if let Some(pos) = v.placer.place(*at, &label, 13.0, 6.0) {
            v.svg.label(pos, &label, 13.0, p.ball(*j));
        }
    }
    v.finish(d)
}
