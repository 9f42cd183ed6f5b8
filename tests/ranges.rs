//! Every accepted input ends, within its time limit, with finite outputs:
//! scenarios drawn across the whole accepted ranges of the format (their
//! extremes included) go through `check`, a short `simulate` and a `plan`
//! with a small budget. `check` exits 0 or 2 (naming the file); a scenario
//! it loaded must then run to exit 0 or 1 in time, with its document
//! written, complete JSON with finite numbers and no temporary file left
//! beside it.
//! These run the optimizer: use `--release`.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A small seeded generator (SplitMix64): the same draws on every machine.
struct Draws(u64);

impl Draws {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// In `[lo, hi]`, log-uniform (both > 0), one time in five an end.
    fn magnitude(&mut self, lo: f64, hi: f64) -> f64 {
        match self.next() % 10 {
            0 => lo,
            1 => hi,
            _ => (lo.ln() + self.unit() * (hi.ln() - lo.ln())).exp(),
        }
    }

    /// In `[-m, m]`, one time in five an end.
    fn signed(&mut self, m: f64) -> f64 {
        match self.next() % 10 {
            0 => -m,
            1 => m,
            _ => (2.0 * self.unit() - 1.0) * m,
        }
    }

    fn pick(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// A scenario of `quads` quads and `balls` balls with every number drawn
/// across its range; bodies are laid out apart so that most draws load.
fn scenario(d: &mut Draws, name: &str, quads: usize, balls: usize, with_sequence: bool) -> String {
    let g = d.magnitude(1e-3, 100.0);
    let ground = d.signed(1e3);
    let hw = d.magnitude(1e-3, 10.0);
    let hh = d.magnitude(1e-3, 10.0);
    let radius = d.magnitude(1e-3, 10.0);
    let spacing = 2.0 * hw + 2.0 * radius + 1.0;
    let mut t = format!("name = \"{name}\"\n[world]\ngravity = {g:e}\nground = {ground:e}\n");
    t += &format!(
        "[quad_defaults]\nmass = {:e}\ninertia = {:e}\narm = {:e}\nhalf_width = {hw:e}\nhalf_height = {hh:e}\nthrust_max = {:e}\npitch_max = {:e}\n",
        d.magnitude(1e-3, 1e3),
        d.magnitude(1e-6, 1e3),
        d.magnitude(1e-3, 10.0),
        d.magnitude(1e-3, 1e3),
        d.magnitude(1e-3, 1.57),
    );
    t += &format!(
        "[ball_defaults]\nmass = {:e}\nradius = {radius:e}\nrestitution = {:e}\n",
        d.magnitude(1e-3, 1e3),
        d.magnitude(1e-3, 1.0),
    );
    let x0 = -((quads.max(balls) as f64) * spacing) / 2.0;
    for i in 0..quads {
        let x = (x0 + i as f64 * spacing).clamp(-1e3, 1e3);
        let y = (ground + hw + hh + 1.0 + d.unit() * 5.0).min(1e3);
        t += &format!(
            "[[quads]]\nstart = [{x:e}, {y:e}, {:e}, {:e}, {:e}, {:e}]\n",
            d.signed(0.5),
            d.signed(100.0),
            d.signed(100.0),
            d.signed(100.0),
        );
    }
    for j in 0..balls {
        let x = (x0 + j as f64 * spacing).clamp(-1e3, 1e3);
        let y = (ground + 2.0 * (hw + hh + radius) + 3.0 + d.unit() * 10.0).min(1e3);
        t += &format!(
            "[[balls]]\nstart = [{x:e}, {y:e}, {:e}, {:e}]\ngoal = [{:e}, {:e}]\ntolerance = {:e}\n",
            d.signed(100.0),
            d.signed(100.0),
            d.signed(1e3),
            (ground + radius + 0.1 + d.unit() * 20.0).min(1e3),
            d.magnitude(1e-3, 1e3),
        );
    }
    let duration = d.magnitude(0.05, 600.0);
    let rate = d.magnitude(1.0, (1e5 / duration).min(1e5));
    let bodies = quads + balls;
    let knots = 2 + d.pick(1280 / bodies - 1);
    let h_max = (duration / knots as f64 * (1.0 + d.unit())).clamp(1e-4, 10.0);
    let h_min = (duration / knots as f64 * 0.2).clamp(1e-4, h_max);
    t += &format!("[task]\nduration_max = {duration:e}\n");
    t += &format!(
        "[plan]\nknots = {knots}\nh_min = {h_min:e}\nh_max = {h_max:e}\ncontrol_rate = {rate:e}\ntime_limit = 5.0\ncontact = \"center\"\n"
    );
    if with_sequence && knots > 2 {
        let n = 1 + d.pick(3);
        let mut items = Vec::new();
        for m in 0..n {
            let knot = 1 + (m + 1) * (knots - 2) / (n + 1);
            items.push(format!(
                "{{ quad = {}, ball = {}, knot = {knot} }}",
                d.pick(quads),
                m % balls
            ));
        }
        items.dedup();
        t += &format!("[sequence]\nimpacts = [{}]\n", items.join(", "));
    }
    t
}

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("volley-ranges-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// Runs volley with `args`; fails the test if it runs past `limit`.
fn run(args: &[&str], limit: Duration) -> (i32, String, Duration) {
    let started = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_volley"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("volley runs");
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            let mut err = String::new();
            if let Some(mut e) = child.stderr.take() {
                use std::io::Read as _;
                let _ = e.read_to_string(&mut err);
            }
            return (status.code().unwrap_or(-1), err, started.elapsed());
        }
        if started.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("volley {args:?} ran past {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The outputs in `dir`: the run's document `document` is there, every
/// JSON file is complete (parsed), and no temporary file is left.
fn check_outputs(dir: &Path, what: &str, document: &str) {
    assert!(
        dir.join(document).is_file(),
        "{what}: {document} was not written in {}",
        dir.display()
    );
    let entries = std::fs::read_dir(dir).expect("the output folder exists");
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().to_string();
        assert!(!name.ends_with(".tmp"), "{what}: {name} left behind");
        if name.ends_with(".json") {
            let text = std::fs::read_to_string(entry.path()).expect("readable");
            let v: serde_json::Value = serde_json::from_str(&text)
                .unwrap_or_else(|e| panic!("{what}: {name} is not complete JSON: {e}"));
            // serde_json cannot hold NaN or infinities: a number that parsed is finite.
            assert!(v.is_object(), "{what}: {name}");
        }
    }
}

fn exercise(seed: u64, cases: usize, plan: bool) {
    let mut d = Draws(seed);
    let (mut loaded, mut refused) = (0, 0);
    for k in 0..cases {
        let (quads, balls) = (1 + d.pick(2), 1 + d.pick(2));
        let dir = scratch(&format!("{seed}-{k}"));
        let path = dir.join("s.toml");
        std::fs::write(
            &path,
            scenario(&mut d, &format!("r{k}"), quads, balls, plan),
        )
        .expect("write");
        let p = path.to_str().expect("utf-8 path");
        let (code, err, _) = run(&["check", p], Duration::from_secs(10));
        assert!(matches!(code, 0 | 2), "check exit {code}: {err}");
        if code == 2 {
            // A start that does not fit (bodies overlapping, under the ground).
            assert!(err.contains("s.toml: "), "names the file: {err}");
            refused += 1;
            continue;
        }
        loaded += 1;
        let out = dir.join("sim");
        let o = out.to_str().expect("utf-8 path");
        let (code, err, _) = run(
            &["simulate", p, "--duration", "0.25", "--out", o],
            Duration::from_secs(60),
        );
        // The scenario loaded: 0 (achieved) or 1 (not), never bad input.
        assert!(matches!(code, 0 | 1), "simulate exit {code}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        check_outputs(&out, "simulate", "simulation.json");
        if plan {
            let out = dir.join("plan");
            let o = out.to_str().expect("utf-8 path");
            // time_limit = 5 s: the run ends by then, with a margin for the
            // last simulation step, the documents and the plots.
            let (code, err, took) = run(&["plan", p, "--out", o], Duration::from_secs(60));
            // The scenario loaded: 0 (achieved) or 1 (not, the document
            // still written), never bad input.
            assert!(matches!(code, 0 | 1), "plan exit {code}: {err}");
            assert!(!err.contains("panicked"), "{err}");
            assert!(took < Duration::from_secs(20), "plan took {took:?}");
            check_outputs(&out, "plan", "plan.json");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    eprintln!("seed {seed:#x}: {loaded} of {cases} draws loaded, {refused} refused");
    assert!(
        loaded >= cases / 3,
        "{loaded} of {cases} draws loaded ({refused} refused)"
    );
}

#[test]
fn drawn_scenarios_check_and_simulate_in_time_with_finite_outputs() {
    exercise(0x5eed_0001, 40, false);
}

#[test]
fn drawn_scenarios_plan_within_their_time_limit() {
    exercise(0x5eed_0002, 8, true);
}
