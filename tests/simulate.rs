//! End-to-end: `volley simulate` under hover, checked by an independent
//! physics checker written from shared/spec/physics.md (it does not call the
//! `sim` crate; the scenario's parameters come from the test's own [`Case`]).
//!
//! On every document the checker asserts:
//! (a) every number finite, `null` only for `failure`, consistent lengths,
//!     samples on the control grid;
//! (b) balls ballistic between samples, and through events: flight from the
//!     sample to each event's `pre`, on from its `post` to the next sample;
//! (c) at every quad–ball and ball–ball event: positions unchanged, linear
//!     momentum, angular momentum about the origin and (e = 1) kinetic energy
//!     conserved to 1e-9 relative, `|distance| ≤ 1e-8`, the signed distance
//!     recomputed from `pre` by our own rectangle–disc formula ≈ 0, the pair
//!     approaching before and not after, and `post` equal to our own reset;
//!     at a ground event: the body touches the floor, while falling;
//! (d) quads: our own RK4 (1e-4 s steps) under the held input from each
//!     sample to the next (through events: to `pre`, on from `post`), 1e-6;
//! (e) inputs within [0, thrust_max] (and equal to m g / 2: hover);
//! (f) `ball_errors` and `achieved` recomputed, and the exit status.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

use serde_json::Value;

const G: f64 = 9.81;
const GROUND: f64 = 0.0;

// ----- the scenario, written by the test -----------------------------------

#[derive(Debug, Clone, Copy)]
struct Quad {
    start: [f64; 6],
    mass: f64,
    inertia: f64,
    arm: f64,
    half_width: f64,
    half_height: f64,
    thrust_max: f64,
}

impl Quad {
    /// A quad with physics.md's default parameters.
    fn at(start: [f64; 6]) -> Self {
        Self {
            start,
            mass: 0.486,
            inertia: 0.00383,
            arm: 0.25,
            half_width: 0.25,
            half_height: 0.025,
            thrust_max: 6.0,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Ball {
    start: [f64; 4],
    goal: [f64; 2],
    tolerance: f64,
    goal_velocity: Option<[f64; 2]>,
    velocity_tolerance: f64,
    mass: f64,
    radius: f64,
    restitution: f64,
}

impl Ball {
    /// A ball with physics.md's default parameters and a 5 cm goal box.
    fn at(start: [f64; 4], goal: [f64; 2]) -> Self {
        Self {
            start,
            goal,
            tolerance: 0.05,
            goal_velocity: None,
            velocity_tolerance: 0.5,
            mass: 0.05,
            radius: 0.05,
            restitution: 1.0,
        }
    }
}

#[derive(Debug, Clone)]
struct Case {
    name: &'static str,
    quads: Vec<Quad>,
    balls: Vec<Ball>,
    control_rate: f64,
    duration: f64,
}

fn arr(values: &[f64]) -> String {
    let items: Vec<String> = values.iter().map(|v| format!("{v:?}")).collect();
    format!("[{}]", items.join(", "))
}

impl Case {
    fn new(name: &'static str, quads: Vec<Quad>, balls: Vec<Ball>, duration: f64) -> Self {
        Self {
            name,
            quads,
            balls,
            control_rate: 200.0,
            duration,
        }
    }

    /// The scenario file, every parameter written out.
    fn toml(&self) -> String {
        let mut s = format!(
            "name = \"{}\"\n[world]\ngravity = {G:?}\nground = {GROUND:?}\n",
            self.name
        );
        for q in &self.quads {
            s += &format!(
                "[[quads]]\nstart = {}\nmass = {:?}\ninertia = {:?}\narm = {:?}\n\
                 half_width = {:?}\nhalf_height = {:?}\nthrust_max = {:?}\n",
                arr(&q.start),
                q.mass,
                q.inertia,
                q.arm,
                q.half_width,
                q.half_height,
                q.thrust_max
            );
        }
        for b in &self.balls {
            s += &format!(
                "[[balls]]\nstart = {}\ngoal = {}\ntolerance = {:?}\nmass = {:?}\n\
                 radius = {:?}\nrestitution = {:?}\n",
                arr(&b.start),
                arr(&b.goal),
                b.tolerance,
                b.mass,
                b.radius,
                b.restitution
            );
            if let Some(v) = b.goal_velocity {
                s += &format!(
                    "goal_velocity = {}\nvelocity_tolerance = {:?}\n",
                    arr(&v),
                    b.velocity_tolerance
                );
            }
        }
        s += &format!(
            "[task]\nduration_max = 4.0\n[plan]\ncontrol_rate = {:?}\n",
            self.control_rate
        );
        s
    }
}

// ----- running the binary ----------------------------------------------------

fn scratch_dir(tag: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    let dir =
        std::env::temp_dir().join(format!("volley-simulate-{tag}-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

fn volley(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_volley"))
        .args(args)
        .output()
        .expect("run volley")
}

struct Run {
    status: Option<i32>,
    stdout: String,
    stderr: String,
    doc: Value,
}

/// Runs `volley simulate` on `scenario` for `case.duration` into a fresh
/// directory and parses the document.
fn simulate_file(case: &Case, scenario: &Path) -> Run {
    let dir = scratch_dir(case.name);
    let out = dir.join("out");
    let duration = case.duration.to_string();
    let output = volley(&[
        "simulate",
        scenario.to_str().expect("utf-8 path"),
        "--duration",
        &duration,
        "--out",
        out.to_str().expect("utf-8 path"),
    ]);
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    let file = out.join("simulation.json");
    let text = std::fs::read_to_string(&file)
        .unwrap_or_else(|e| panic!("{}: no document ({e}); stderr: {stderr}", case.name));
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        !text.contains("NaN") && !text.contains("Infinity"),
        "{}: non-finite literal in the document",
        case.name
    );
    let doc: Value = serde_json::from_str(&text).expect("simulation.json is JSON");
    Run {
        status: output.status.code(),
        stdout,
        stderr,
        doc,
    }
}

fn simulate(case: &Case) -> Run {
    let dir = scratch_dir(case.name);
    let path = dir.join(format!("{}.toml", case.name));
    std::fs::write(&path, case.toml()).expect("write scenario");
    let run = simulate_file(case, &path);
    let _ = std::fs::remove_dir_all(&dir);
    run
}

// ----- reading the document --------------------------------------------------

fn num(v: &Value) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("expected a number, got {v}"))
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("expected an array, got {v}"))
        .iter()
        .map(num)
        .collect()
}

fn array(v: &Value) -> &Vec<Value> {
    v.as_array()
        .unwrap_or_else(|| panic!("expected an array, got {v}"))
}

/// Per body, per sample, a state.
fn series(v: &Value) -> Vec<Vec<Vec<f64>>> {
    array(v)
        .iter()
        .map(|body| array(body).iter().map(nums).collect())
        .collect()
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum BodyRef {
    Quad(usize),
    Ball(usize),
}

fn body_ref(v: &Value) -> BodyRef {
    let s = v.as_str().expect("body name is a string");
    let (kind, index) = s.split_once(':').expect("body name kind:index");
    let index: usize = index.parse().expect("body index");
    match kind {
        "quad" => BodyRef::Quad(index),
        "ball" => BodyRef::Ball(index),
        other => panic!("unknown body kind {other:?}"),
    }
}

#[derive(Debug, Clone)]
struct Ev {
    t: f64,
    kind: String,
    bodies: Vec<BodyRef>,
    pre: Vec<Vec<f64>>,
    post: Vec<Vec<f64>>,
    distance: f64,
}

fn events(v: &Value) -> Vec<Ev> {
    array(v)
        .iter()
        .map(|e| Ev {
            t: num(&e["t"]),
            kind: e["kind"].as_str().expect("event kind").to_owned(),
            bodies: array(&e["bodies"]).iter().map(body_ref).collect(),
            pre: array(&e["pre"]).iter().map(nums).collect(),
            post: array(&e["post"]).iter().map(nums).collect(),
            distance: num(&e["distance"]),
        })
        .collect()
}

/// (a): every number finite; `null` only as `failure`.
fn assert_finite(v: &Value, path: &str) {
    match v {
        Value::Null => assert!(
            path.ends_with("failure"),
            "null at {path} (a NaN written as null?)"
        ),
        Value::Number(n) => {
            let x = n.as_f64().expect("number as f64");
            assert!(x.is_finite(), "{path} = {x}");
        }
        Value::Array(items) => {
            for (i, item) in items.iter().enumerate() {
                assert_finite(item, &format!("{path}[{i}]"));
            }
        }
        Value::Object(map) => {
            for (k, item) in map {
                assert_finite(item, &format!("{path}.{k}"));
            }
        }
        Value::Bool(_) | Value::String(_) => {}
    }
}

// ----- physics, from physics.md ----------------------------------------------

type V2 = [f64; 2];

fn dot(a: V2, b: V2) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

fn cross(a: V2, b: V2) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

fn quad_derivative(q: &Quad, x: &[f64; 6], u: [f64; 2]) -> [f64; 6] {
    let thrust = u[0] + u[1];
    [
        x[3],
        x[4],
        x[5],
        -thrust * x[2].sin() / q.mass,
        thrust * x[2].cos() / q.mass - G,
        q.arm * (u[0] - u[1]) / q.inertia,
    ]
}

fn axpy(x: &[f64; 6], a: f64, k: &[f64; 6]) -> [f64; 6] {
    std::array::from_fn(|i| x[i] + a * k[i])
}

/// Classical RK4 over `dt` with steps of at most 1e-4 s, input held.
fn quad_flight(q: &Quad, x0: &[f64], u: [f64; 2], dt: f64) -> [f64; 6] {
    let mut x: [f64; 6] = x0.try_into().expect("quad state has 6 entries");
    let n = (dt / 1e-4).ceil().max(1.0) as usize;
    let h = dt / n as f64;
    for _ in 0..n {
        let k1 = quad_derivative(q, &x, u);
        let k2 = quad_derivative(q, &axpy(&x, 0.5 * h, &k1), u);
        let k3 = quad_derivative(q, &axpy(&x, 0.5 * h, &k2), u);
        let k4 = quad_derivative(q, &axpy(&x, h, &k3), u);
        x = std::array::from_fn(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
    }
    x
}

fn ball_flight(x: &[f64], dt: f64) -> [f64; 4] {
    [
        x[0] + x[2] * dt,
        x[1] + x[3] * dt - 0.5 * G * dt * dt,
        x[2],
        x[3] - G * dt,
    ]
}

/// Rectangle (quad) – disc (ball): signed distance, unit normal from the
/// quad into the ball, and the closest point of the rectangle.
fn rect_disc(q: &Quad, xq: &[f64], b: &Ball, xb: &[f64]) -> (f64, V2, V2) {
    let (s, c) = xq[2].sin_cos();
    let ex = [c, s];
    let n = [-s, c];
    let d = [xb[0] - xq[0], xb[1] - xq[1]];
    let (lx, ly) = (dot(d, ex), dot(d, n));
    let (hw, hh) = (q.half_width, q.half_height);
    let (qx, qy) = (lx.abs() - hw, ly.abs() - hh);
    let (dist, nl, pl) = if qx > 0.0 || qy > 0.0 {
        let p = [lx.clamp(-hw, hw), ly.clamp(-hh, hh)];
        let r = [lx - p[0], ly - p[1]];
        let len = r[0].hypot(r[1]);
        (len, [r[0] / len, r[1] / len], p)
    } else if qx > qy {
        (qx, [lx.signum(), 0.0], [lx.signum() * hw, ly])
    } else {
        (qy, [0.0, ly.signum()], [lx, ly.signum() * hh])
    };
    let to_world = |v: V2| [v[0] * ex[0] + v[1] * n[0], v[0] * ex[1] + v[1] * n[1]];
    let normal = to_world(nl);
    let pw = to_world(pl);
    (dist - b.radius, normal, [xq[0] + pw[0], xq[1] + pw[1]])
}

fn corners(q: &Quad, x: &[f64]) -> [V2; 4] {
    let (s, c) = x[2].sin_cos();
    let (a, b) = (
        [q.half_width * c, q.half_width * s],
        [-q.half_height * s, q.half_height * c],
    );
    [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
        .map(|(i, j)| [x[0] + i * a[0] + j * b[0], x[1] + i * a[1] + j * b[1]])
}

/// Rectangle–rectangle signed distance: the least vertex–edge distance when
/// a face normal separates them, else minus the least overlap over the four
/// face normals (separating-axis theorem).
fn rect_rect(q1: &Quad, x1: &[f64], q2: &Quad, x2: &[f64]) -> f64 {
    let (c1, c2) = (corners(q1, x1), corners(q2, x2));
    let axes = [x1[2], x2[2]].map(|th| {
        let (s, c) = f64::sin_cos(th);
        [[c, s], [-s, c]]
    });
    let project = |cs: &[V2; 4], axis: V2| {
        cs.iter()
            .map(|p| dot(*p, axis))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            })
    };
    let mut least_overlap = f64::INFINITY;
    for axis in axes.iter().flatten() {
        let ((lo1, hi1), (lo2, hi2)) = (project(&c1, *axis), project(&c2, *axis));
        least_overlap = least_overlap.min(hi1.min(hi2) - lo1.max(lo2));
    }
    if least_overlap > 0.0 {
        return -least_overlap;
    }
    let point_segment = |p: V2, a: V2, b: V2| {
        let ab = [b[0] - a[0], b[1] - a[1]];
        let ap = [p[0] - a[0], p[1] - a[1]];
        let t = (dot(ap, ab) / dot(ab, ab)).clamp(0.0, 1.0);
        (ap[0] - t * ab[0]).hypot(ap[1] - t * ab[1])
    };
    let mut least = f64::INFINITY;
    for (vs, es) in [(&c1, &c2), (&c2, &c1)] {
        for v in vs {
            for i in 0..4 {
                least = least.min(point_segment(*v, es[i], es[(i + 1) % 4]));
            }
        }
    }
    least
}

/// The lowest corner of a quad's rectangle, y.
fn quad_lowest(q: &Quad, x: &[f64]) -> f64 {
    let (s, c) = x[2].sin_cos();
    x[1] - (q.half_width * s).abs() - (q.half_height * c).abs()
}

/// Our own quad–ball reset of physics.md.
fn quad_ball_reset(q: &Quad, b: &Ball, xq: &[f64], xb: &[f64]) -> (Vec<f64>, Vec<f64>, f64) {
    let (_, n, pc) = rect_disc(q, xq, b, xb);
    let rho = [pc[0] - xq[0], pc[1] - xq[1]];
    let k = cross(rho, n);
    let v_point = [xq[3] - xq[5] * rho[1], xq[4] + xq[5] * rho[0]];
    let vn = dot([xb[2] - v_point[0], xb[3] - v_point[1]], n);
    let j = -(1.0 + b.restitution) * vn / (1.0 / b.mass + 1.0 / q.mass + k * k / q.inertia);
    let mut q1 = xq.to_vec();
    let mut b1 = xb.to_vec();
    b1[2] += j / b.mass * n[0];
    b1[3] += j / b.mass * n[1];
    q1[3] -= j / q.mass * n[0];
    q1[4] -= j / q.mass * n[1];
    q1[5] -= j / q.inertia * k;
    (q1, b1, vn)
}

fn quad_ball_vn(q: &Quad, b: &Ball, xq: &[f64], xb: &[f64]) -> f64 {
    let (_, n, pc) = rect_disc(q, xq, b, xb);
    let rho = [pc[0] - xq[0], pc[1] - xq[1]];
    let v_point = [xq[3] - xq[5] * rho[1], xq[4] + xq[5] * rho[0]];
    dot([xb[2] - v_point[0], xb[3] - v_point[1]], n)
}

fn ball_ball_normal(x1: &[f64], x2: &[f64]) -> V2 {
    let d = [x2[0] - x1[0], x2[1] - x1[1]];
    let len = d[0].hypot(d[1]);
    [d[0] / len, d[1] / len]
}

/// Momentum, angular momentum about the origin, kinetic energy, and the
/// scales for relative comparison.
#[derive(Debug, Default, Clone, Copy)]
struct Invariants {
    p: V2,
    l: f64,
    e: f64,
    p_scale: f64,
    l_scale: f64,
}

impl Invariants {
    fn add_point(&mut self, m: f64, x: f64, y: f64, vx: f64, vy: f64) {
        self.p[0] += m * vx;
        self.p[1] += m * vy;
        self.l += m * (x * vy - y * vx);
        self.e += 0.5 * m * (vx * vx + vy * vy);
        self.p_scale += m * vx.hypot(vy);
        self.l_scale += m * ((x * vy).abs() + (y * vx).abs());
    }

    fn add_quad(&mut self, q: &Quad, x: &[f64]) {
        self.add_point(q.mass, x[0], x[1], x[3], x[4]);
        self.l += q.inertia * x[5];
        self.e += 0.5 * q.inertia * x[5] * x[5];
        self.l_scale += q.inertia * x[5].abs();
    }

    fn add_ball(&mut self, b: &Ball, x: &[f64]) {
        self.add_point(b.mass, x[0], x[1], x[2], x[3]);
    }
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

// ----- the checker -------------------------------------------------------------

/// What the checker saw, for the tests' own assertions.
#[derive(Debug)]
struct Checked {
    events: Vec<Ev>,
    t: Vec<f64>,
    quads: Vec<Vec<Vec<f64>>>,
    balls: Vec<Vec<Vec<f64>>>,
    achieved: bool,
}

fn check(case: &Case, run: &Run) -> Checked {
    let name = case.name;
    let doc = &run.doc;
    assert_finite(doc, "");
    assert_eq!(doc["format"], "volley-simulation/1", "{name}");
    assert_eq!(doc["scenario"], name, "{name}");
    assert_eq!(doc["controller"], "hover", "{name}");
    assert_eq!(num(&doc["duration"]), case.duration, "{name}");
    let sim = &doc["simulation"];
    for key in [
        "t",
        "quads",
        "inputs",
        "balls",
        "events",
        "replans",
        "ball_errors",
        "achieved",
    ] {
        assert!(sim.get(key).is_some(), "{name}: simulation.{key} missing");
    }
    assert_eq!(array(&sim["replans"]).len(), 0, "{name}: replans");

    let t = nums(&sim["t"]);
    let quads = series(&sim["quads"]);
    let inputs = series(&sim["inputs"]);
    let balls = series(&sim["balls"]);
    let evs = events(&sim["events"]);
    let ns = t.len();
    assert!(ns >= 2, "{name}: {ns} samples");
    assert_eq!(quads.len(), case.quads.len(), "{name}: quads");
    assert_eq!(inputs.len(), case.quads.len(), "{name}: inputs");
    assert_eq!(balls.len(), case.balls.len(), "{name}: balls");
    for s in quads.iter().chain(&inputs).chain(&balls) {
        assert_eq!(s.len(), ns, "{name}: samples per body");
    }
    for (i, q) in quads.iter().enumerate() {
        assert!(q.iter().all(|x| x.len() == 6), "{name}: quad {i} layout");
        assert_eq!(q[0], case.quads[i].start, "{name}: quad {i} start");
    }
    for (j, b) in balls.iter().enumerate() {
        assert!(b.iter().all(|x| x.len() == 4), "{name}: ball {j} layout");
        assert_eq!(b[0], case.balls[j].start, "{name}: ball {j} start");
    }

    // Samples on the control grid (all but a final one at a termination).
    let period = 1.0 / case.control_rate;
    assert_eq!(t[0], 0.0, "{name}: t[0]");
    for (k, tk) in t.iter().enumerate().take(ns - 1) {
        assert!(
            (tk - k as f64 * period).abs() <= 1e-9,
            "{name}: t[{k}] = {tk}, expected {}",
            k as f64 * period
        );
    }
    assert!(t.windows(2).all(|w| w[1] > w[0]), "{name}: t increasing");
    let t_end = t[ns - 1];
    assert!(t_end <= case.duration + 1e-9, "{name}: t_end = {t_end}");
    assert!(
        t_end > t[ns - 2] && t_end <= t[ns - 2] + period + 1e-9,
        "{name}: last sample {t_end} off the grid"
    );

    // (e) inputs: within bounds, and hover.
    for (i, us) in inputs.iter().enumerate() {
        let q = &case.quads[i];
        let hover = 0.5 * q.mass * G;
        for (k, u) in us.iter().enumerate() {
            assert_eq!(u.len(), 2, "{name}: input layout");
            for &ui in u {
                assert!(
                    (0.0..=q.thrust_max).contains(&ui),
                    "{name}: quad {i} input {ui} at sample {k} outside [0, {}]",
                    q.thrust_max
                );
                assert!(
                    (ui - hover).abs() <= 1e-12,
                    "{name}: quad {i} input {ui} at sample {k}, hover is {hover}"
                );
            }
        }
    }

    // (c) events.
    assert!(
        evs.windows(2).all(|w| w[1].t >= w[0].t),
        "{name}: events in order"
    );
    for (n_ev, e) in evs.iter().enumerate() {
        let what = format!("{name}: event {n_ev} ({} at t = {})", e.kind, e.t);
        assert!(e.t > 0.0 && e.t <= t_end + 1e-12, "{what}: time");
        assert_eq!(e.pre.len(), e.bodies.len(), "{what}: pre");
        assert_eq!(e.post.len(), e.bodies.len(), "{what}: post");
        assert!(e.distance.abs() <= 1e-8, "{what}: distance {}", e.distance);
        match (e.kind.as_str(), e.bodies.as_slice()) {
            ("quad-ball", &[BodyRef::Quad(i), BodyRef::Ball(j)]) => {
                let (q, b) = (&case.quads[i], &case.balls[j]);
                let (xq, xb) = (&e.pre[0], &e.pre[1]);
                let (yq, yb) = (&e.post[0], &e.post[1]);
                check_impact_common(&what, e, |inv, states| {
                    inv.add_quad(q, &states[0]);
                    inv.add_ball(b, &states[1]);
                });
                assert!(close(&xq[..3], &yq[..3], 0.0), "{what}: quad moved");
                assert!(close(&xb[..2], &yb[..2], 0.0), "{what}: ball moved");
                let (d, _, _) = rect_disc(q, xq, b, xb);
                assert!(d.abs() <= 1e-8, "{what}: our signed distance {d}");
                let (q1, b1, vn) = quad_ball_reset(q, b, xq, xb);
                assert!(vn < 0.0, "{what}: not approaching (v_n = {vn})");
                let vn1 = quad_ball_vn(q, b, yq, yb);
                assert!(
                    vn1 >= -1e-9,
                    "{what}: still approaching after (v_n = {vn1})"
                );
                let scale = 1.0 + xq.iter().chain(xb).fold(0.0_f64, |m, v| m.max(v.abs()));
                assert!(
                    close(&q1, yq, 1e-8 * scale) && close(&b1, yb, 1e-8 * scale),
                    "{what}: post {:?} {:?}, our reset gives {q1:?} {b1:?}",
                    yq,
                    yb
                );
            }
            ("ball-ball", &[BodyRef::Ball(a), BodyRef::Ball(c)]) => {
                let (ba, bc) = (&case.balls[a], &case.balls[c]);
                let (xa, xc) = (&e.pre[0], &e.pre[1]);
                let (ya, yc) = (&e.post[0], &e.post[1]);
                check_impact_common(&what, e, |inv, states| {
                    inv.add_ball(ba, &states[0]);
                    inv.add_ball(bc, &states[1]);
                });
                assert!(close(&xa[..2], &ya[..2], 0.0), "{what}: ball {a} moved");
                assert!(close(&xc[..2], &yc[..2], 0.0), "{what}: ball {c} moved");
                let d = (xc[0] - xa[0]).hypot(xc[1] - xa[1]) - (ba.radius + bc.radius);
                assert!(d.abs() <= 1e-8, "{what}: our signed distance {d}");
                let n = ball_ball_normal(xa, xc);
                let vn = dot([xc[2] - xa[2], xc[3] - xa[3]], n);
                assert!(vn < 0.0, "{what}: not approaching (v_n = {vn})");
                // physics.md gives one e per impact; for two balls the sim
                // combines them as sqrt(e1 e2) (the same when both are 1).
                let e_ab = (ba.restitution * bc.restitution).sqrt();
                let j = -(1.0 + e_ab) * vn / (1.0 / ba.mass + 1.0 / bc.mass);
                let mut za = xa.clone();
                let mut zc = xc.clone();
                za[2] -= j / ba.mass * n[0];
                za[3] -= j / ba.mass * n[1];
                zc[2] += j / bc.mass * n[0];
                zc[3] += j / bc.mass * n[1];
                assert!(
                    close(&za, ya, 1e-9) && close(&zc, yc, 1e-9),
                    "{what}: post {ya:?} {yc:?}, our reset gives {za:?} {zc:?}"
                );
            }
            ("ground", &[body]) => {
                assert_eq!(e.pre, e.post, "{what}: a ground contact has no reset");
                assert_eq!(n_ev, evs.len() - 1, "{what}: the run goes on after it");
                assert!(
                    (e.t - t_end).abs() <= 1e-12,
                    "{what}: the run ends at {t_end}"
                );
                let x = &e.pre[0];
                let (gap, falling) = match body {
                    BodyRef::Ball(j) => (x[1] - case.balls[j].radius - GROUND, x[3] < 0.0),
                    BodyRef::Quad(i) => (quad_lowest(&case.quads[i], x) - GROUND, true),
                };
                assert!(gap.abs() <= 1e-8, "{what}: {gap} m above the floor");
                assert!(falling, "{what}: not falling");
            }
            ("quad-quad", &[BodyRef::Quad(a), BodyRef::Quad(c)]) => {
                assert_eq!(e.pre, e.post, "{what}: a quad-quad contact has no reset");
                assert_eq!(n_ev, evs.len() - 1, "{what}: the run goes on after it");
                assert!(
                    (e.t - t_end).abs() <= 1e-12,
                    "{what}: the run ends at {t_end}"
                );
                let d = rect_rect(&case.quads[a], &e.pre[0], &case.quads[c], &e.pre[1]);
                assert!(d.abs() <= 1e-8, "{what}: our signed distance {d}");
            }
            (kind, bodies) => panic!("{what}: unexpected kind {kind} with bodies {bodies:?}"),
        }
    }

    // (b) balls and (d) quads between samples, chained through events.
    for k in 0..ns - 1 {
        let (t0, t1) = (t[k], t[k + 1]);
        for (j, xs) in balls.iter().enumerate() {
            let mut s = xs[k].clone();
            let mut ts = t0;
            for (e, m) in events_between(&evs, BodyRef::Ball(j), t0, t1, &xs[k], &xs[k + 1]) {
                let flown = ball_flight(&s, e.t - ts);
                assert!(
                    close(&flown, &e.pre[m], 1e-9),
                    "{name}: ball {j} from t = {ts} to the event at {}: flight gives \
                     {flown:?}, pre is {:?}",
                    e.t,
                    e.pre[m]
                );
                s = e.post[m].clone();
                ts = e.t;
            }
            let flown = ball_flight(&s, t1 - ts);
            assert!(
                close(&flown, &xs[k + 1], 1e-9),
                "{name}: ball {j} not ballistic from t = {ts} to {t1}: flight gives {flown:?}, \
                 sample is {:?}",
                xs[k + 1]
            );
        }
        for (i, xs) in quads.iter().enumerate() {
            let q = &case.quads[i];
            let u = [inputs[i][k][0], inputs[i][k][1]];
            let mut s = xs[k].clone();
            let mut ts = t0;
            for (e, m) in events_between(&evs, BodyRef::Quad(i), t0, t1, &xs[k], &xs[k + 1]) {
                let flown = quad_flight(q, &s, u, e.t - ts);
                assert!(
                    close(&flown, &e.pre[m], 1e-6),
                    "{name}: quad {i} from t = {ts} to the event at {}: RK4 gives \
                     {flown:?}, pre is {:?}",
                    e.t,
                    e.pre[m]
                );
                s = e.post[m].clone();
                ts = e.t;
            }
            let flown = quad_flight(q, &s, u, t1 - ts);
            assert!(
                close(&flown, &xs[k + 1], 1e-6),
                "{name}: quad {i} off its dynamics from t = {ts} to {t1}: RK4 gives {flown:?}, \
                 sample is {:?}",
                xs[k + 1]
            );
        }
    }

    // (f) the verdict.
    let errors = nums(&sim["ball_errors"]);
    assert_eq!(errors.len(), case.balls.len(), "{name}: ball_errors");
    let mut inside = true;
    for (j, b) in case.balls.iter().enumerate() {
        let x = &balls[j][ns - 1];
        let err = (x[0] - b.goal[0]).hypot(x[1] - b.goal[1]);
        assert!(
            (err - errors[j]).abs() <= 1e-12,
            "{name}: ball_errors[{j}] = {}, recomputed {err}",
            errors[j]
        );
        inside &=
            (x[0] - b.goal[0]).abs() <= b.tolerance && (x[1] - b.goal[1]).abs() <= b.tolerance;
        if let Some(v) = b.goal_velocity {
            inside &= (x[2] - v[0]).abs() <= b.velocity_tolerance
                && (x[3] - v[1]).abs() <= b.velocity_tolerance;
        }
    }
    let failed_run = evs
        .iter()
        .any(|e| e.kind == "ground" || e.kind == "quad-quad");
    let reached_end = (t_end - case.duration).abs() <= 1e-9;
    let achieved = inside && !failed_run && reached_end;
    assert_eq!(sim["achieved"], achieved, "{name}: achieved, recomputed");
    assert_eq!(doc["achieved"], achieved, "{name}: top-level achieved");
    let failure = &sim["failure"];
    if achieved {
        assert!(failure.is_null(), "{name}: failure {failure}");
    } else {
        assert!(
            failure.as_str().is_some_and(|s| !s.is_empty()),
            "{name}: no failure sentence"
        );
    }
    assert_eq!(&doc["failure"], failure, "{name}: top-level failure");
    assert_eq!(
        run.status,
        Some(if achieved { 0 } else { 1 }),
        "{name}: exit status; stderr: {}",
        run.stderr
    );
    assert_eq!(
        run.stdout.trim_end().lines().count(),
        1,
        "{name}: {}",
        run.stdout
    );
    assert!(
        run.stdout.contains(if achieved {
            "achieved: yes"
        } else {
            "achieved: no"
        }),
        "{name}: {}",
        run.stdout
    );

    Checked {
        events: evs,
        t,
        quads,
        balls,
        achieved,
    }
}

/// The events of `body` in the sample interval `[t0, t1]` (with its sampled
/// states `x0`, `x1`), each with the body's index in the event. An event
/// exactly at a sample time belongs to the interval before the sample when
/// the sample already shows its `post` state, else to the one after it.
fn events_between<'a>(
    evs: &'a [Ev],
    body: BodyRef,
    t0: f64,
    t1: f64,
    x0: &[f64],
    x1: &[f64],
) -> Vec<(&'a Ev, usize)> {
    let at = |a: f64, b: f64| (a - b).abs() <= 1e-12;
    evs.iter()
        .filter(|e| e.t >= t0 - 1e-12 && e.t <= t1 + 1e-12)
        .filter_map(|e| Some((e, e.bodies.iter().position(|b| *b == body)?)))
        .filter(|(e, m)| {
            let (pre, post) = (&e.pre[*m], &e.post[*m]);
            let has_reset = pre != post;
            if at(e.t, t0) && has_reset {
                // Applied before sample k was recorded: the previous interval's.
                return !close(x0, post, 1e-12) || close(x0, pre, 1e-12);
            }
            if at(e.t, t1) && has_reset {
                // Applied after sample k + 1 was recorded: the next interval's.
                return !close(x1, pre, 1e-12);
            }
            true
        })
        .collect()
}

/// Momenta and (e = 1) energy across an impact, relative to 1e-9.
fn check_impact_common(what: &str, e: &Ev, add: impl Fn(&mut Invariants, &[Vec<f64>])) {
    let mut before = Invariants::default();
    add(&mut before, &e.pre);
    let mut after = Invariants::default();
    add(&mut after, &e.post);
    let dp = (after.p[0] - before.p[0]).hypot(after.p[1] - before.p[1]);
    assert!(
        dp <= 1e-9 * before.p_scale.max(1e-12),
        "{what}: momentum {:?} -> {:?}",
        before.p,
        after.p
    );
    assert!(
        (after.l - before.l).abs() <= 1e-9 * before.l_scale.max(1e-12),
        "{what}: angular momentum {} -> {}",
        before.l,
        after.l
    );
    assert!(
        (after.e - before.e).abs() <= 1e-9 * before.e.max(1e-12),
        "{what}: kinetic energy {} -> {}",
        before.e,
        after.e
    );
}

// ----- cases -------------------------------------------------------------------

fn hover_quad(x: f64) -> Quad {
    Quad::at([x, 0.4, 0.0, 0.0, 0.0, 0.0])
}

#[test]
fn ball_dropped_on_a_hovering_quad_bounces_at_the_closed_form_time() {
    // Ball bottom at 0.95 m, the quad's top face at 0.425 m: a 0.525 m fall.
    let case = Case::new(
        "drop",
        vec![hover_quad(0.0)],
        vec![Ball::at([0.0, 1.0, 0.0, 0.0], [3.0, 1.0])],
        0.5,
    );
    let run = simulate(&case);
    let seen = check(&case, &run);
    assert!(!seen.achieved);
    assert_eq!(run.status, Some(1));

    let (q, b) = (&case.quads[0], &case.balls[0]);
    let fall = 1.0 - b.radius - (0.4 + q.half_height);
    let t_hit = (2.0 * fall / G).sqrt();
    let v_hit = G * t_hit;
    assert_eq!(seen.events.len(), 1, "{:?}", seen.events);
    let e = &seen.events[0];
    assert_eq!(e.kind, "quad-ball");
    assert_eq!(e.bodies, [BodyRef::Quad(0), BodyRef::Ball(0)]);
    assert!(
        (e.t - t_hit).abs() <= 1e-8,
        "t = {}, closed form {t_hit}",
        e.t
    );
    // Central impact (k = 0): J = 2 m_b m_q v / (m_b + m_q).
    let j = 2.0 * v_hit / (1.0 / b.mass + 1.0 / q.mass);
    let expected_ball = [0.0, 1.0 - fall, 0.0, -v_hit + j / b.mass];
    let expected_quad = [0.0, 0.4, 0.0, 0.0, -j / q.mass, 0.0];
    assert!(close(&e.post[1], &expected_ball, 1e-7), "{:?}", e.post[1]);
    assert!(close(&e.post[0], &expected_quad, 1e-7), "{:?}", e.post[0]);

    let failure = run.doc["simulation"]["failure"].as_str().expect("failure");
    assert!(
        failure.starts_with("ball 0 ended") && failure.contains("outside its 0.05 m box"),
        "{failure}"
    );
    assert!(
        run.stdout.contains("1 event (1 quad-ball)"),
        "{}",
        run.stdout
    );
}

#[test]
fn off_centre_drop_spins_the_quad_and_the_run_ends_on_the_ground() {
    // An impact 0.1 m off the centre: the quad spins (k ≠ 0) and, holding
    // hover thrust, drifts and falls; the RK4 check follows its rotation.
    let case = Case::new(
        "off-centre",
        vec![hover_quad(0.0)],
        vec![Ball::at([0.1, 1.0, 0.0, 0.0], [3.0, 1.0])],
        2.0,
    );
    let run = simulate(&case);
    let seen = check(&case, &run);
    assert!(!seen.achieved);
    let first = &seen.events[0];
    assert_eq!(first.kind, "quad-ball");
    assert!(
        first.post[0][5] < -1.0,
        "the off-centre impact must spin the quad clockwise: θ̇ = {}",
        first.post[0][5]
    );
    let last = seen.events.last().expect("events");
    assert_eq!(last.kind, "ground", "{:?}", seen.events);
    let spun = seen.quads[0].iter().any(|x| x[2].abs() > 0.5);
    assert!(spun, "the quad should have pitched by more than 0.5 rad");
}

#[test]
fn balls_collide_in_flight_conserving_momentum_and_energy() {
    // Two balls meet obliquely (0.03 m height offset), far from the quad.
    let case = Case::new(
        "ball-ball",
        vec![hover_quad(-3.0)],
        vec![
            Ball::at([-0.5, 2.0, 2.0, 0.0], [3.0, 3.0]),
            Ball::at([0.5, 2.03, -2.0, 0.0], [-3.0, 3.0]),
        ],
        0.4,
    );
    let run = simulate(&case);
    let seen = check(&case, &run);
    let kinds: Vec<&str> = seen.events.iter().map(|e| e.kind.as_str()).collect();
    assert_eq!(kinds, ["ball-ball"]);
    let e = &seen.events[0];
    // Horizontal approach at 4 m/s closing the centre gap to 0.1 m.
    let t_hit = (1.0 - (0.1_f64.powi(2) - 0.03_f64.powi(2)).sqrt()) / 4.0;
    assert!(
        (e.t - t_hit).abs() <= 1e-8,
        "t = {}, closed form {t_hit}",
        e.t
    );
    assert!(e.post[0][3] != e.pre[0][3], "an oblique impact changes ẏ");
    assert_eq!(run.status, Some(1));
}

#[test]
fn two_quads_two_balls_simultaneous_impacts() {
    // The paper's two-by-two start: both balls hit their quads at once.
    let case = Case::new(
        "two-by-two",
        vec![hover_quad(-1.5), hover_quad(0.0)],
        vec![
            Ball::at([-1.5, 1.0, 0.0, 0.0], [0.0, 1.0]),
            Ball::at([0.0, 1.0, 0.0, 0.0], [1.5, 1.0]),
        ],
        0.6,
    );
    let run = simulate(&case);
    let seen = check(&case, &run);
    let impacts = seen.events.iter().filter(|e| e.kind == "quad-ball").count();
    assert_eq!(impacts, 2, "{:?}", seen.events);
}

#[test]
fn thrown_ball_ends_inside_its_goal_box() {
    // Far from the quad, free flight for T = 0.8 s; the goal is where
    // ballistic flight puts it, the velocity box around its final velocity.
    let t_end = 0.8;
    let start = [0.0, 1.0, 1.0, 4.0];
    let goal = [
        start[0] + start[2] * t_end,
        start[1] + start[3] * t_end - 0.5 * G * t_end * t_end,
    ];
    let mut ball = Ball::at(start, goal);
    ball.goal_velocity = Some([start[2], start[3] - G * t_end]);
    let case = Case::new("thrown", vec![hover_quad(-2.0)], vec![ball], t_end);
    let run = simulate(&case);
    let seen = check(&case, &run);
    assert!(seen.achieved, "{:?}", run.doc["simulation"]["failure"]);
    assert_eq!(run.status, Some(0));
    assert!(seen.events.is_empty());
    assert_eq!(seen.t.last().copied(), Some(t_end));
    let err = num(&run.doc["simulation"]["ball_errors"][0]);
    assert!(err < 1e-9, "ball error {err}");
    assert!(run.stdout.contains("achieved: yes"), "{}", run.stdout);
}

#[test]
fn thrown_ball_outside_its_velocity_box_is_not_achieved() {
    let t_end = 0.8;
    let start = [0.0, 1.0, 1.0, 4.0];
    let goal = [
        start[0] + start[2] * t_end,
        start[1] + start[3] * t_end - 0.5 * G * t_end * t_end,
    ];
    let mut ball = Ball::at(start, goal);
    ball.goal_velocity = Some([1.0, 0.0]);
    let case = Case::new("thrown-fast", vec![hover_quad(-2.0)], vec![ball], t_end);
    let run = simulate(&case);
    let seen = check(&case, &run);
    assert!(!seen.achieved);
    let failure = run.doc["simulation"]["failure"].as_str().expect("failure");
    assert!(failure.contains("ball 0 ended with velocity"), "{failure}");
}

#[test]
fn ball_far_from_the_quad_falls_to_the_ground() {
    let case = Case::new(
        "ground",
        vec![hover_quad(-1.0)],
        vec![Ball::at([2.0, 1.0, 0.0, 0.0], [2.0, 1.0])],
        2.0,
    );
    let run = simulate(&case);
    let seen = check(&case, &run);
    assert!(!seen.achieved);
    assert_eq!(run.status, Some(1));
    assert_eq!(seen.events.len(), 1);
    let e = &seen.events[0];
    assert_eq!(e.kind, "ground");
    assert_eq!(e.bodies, [BodyRef::Ball(0)]);
    let t_hit = (2.0 * (1.0 - 0.05) / G).sqrt();
    assert!(
        (e.t - t_hit).abs() <= 1e-8,
        "t = {}, closed form {t_hit}",
        e.t
    );
    assert_eq!(seen.t.last().copied(), Some(e.t));
    assert!(seen.balls[0]
        .last()
        .is_some_and(|x| (x[1] - 0.05).abs() < 1e-8));
    let failure = run.doc["simulation"]["failure"].as_str().expect("failure");
    assert_eq!(
        failure,
        format!("ball 0 touched the ground at t = {t_hit:.3} s")
    );
}

#[test]
fn paper_single_ball_under_hover() {
    // The repository's scenario (physics.md defaults): the ball bounces off
    // the quad, which is knocked down at constant speed and hits the floor.
    let case = Case::new(
        "paper-single-ball",
        vec![hover_quad(-1.5)],
        vec![Ball::at([-1.5, 1.0, 0.0, 0.0], [1.5, 1.0])],
        2.0,
    );
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper-single-ball.toml");
    let run = simulate_file(&case, &path);
    let seen = check(&case, &run);
    let kinds: Vec<&str> = seen.events.iter().map(|e| e.kind.as_str()).collect();
    assert_eq!(kinds, ["quad-ball", "ground"]);
    assert_eq!(seen.events[1].bodies, [BodyRef::Quad(0)]);
}

// ----- bad input -----------------------------------------------------------------

fn assert_bad_input(output: &Output, out: &Path, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    for needle in needles {
        assert!(stderr.contains(needle), "{needle:?} missing: {stderr}");
    }
    assert!(!out.exists(), "{} was created", out.display());
}

#[test]
fn bad_scenario_exits_2_and_writes_nothing() {
    let dir = scratch_dir("bad");
    let path = dir.join("bad.toml");
    let case = Case::new(
        "bad",
        vec![hover_quad(0.0)],
        vec![Ball::at([0.0, 1.0, 0.0, 0.0], [1.0, 1.0])],
        1.0,
    );
    std::fs::write(&path, format!("speed = 3\n{}", case.toml())).expect("write");
    let out = dir.join("out");
    let output = volley(&[
        "simulate",
        path.to_str().expect("utf-8"),
        "--duration",
        "1",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert_bad_input(&output, &out, &["bad.toml", "speed"]);
    // A ball starting inside the quad.
    let overlap = Case::new(
        "overlap",
        vec![hover_quad(0.0)],
        vec![Ball::at([0.0, 0.42, 0.0, 0.0], [1.0, 1.0])],
        1.0,
    );
    std::fs::write(&path, overlap.toml()).expect("write");
    let output = volley(&[
        "simulate",
        path.to_str().expect("utf-8"),
        "--duration",
        "1",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert_bad_input(&output, &out, &["bad.toml", "overlap"]);
    let missing = dir.join("missing.toml");
    let output = volley(&[
        "simulate",
        missing.to_str().expect("utf-8"),
        "--duration",
        "1",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert_bad_input(&output, &out, &["missing.toml"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_duration_exits_2_and_writes_nothing() {
    let dir = scratch_dir("duration");
    let path = dir.join("ok.toml");
    let case = Case::new(
        "ok",
        vec![hover_quad(0.0)],
        vec![Ball::at([0.0, 1.0, 0.0, 0.0], [1.0, 1.0])],
        1.0,
    );
    std::fs::write(&path, case.toml()).expect("write");
    let out = dir.join("out");
    for (value, shown) in [
        ("-1", "-1"),
        ("0", "0"),
        ("nan", "NaN"),
        ("inf", "inf"),
        ("3600.5", "3600.5"),
        ("abc", "abc"),
    ] {
        let output = volley(&[
            "simulate",
            path.to_str().expect("utf-8"),
            "--duration",
            value,
            "--out",
            out.to_str().expect("utf-8"),
        ]);
        assert_bad_input(&output, &out, &["--duration", shown]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

// ----- the checker itself ------------------------------------------------------

fn bump(v: &mut Value, dx: f64) {
    *v = Value::from(num(v) + dx);
}

#[test]
fn the_checker_rejects_corrupted_documents() {
    let case = Case::new(
        "corrupt",
        vec![hover_quad(0.0)],
        vec![Ball::at([0.1, 1.0, 0.0, 0.0], [3.0, 1.0])],
        0.5,
    );
    let run = simulate(&case);
    let seen = check(&case, &run);
    assert_eq!(seen.events.len(), 1, "{:?}", seen.events);
    type Corruption = fn(&mut Value);
    let corruptions: [(&str, Corruption); 10] = [
        ("a ball 1e-7 m off its parabola", |d| {
            bump(&mut d["simulation"]["balls"][0][10][1], 1e-7)
        }),
        ("a quad 1e-5 m off its dynamics after the impact", |d| {
            bump(&mut d["simulation"]["quads"][0][90][0], 1e-5)
        }),
        ("a post-impact velocity 1e-6 off", |d| {
            bump(&mut d["simulation"]["events"][0]["post"][1][3], 1e-6)
        }),
        ("a post-impact spin 1e-6 off", |d| {
            bump(&mut d["simulation"]["events"][0]["post"][0][5], 1e-6)
        }),
        ("an impact 1 µm away from contact", |d| {
            bump(&mut d["simulation"]["events"][0]["pre"][1][1], 1e-6)
        }),
        ("a reported distance of 1e-6 m", |d| {
            d["simulation"]["events"][0]["distance"] = Value::from(1e-6)
        }),
        ("an input above thrust_max", |d| {
            d["simulation"]["inputs"][0][3][0] = Value::from(7.0)
        }),
        ("achieved flipped", |d| {
            d["simulation"]["achieved"] = Value::from(true)
        }),
        ("a ball error 1e-6 off", |d| {
            bump(&mut d["simulation"]["ball_errors"][0], 1e-6)
        }),
        ("a NaN written as null", |d| {
            d["simulation"]["balls"][0][5][2] = Value::Null
        }),
    ];
    for (what, corrupt) in corruptions {
        let mut doc = run.doc.clone();
        corrupt(&mut doc);
        let bad = Run {
            status: run.status,
            stdout: run.stdout.clone(),
            stderr: run.stderr.clone(),
            doc,
        };
        let caught = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| check(&case, &bad)));
        assert!(caught.is_err(), "the checker missed {what}");
    }
}

// ----- harder contacts -----------------------------------------------------------

#[test]
fn fast_ball_does_not_tunnel_through_the_quad() {
    // 100 m/s (the fastest a scenario may give): 0.5 m per 5 ms step, far
    // more than quad + ball (15 cm).
    let case = Case::new(
        "fast",
        vec![hover_quad(0.0)],
        vec![Ball::at([0.0, 3.0, 0.0, -100.0], [3.0, 1.0])],
        0.05,
    );
    let run = simulate(&case);
    let seen = check(&case, &run);
    assert_eq!(
        seen.events.first().map(|e| e.kind.as_str()),
        Some("quad-ball"),
        "{:?}",
        seen.events
    );
}

#[test]
fn ball_hits_the_side_of_the_quad() {
    let case = Case::new(
        "side",
        vec![hover_quad(0.0)],
        vec![Ball::at([-1.0, 0.5, 5.0, 0.0], [3.0, 1.0])],
        0.3,
    );
    let run = simulate(&case);
    let seen = check(&case, &run);
    let e = seen.events.first().expect("an impact");
    assert_eq!(e.kind, "quad-ball");
    assert!(e.post[1][2] < 0.0, "the ball bounces back: {:?}", e.post[1]);
}

#[test]
fn ball_hits_the_quad_from_below() {
    let case = Case::new(
        "below",
        vec![hover_quad(0.0)],
        vec![Ball::at([0.05, 0.1, 0.0, 3.0], [3.0, 1.0])],
        1.0,
    );
    let run = simulate(&case);
    let seen = check(&case, &run);
    let kinds: Vec<&str> = seen.events.iter().map(|e| e.kind.as_str()).collect();
    assert_eq!(kinds.first(), Some(&"quad-ball"), "{kinds:?}");
    assert_eq!(kinds.last(), Some(&"ground"), "{kinds:?}");
}

#[test]
fn ball_grazes_a_corner() {
    // The ball's centre 0.049 m beyond the quad's right edge: a corner hit.
    let case = Case::new(
        "corner",
        vec![hover_quad(0.0)],
        vec![Ball::at([0.299, 1.0, 0.0, 0.0], [3.0, 1.0])],
        0.5,
    );
    let run = simulate(&case);
    let seen = check(&case, &run);
    let e = seen.events.first().expect("an impact");
    assert_eq!(e.kind, "quad-ball");
    assert!(e.post[1][2] > 0.0, "knocked outwards: {:?}", e.post[1]);
}

/// Two quads flying at each other at `speed` from x = ∓1 (the left one
/// spinning at `spin` rad/s); without spin they touch after `1.5 / (2 speed)` s.
fn quads_colliding(name: &'static str, speed: f64, spin: f64) -> Case {
    let mut left = hover_quad(-1.0);
    left.start[3] = speed;
    left.start[5] = spin;
    let mut right = hover_quad(1.0);
    right.start[3] = -speed;
    Case::new(
        name,
        vec![left, right],
        vec![Ball::at([3.0, 19.0, 0.0, 0.0], [3.0, 19.0])],
        2.0,
    )
}

#[test]
fn quads_that_touch_end_the_run() {
    // A slow spin tilts the left quad: a corner meets the right quad's face.
    let case = quads_colliding("quad-quad", 0.9, 0.05);
    let run = simulate(&case);
    let seen = check(&case, &run);
    let kinds: Vec<&str> = seen.events.iter().map(|e| e.kind.as_str()).collect();
    assert_eq!(kinds, ["quad-quad"]);
    let e = &seen.events[0];
    assert!(e.t > 0.8 && e.t < 0.9, "t = {}", e.t);
    let failure = run.doc["simulation"]["failure"].as_str().expect("failure");
    assert_eq!(
        failure,
        format!("quad 0 and quad 1 touched at t = {:.3} s", e.t)
    );
}

/// Pins a sim bug: two translating quads side by side. Event isolation
/// lands exactly on distance 0 (the witness is linear in time), where
/// `geometry::quad_quad` falls back to the normal (0, 1): the relative
/// normal velocity is then 0, the forced contact is not "approaching" and
/// is dropped, and later substeps skip the pair as "touching". The contact
/// is only applied at the next control sample: t = 0.835 s instead of
/// 1.5 / 1.8 = 0.8333 s, 3 mm deep.
#[test]
fn regression_quad_quad_contact_at_exact_zero_distance_is_applied_late() {
    let case = quads_colliding("quad-quad-late", 0.9, 0.0);
    let run = simulate(&case);
    let seen = check(&case, &run);
    let t_touch = 1.5 / 1.8;
    assert!(
        (seen.events[0].t - t_touch).abs() <= 1e-8,
        "t = {}",
        seen.events[0].t
    );
}

/// Pins a sim bug: when a run-ending contact falls exactly on a sample time
/// (here t = 0.75 s = sample 150), the contact is found at the start of the
/// next period, and `advance_to` recorded a second final sample at the same
/// time: `t` ended `[.., 0.745, 0.75, 0.75]` (not strictly increasing).
#[test]
fn regression_duplicate_final_sample_at_a_grid_time_contact() {
    let case = quads_colliding("quad-quad-on-grid", 1.0, 0.0);
    let run = simulate(&case);
    let seen = check(&case, &run);
    assert_eq!(seen.events.len(), 1);
}
