//! The replay and the figures in a real headless browser (Debian's
//! `chromium`; `VOLLEY_BROWSER` names another): no console errors, the time
//! readout at `#t=0.8`, the positions drawn at that frame against
//! `plan.json`, the controls (frame-step keys, the time bar, resizing, loop
//! playback, the address), the canvas at the screen's pixel density, and
//! every SVG parsing.
//!
//! Without a browser the tests say so and pass, unless
//! `VOLLEY_REQUIRE_BROWSER=1` (as `.ci/run` sets, after installing
//! `chromium`), where a missing browser fails them.
//!
//! NOTE: the fixture runs the optimizer and the closed loop on the paper's
//! two-by-two task; run in release mode (`cargo test --release -p volley
//! --test replay_browser`). The pages and a screenshot are left in
//! `target/tmp/replay-browser/`.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use serde_json::Value;
use volley::plots::{write_plots, PlotInput, PLOT_FILES};

/// The browser, if there is one.
fn browser() -> Option<PathBuf> {
    if let Some(b) = std::env::var_os("VOLLEY_BROWSER").filter(|b| !b.is_empty()) {
        return Some(PathBuf::from(b));
    }
    let path = std::env::var_os("PATH")?;
    [
        "chromium",
        "chromium-browser",
        "google-chrome",
        "google-chrome-stable",
    ]
    .iter()
    .flat_map(|name| std::env::split_paths(&path).map(move |dir| dir.join(name)))
    .find(|p| p.is_file())
}

/// The browser, or `None` after saying why the test is skipped (a failure
/// when `VOLLEY_REQUIRE_BROWSER` is set).
fn browser_or_skip(test: &str) -> Option<PathBuf> {
    let found = browser();
    if found.is_none() {
        let required =
            std::env::var("VOLLEY_REQUIRE_BROWSER").is_ok_and(|v| !v.is_empty() && v != "0");
        assert!(
            !required,
            "{test}: VOLLEY_REQUIRE_BROWSER is set but no chromium was found (install Debian's \
             `chromium`, or name a browser in VOLLEY_BROWSER)"
        );
        eprintln!(
            "SKIPPED {test}: no headless browser (install Debian's `chromium`, or set VOLLEY_BROWSER)"
        );
    }
    found
}

/// The paper two-by-two run's plan.json and plots, written once.
fn fixture() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper-two-by-two.toml");
        let s = volley::scenario::load(&path).expect("the scenario loads");
        let seq = s.sequence.clone().expect("a fixed sequence");
        let run = volley::plan::run_fixed(
            &s,
            &seq,
            &trajopt::IpoptSettings::default(),
            false,
            Instant::now(),
        )
        .expect("the NLP and the closed loop run");
        assert!(run.run.is_some(), "a closed-loop run");
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("replay-browser");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("the directory");
        volley::output::write_json(&dir.join("plan.json"), &run.doc).expect("plan.json");
        write_plots(&PlotInput::of_fixed(&s.task, &run), &dir).expect("the plots");
        dir
    })
}

fn plan_json() -> Value {
    let text = std::fs::read_to_string(fixture().join("plan.json")).expect("plan.json");
    serde_json::from_str(&text).expect("plan.json parses")
}

/// What a browser run printed.
struct Output {
    stdout: String,
    stderr: String,
}

impl Output {
    /// The page's console messages (Chromium logs them to stderr).
    fn console(&self) -> Vec<&str> {
        self.stderr
            .lines()
            .filter(|l| l.contains(":CONSOLE"))
            .collect()
    }
}

/// Runs the headless browser on `url` with `args`, one at a time (2 cores),
/// within a minute.
fn chromium(exe: &Path, args: &[&str], url: &str) -> Output {
    static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    static RUNS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = RUNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let work = fixture().join(format!("browser-{n}"));
    std::fs::create_dir_all(&work).expect("a browser directory");
    let (out, err) = (work.join("stdout"), work.join("stderr"));
    let file = |p: &Path| std::fs::File::create(p).expect("an output file");
    let mut child = Command::new(exe)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--no-default-browser-check",
            "--hide-scrollbars",
            "--enable-logging=stderr",
            "--v=0",
        ])
        .arg(format!(
            "--user-data-dir={}",
            work.join("profile").display()
        ))
        .args(args)
        .arg(url)
        .stdin(Stdio::null())
        .stdout(file(&out))
        .stderr(file(&err))
        .spawn()
        .unwrap_or_else(|e| panic!("{}: cannot start: {e}", exe.display()));
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        match child.try_wait().expect("the browser's status") {
            Some(_) => break,
            None if Instant::now() > deadline => {
                let _ = child.kill();
                let _ = child.wait();
                panic!("{}: did not finish within 60 s on {url}", exe.display());
            }
            None => std::thread::sleep(Duration::from_millis(50)),
        }
    }
    let read = |p: &Path| std::fs::read_to_string(p).unwrap_or_default();
    Output {
        stdout: read(&out),
        stderr: read(&err),
    }
}

fn file_url(path: &Path, hash: &str) -> String {
    format!("file://{}{hash}", path.display())
}

/// The text of the element `<tag id="id" …>` in a dumped DOM.
fn element_text(dom: &str, tag: &str, id: &str) -> String {
    let open = format!("<{tag} id=\"{id}\"");
    let start = dom
        .find(&open)
        .unwrap_or_else(|| panic!("no <{tag} id={id}> in the DOM"));
    let body = &dom[start..];
    let gt = body.find('>').expect("the end of the tag") + 1;
    let end = body.find(&format!("</{tag}>")).expect("the closing tag");
    body[gt..end]
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&amp;", "&")
}

/// The simulated state of body `k` of `kind` at `t`, from plan.json,
/// linear between samples as the page draws it.
fn simulated(plan: &Value, kind: &str, k: usize, t: f64) -> Vec<f64> {
    let sim = &plan["simulation"];
    let times: Vec<f64> = sim["t"]
        .as_array()
        .expect("t")
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    let i = times.partition_point(|&s| s <= t).saturating_sub(1);
    let j = (i + 1).min(times.len() - 1);
    let s = if times[j] > times[i] {
        ((t - times[i]) / (times[j] - times[i])).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let at = |n: usize| -> Vec<f64> {
        sim[kind][k][n]
            .as_array()
            .expect("a state")
            .iter()
            .filter_map(Value::as_f64)
            .collect()
    };
    let (a, b) = (at(i), at(j));
    a.iter().zip(&b).map(|(a, b)| a + s * (b - a)).collect()
}

#[test]
fn the_replay_at_t_0_8_shows_its_time_and_draws_the_plan_json_positions() {
    let Some(exe) = browser_or_skip("the_replay_at_t_0_8") else {
        return;
    };
    let page = fixture().join("replay.html");
    let out = chromium(
        &exe,
        &[
            "--window-size=1200,900",
            "--virtual-time-budget=3000",
            "--dump-dom",
        ],
        &file_url(&page, "#t=0.8"),
    );
    let dom = &out.stdout;
    assert!(
        out.console().is_empty(),
        "console messages: {:?}",
        out.console()
    );
    assert_eq!(
        element_text(dom, "pre", "errors"),
        "",
        "errors recorded by the page"
    );
    let plan = plan_json();
    let times = plan["simulation"]["t"].as_array().expect("t");
    let t1 = times.last().and_then(Value::as_f64).expect("the end");
    assert_eq!(
        element_text(dom, "span", "time"),
        format!("t = 0.800 s / {t1:.3} s"),
        "the time readout"
    );
    let drawn: Value =
        serde_json::from_str(&element_text(dom, "pre", "drawn")).expect("drawn JSON");
    assert_eq!(drawn["t"], 0.8);
    let scale = drawn["scale"].as_f64().expect("scale");
    let quads = drawn["quads"].as_array().expect("quads");
    let balls = drawn["balls"].as_array().expect("balls");
    assert_eq!(quads.len(), 2);
    assert_eq!(balls.len(), 2);
    assert_eq!(
        drawn["ghosts"].as_array().map(Vec::len),
        Some(2),
        "a planned quad each"
    );
    let mut bodies = Vec::new();
    for (kind, list, n) in [("quads", quads, 3), ("balls", balls, 2)] {
        for (k, b) in list.iter().enumerate() {
            let want = simulated(&plan, kind, k, 0.8);
            let got = [b["x"].as_f64(), b["y"].as_f64(), b["theta"].as_f64()];
            for c in 0..n {
                let g = got[c].expect("a drawn number");
                assert!(
                    (g - want[c]).abs() < 1e-6,
                    "{kind}[{k}][{c}]: drawn {g}, plan.json {}",
                    want[c]
                );
            }
            bodies.push((
                b["x"].as_f64(),
                b["y"].as_f64(),
                b["px"].as_f64(),
                b["py"].as_f64(),
            ));
        }
    }
    // Drawn to scale: pixel offsets between bodies are the metres' times
    // the scale (y up).
    let (x0, y0, px0, py0) = bodies[0];
    for &(x, y, px, py) in &bodies[1..] {
        let dx = (x.expect("x") - x0.expect("x")) * scale;
        let dy = (y.expect("y") - y0.expect("y")) * scale;
        assert!((px.expect("px") - px0.expect("px") - dx).abs() < 1e-6);
        assert!((py.expect("py") - py0.expect("py") + dy).abs() < 1e-6);
    }
}

#[test]
fn the_replay_controls_work_at_twice_the_pixel_density() {
    let Some(exe) = browser_or_skip("the_replay_controls") else {
        return;
    };
    let page = std::fs::read_to_string(fixture().join("replay.html")).expect("the page");
    let driver = include_str!("support/replay_driver.js");
    let driven = page.replace(
        "</body>",
        &format!("<script>\n{driver}\n</script>\n</body>"),
    );
    let path = fixture().join("replay-driven.html");
    std::fs::write(&path, driven).expect("the driven page");
    let out = chromium(
        &exe,
        &[
            "--window-size=1000,800",
            "--force-device-scale-factor=2",
            "--virtual-time-budget=6000",
            "--dump-dom",
        ],
        &file_url(&path, "#t=0.8"),
    );
    assert!(
        out.console().is_empty(),
        "console messages: {:?}",
        out.console()
    );
    let r: Value = serde_json::from_str(&element_text(&out.stdout, "pre", "driver"))
        .expect("the driver's JSON");
    assert!(
        r.get("failure").is_none(),
        "the driver failed: {}",
        r["failure"]
    );
    assert_eq!(
        r["errors"],
        serde_json::json!([]),
        "errors recorded by the page"
    );
    let num = |v: &Value| v.as_f64().unwrap_or_else(|| panic!("a number, not {v}"));
    // Crisp: the canvas's backing store is the screen's pixels.
    assert_eq!(num(&r["dpr"]), 2.0);
    assert_eq!(num(&r["backing"][0]), 2.0 * num(&r["css"][0]), "{r}");
    assert_eq!(num(&r["backing"][1]), 2.0 * num(&r["css"][1]), "{r}");
    // It opens paused at #t=0.8; → is one control period, shift+← ten.
    let dt = num(&r["dt"]);
    assert_eq!(dt, 0.005, "the paper task's 200 Hz control period");
    assert_eq!(r["start"]["playing"], false);
    assert!((num(&r["right"]["t"]) - (0.8 + dt)).abs() < 1e-9, "{r}");
    assert_eq!(r["right"]["hash"], "#t=0.805");
    assert!((num(&r["shiftLeft"]["t"]) - (0.8 + dt - 10.0 * dt)).abs() < 1e-9);
    assert_eq!(r["shiftLeft"]["hash"], "#t=0.755");
    // Scrubbing sets the address.
    assert_eq!(r["scrub"]["hash"], "#t=1.200");
    // A narrower window: the canvas follows, still at twice the density.
    assert_eq!(num(&r["resized"][2]), 640.0);
    assert_eq!(num(&r["resized"][0]), 1280.0);
    // Loop playback from 50 ms before the end wraps to the start and plays on.
    let t1 = num(&r["t1"]);
    assert_eq!(r["looped"]["playing"], true);
    assert!(num(&r["looped"]["t"]) < t1 - 0.1, "looped: {}", r["looped"]);
    // Pausing puts the time in the address.
    let paused = num(&r["paused"]["t"]);
    assert_eq!(r["paused"]["hash"], format!("#t={paused:.3}"));
    // The time bar's ticks: every impact and every re-plan.
    let plan = plan_json();
    let impacts = plan["simulation"]["events"]
        .as_array()
        .expect("events")
        .iter()
        .filter(|e| e["kind"] == "quad-ball")
        .count();
    let replans = plan["simulation"]["replans"].as_array().map_or(0, Vec::len);
    assert_eq!(num(&r["ticks"]) as usize, impacts + replans);
    assert!(num(&r["legend"]) >= 6.0, "a legend");
}

/// The PNG's width and height, from its IHDR chunk.
fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "a PNG");
    let be = |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    (be(16), be(20))
}

#[test]
fn a_screenshot_of_the_replay_is_at_the_screen_density() {
    let Some(exe) = browser_or_skip("a_screenshot_of_the_replay") else {
        return;
    };
    let page = fixture().join("replay.html");
    let png = fixture().join("replay-t0.8@2x.png");
    let out = chromium(
        &exe,
        &[
            "--window-size=1100,800",
            "--force-device-scale-factor=2",
            "--virtual-time-budget=3000",
            &format!("--screenshot={}", png.display()),
        ],
        &file_url(&page, "#t=0.8"),
    );
    assert!(
        out.console().is_empty(),
        "console messages: {:?}",
        out.console()
    );
    assert_eq!(png_size(&png), (2200, 1600));
}

#[test]
fn every_svg_parses_in_the_browser() {
    let Some(exe) = browser_or_skip("every_svg_parses_in_the_browser") else {
        return;
    };
    for name in PLOT_FILES.iter().filter(|f| f.ends_with(".svg")) {
        let out = chromium(&exe, &["--dump-dom"], &file_url(&fixture().join(name), ""));
        assert!(out.stdout.contains("<svg"), "{name}: no SVG in the DOM");
        assert!(
            !out.stdout.contains("parsererror") && !out.stdout.contains("following errors"),
            "{name}: the browser reports a parse error"
        );
        assert!(out.console().is_empty(), "{name}: {:?}", out.console());
    }
}
