//! `replay.html`: the page `src/plots/replay.html` (included at
//! build time) with the run's data embedded as JSON in
//! `<script type="application/json" id="replay-data">`.
//!
//! The frames are the run's samples (quads `[x, y, θ]`, balls `[x, y]`,
//! to 1 µm) and, per quad, the reference it was tracking at each sample
//! (the page's ghost). Without a run, the plan's reference at the control
//! period. Everything the page draws is computed here; the page only
//! interpolates linearly between frames.

use serde_json::{json, Value};
use sim::hybrid::Body;

use super::axes::{extent, padded};
use super::data::{event_position, Data};
use super::PlotError;

/// The page, with `{{TITLE}}` and `{{DATA}}` to fill in.
const TEMPLATE: &str = include_str!("replay.html");

/// The `format` of the embedded data.
pub(super) const REPLAY_FORMAT: &str = "volley-replay/2";

/// A number to 1e-6 (1 µm, 1 µs, 1 µrad); non-finite ones become `null`.
fn r6(v: f64) -> Value {
    if v.abs() < 1e9 {
        json!((v * 1e6).round() / 1e6)
    } else {
        json!(v)
    }
}

fn pose3(x: &sim::QuadState) -> Value {
    json!([r6(x[0]), r6(x[1]), r6(x[2])])
}

/// The frames: per body, one entry per frame time.
struct Frames {
    t: Vec<f64>,
    quads: Vec<Vec<Value>>,
    balls: Vec<Vec<Value>>,
    /// Per quad, the reference it was tracking (empty without a run).
    ghosts: Vec<Vec<Value>>,
}

fn frames(d: &Data<'_>) -> Frames {
    let times: Vec<f64> = match d.log {
        Some(l) => l.t.clone(),
        None => {
            let end = d.t_end();
            let n = ((end / d.dt).ceil() as usize).min(100_000);
            let mut t: Vec<f64> = (0..=n).map(|k| (k as f64 * d.dt).min(end)).collect();
            t.dedup();
            t
        }
    };
    let quads = (0..d.n_quads)
        .map(|i| match d.log {
            Some(l) => l.quads[i].iter().map(pose3).collect(),
            None => times
                .iter()
                .map(|&t| {
                    d.segment_at(t)
                        .map_or(Value::Null, |s| pose3(&d.quad_reference(s, i, t)))
                })
                .collect(),
        })
        .collect();
    let balls = (0..d.n_balls)
        .map(|j| match d.log {
            Some(l) => l.balls[j]
                .iter()
                .map(|x| json!([r6(x[0]), r6(x[1])]))
                .collect(),
            None => times
                .iter()
                .map(|&t| {
                    d.segment_at(t).map_or(Value::Null, |s| {
                        let x = d.ball_reference(s.trajectory, s.t0, j, t);
                        json!([r6(x[0]), r6(x[1])])
                    })
                })
                .collect(),
        })
        .collect();
    let ghosts = match d.log {
        Some(_) if !d.segments.is_empty() => (0..d.n_quads)
            .map(|i| {
                times
                    .iter()
                    .map(|&t| {
                        d.segment_at(t)
                            .map_or(Value::Null, |s| pose3(&d.quad_reference(s, i, t)))
                    })
                    .collect()
            })
            .collect(),
        _ => Vec::new(),
    };
    Frames {
        t: times,
        quads,
        balls,
        ghosts,
    }
}

fn data(d: &Data<'_>) -> Value {
    let model = &d.task.model;
    let p = &d.palette;
    let Frames {
        t,
        quads,
        balls,
        ghosts,
    } = frames(d);
    let planned: Vec<Vec<(f64, f64)>> = (0..d.n_balls)
        .map(|j| match d.plan {
            Some(tr) => d.planned_ball_path(tr, 0.0, j, 0.0, f64::INFINITY),
            None => Vec::new(),
        })
        .collect();
    let events: Vec<Value> = match d.log {
        Some(l) => l
            .events
            .iter()
            .filter_map(|e| {
                let body = e
                    .bodies
                    .iter()
                    .find(|b| matches!(b, Body::Ball(_)))
                    .or(e.bodies.first())
                    .copied()?;
                let (x, y) = event_position(e, body)?;
                let quad = e.bodies.iter().find_map(|b| match b {
                    Body::Quad(i) => Some(*i),
                    Body::Ball(_) => None,
                });
                Some(json!({"t": r6(e.t), "kind": e.kind.as_str(), "x": r6(x), "y": r6(y), "quad": quad}))
            })
            .collect(),
        None => d
            .segments
            .first()
            .into_iter()
            .flat_map(|s| &s.trajectory.impacts)
            .map(|m| {
                json!({"t": r6(m.t), "kind": "quad-ball", "x": r6(m.ball_post[0]),
                       "y": r6(m.ball_post[1]), "quad": m.quad})
            })
            .collect(),
    };
    let replans: Vec<Value> = d
        .replans
        .iter()
        .map(|r| json!({"t": r6(r.t), "solved": r.trajectory.is_some(), "status": r.status.as_str()}))
        .collect();

    // Bounds: every drawn thing, the quads with their half-widths.
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = vec![model.world.ground];
    let num = |v: &Value, k: usize| v.get(k).and_then(Value::as_f64);
    for (i, series) in quads.iter().chain(&ghosts).enumerate() {
        let hw = model.quads[i % d.n_quads.max(1)].half_width;
        for x in series {
            xs.extend(num(x, 0).map(|v| [v - hw, v + hw]).into_iter().flatten());
            ys.extend(num(x, 1).map(|v| [v - hw, v + hw]).into_iter().flatten());
        }
    }
    for (j, series) in balls.iter().enumerate() {
        let r = model.balls[j].radius;
        for x in series {
            xs.extend(num(x, 0).map(|v| [v - r, v + r]).into_iter().flatten());
            ys.extend(num(x, 1).map(|v| [v - r, v + r]).into_iter().flatten());
        }
    }
    xs.extend(planned.iter().flatten().map(|q| q.0));
    ys.extend(planned.iter().flatten().map(|q| q.1));
    for g in &d.task.ball_goals {
        xs.extend([g.position.x - g.tolerance, g.position.x + g.tolerance]);
        ys.extend([g.position.y - g.tolerance, g.position.y + g.tolerance]);
    }
    let (x_lo, x_hi) = padded(extent(xs), 0.03, 0.2);
    let (y_lo, y_hi) = padded(extent(ys), 0.05, 0.2);
    json!({
        "format": REPLAY_FORMAT,
        "scenario": d.name,
        "source": if d.log.is_some() { "simulation" } else { "plan" },
        "achieved": d.achieved,
        "failure": d.failure,
        "dt": d.dt,
        "ground": model.world.ground,
        "bounds": {"x": [x_lo, x_hi], "y": [y_lo, y_hi]},
        "quads": model.quads.iter().enumerate().map(|(i, q)| json!({
            "half_width": q.half_width, "half_height": q.half_height, "color": p.quad(i).hex()
        })).collect::<Vec<_>>(),
        "balls": model.balls.iter().enumerate().map(|(j, b)| json!({
            "radius": b.radius, "color": p.ball(j).hex(), "quad": p.owners.get(j)
        })).collect::<Vec<_>>(),
        "goals": d.task.ball_goals.iter().enumerate().map(|(j, g)| json!({
            "x": g.position.x, "y": g.position.y, "tolerance": g.tolerance, "color": p.ball(j).hex()
        })).collect::<Vec<_>>(),
        "planned_paths": planned.iter().map(|path| path.iter().map(|(x, y)| json!([r6(*x), r6(*y)])).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "frames": {
            "t": t.iter().map(|v| r6(*v)).collect::<Vec<_>>(),
            "quads": quads,
            "balls": balls,
            "ghosts": ghosts,
        },
        "events": events,
        "replans": replans,
    })
}

/// The page of `d`.
pub(super) fn html(d: &Data<'_>) -> Result<String, PlotError> {
    let data = serde_json::to_string(&data(d))?
        .replace('<', "\\u003c")
        .replace('>', "\\u003e")
        .replace('&', "\\u0026");
    let title = super::svg::escape(&format!("{} — replay", d.name));
    Ok(TEMPLATE
        .replace("{{TITLE}}", &title)
        .replace("{{DATA}}", &data))
}
