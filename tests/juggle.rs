//! `volley juggle` end to end: juggle.json as plan-format.md specifies it,
//! every apex inside its station recomputed from each impact's
//! `ball_post`, the plots beside it, and bad input refused.
//! These run the optimizer: use `--release`.

use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_volley")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("volley-juggle-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Eight seconds of the one-quad, one-ball scenario in the world as given:
/// completed, about one impact per 0.73 s bounce, every apex in the station
/// (0, 1.3) ± 0.15 from `ball_post`, the document's counts consistent, and
/// the replay and strobe written.
#[test]
fn juggle_writes_its_document_and_holds() {
    let out = tmp("nominal").join("out");
    let o = Command::new(bin())
        .args([
            "juggle",
            "scenarios/juggle-one-quad-one-ball.toml",
            "--duration",
            "8",
            "--nominal",
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("juggle.json")).expect("written"))
            .expect("json");
    assert_eq!(doc["format"], "volley-juggle/1");
    assert_eq!(doc["scenario"], "juggle-one-quad-one-ball");
    assert_eq!(doc["duration"], 8.0);
    assert_eq!(doc["held"], 8.0);
    assert_eq!(doc["completed"], true);
    assert!(doc["failure"].is_null());
    let impacts = doc["impacts"].as_array().expect("impacts");
    assert!(impacts.len() >= 10, "{} impacts", impacts.len());
    assert_eq!(
        doc["impacts_per_ball"][0].as_u64(),
        Some(impacts.len() as u64)
    );
    let g = 9.81;
    for m in impacts {
        let p: Vec<f64> = m["ball_post"]
            .as_array()
            .expect("post")
            .iter()
            .filter_map(Value::as_f64)
            .collect();
        let t = p[3] / g;
        let (x, y) = (p[0] + p[2] * t, p[1] + p[3] * t - 0.5 * g * t * t);
        assert!(
            x.abs() <= 0.15 && (y - 1.3).abs() <= 0.15,
            "apex ({x}, {y}) of {m}"
        );
        let a = m["apex"].as_array().expect("apex");
        assert!((a[0].as_f64().unwrap_or(f64::NAN) - x).abs() < 1e-9);
        assert!((a[1].as_f64().unwrap_or(f64::NAN) - y).abs() < 1e-9);
    }
    let r = &doc["replans"];
    assert!(r["count"].as_u64().unwrap_or(0) >= impacts.len() as u64);
    let (median, p95, max) = (
        r["median_s"].as_f64(),
        r["p95_s"].as_f64(),
        r["max_s"].as_f64(),
    );
    assert!(median <= p95 && p95 <= max, "{r}");
    let ground = doc["simulation"]["events"]
        .as_array()
        .expect("events")
        .iter()
        .filter(|e| e["kind"] == "ground")
        .count();
    assert_eq!(ground, 0);
    for f in ["replay.html", "strobe.svg"] {
        assert!(out.join(f).exists(), "{f}");
    }
    assert!(
        stdout.starts_with("juggle-one-quad-one-ball: held 8.00 of 8 s"),
        "{stdout}"
    );
}

/// A bad duration is refused with exit 2 and nothing written.
#[test]
fn juggle_refuses_what_it_cannot_run() {
    let dir = tmp("bad");
    let run = |args: &[&str]| {
        let out = dir.join("out");
        let o = Command::new(bin())
            .args(args)
            .arg("--out")
            .arg(&out)
            .output()
            .expect("runs");
        assert_eq!(o.status.code(), Some(2));
        assert!(!out.exists(), "nothing written");
        String::from_utf8_lossy(&o.stderr).trim_end().to_owned()
    };
    let e = run(&[
        "juggle",
        "scenarios/juggle-one-quad-one-ball.toml",
        "--duration",
        "0",
    ]);
    assert_eq!(
        e,
        "error: --duration = 0.0: expected a finite time > 0 and <= 3600 s"
    );
}
