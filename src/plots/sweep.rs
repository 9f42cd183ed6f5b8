//! `sweep.svg`: for each grid key, per value, the success rate of the
//! finished tasks with its Wilson 95 % interval (left) and their median
//! seconds (right). Numeric values are placed on a numeric axis; others
//! (strings, booleans, scenario names) at 0, 1, … with the legend of the
//! positions in the axis title.

use control::robustness::wilson_lower_bound;

use super::axes::{extent, padded, Frame, Scale};
use super::style::{Rgb, Stroke, INK};
use super::svg::{text_width, Anchor, Marker, Svg};

/// One value of a grid key.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepPoint {
    /// The value as in task keys.
    pub label: String,
    /// The value, when it is a number.
    pub x: Option<f64>,
    /// Finished tasks with this value.
    pub tasks: usize,
    /// Of them, those achieved.
    pub achieved: usize,
    /// Their median wall time, s.
    pub median_seconds: Option<f64>,
}

/// One grid key (or `scenario`) and its values.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepPanel {
    /// `table.key`.
    pub key: String,
    /// Its values, in the manifest's order.
    pub points: Vec<SweepPoint>,
}

/// The Wilson 95 % interval of `k` successes in `n` (`(0, 1)` for `n = 0`).
pub fn wilson_interval(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let k = k.min(n);
    (wilson_lower_bound(k, n), 1.0 - wilson_lower_bound(n - k, n))
}

const PANEL_W: f64 = 340.0;
const PANEL_H: f64 = 200.0;
const LEFT: f64 = 70.0;
const GAP: f64 = 90.0;
const TOP: f64 = 56.0;
const ROW: f64 = PANEL_H + 110.0;
const BLUE: Rgb = Rgb(31, 119, 180);
const ORANGE: Rgb = Rgb(214, 110, 20);

/// The x positions of a panel's points and the axis title's legend.
fn positions(panel: &SweepPanel) -> (Vec<f64>, String) {
    if panel.points.iter().all(|p| p.x.is_some()) {
        let xs = panel.points.iter().filter_map(|p| p.x).collect();
        return (xs, panel.key.clone());
    }
    let legend: Vec<String> = panel
        .points
        .iter()
        .enumerate()
        .map(|(i, p)| format!("{i} = {}", p.label))
        .collect();
    let mut title = format!("{} ({})", panel.key, legend.join(", "));
    if title.chars().count() > 70 {
        title = format!("{}…)", title.chars().take(68).collect::<String>());
    }
    ((0..panel.points.len()).map(|i| i as f64).collect(), title)
}

/// The figure (`title`: the sweep's name).
pub fn sweep_svg(title: &str, panels: &[SweepPanel]) -> String {
    let width = LEFT + 2.0 * PANEL_W + GAP + 30.0;
    let height = TOP + ROW * panels.len().max(1) as f64;
    let mut svg = Svg::new(width, height);
    svg.text(
        (LEFT, 24.0),
        &format!("sweep {title}: success rate (Wilson 95 %) and median time per value"),
        14.0,
        Anchor::Start,
        INK,
    );
    if panels.is_empty() {
        svg.text((LEFT, 60.0), "no finished tasks", 12.0, Anchor::Start, INK);
    }
    for (row, panel) in panels.iter().enumerate() {
        let top = TOP + ROW * row as f64 + 20.0;
        let (xs, x_title) = positions(panel);
        let (lo, hi) = padded(extent(xs.iter().copied()), 0.08, 1.0);
        svg.open(&format!(
            r#"class="grid-key" data-key="{}""#,
            super::svg::escape(&panel.key)
        ));
        svg.text((LEFT, top - 8.0), &panel.key, 13.0, Anchor::Start, INK);
        // Success rate with its interval.
        let rate = Frame {
            x: Scale {
                lo,
                hi,
                a: LEFT,
                b: LEFT + PANEL_W,
            },
            y: Scale {
                lo: -0.05,
                hi: 1.05,
                a: top + PANEL_H,
                b: top,
            },
        };
        svg.open(&format!(r#"class="rate" {}"#, rate.data_attrs()));
        rate.axes(&mut svg, &x_title, "success rate", 6, 5);
        let bar = Stroke::solid(BLUE, 1.6);
        for (p, &x) in panel.points.iter().zip(&xs) {
            if p.tasks == 0 {
                continue;
            }
            let (l, u) = wilson_interval(p.achieved, p.tasks);
            svg.line(rate.px((x, l)), rate.px((x, u)), &bar, "interval");
            for v in [l, u] {
                let (px, py) = rate.px((x, v));
                svg.line((px - 4.0, py), (px + 4.0, py), &bar, "interval");
            }
            let c = rate.px((x, p.achieved as f64 / p.tasks as f64));
            svg.marker(Marker::Dot, c, BLUE, "rate");
            let label = format!("{}/{}", p.achieved, p.tasks);
            svg.label((c.0 + 6.0, c.1 - 6.0), &label, 10.0, INK);
        }
        svg.close();
        // Median seconds.
        let a = LEFT + PANEL_W + GAP;
        let medians: Vec<f64> = panel
            .points
            .iter()
            .filter_map(|p| p.median_seconds)
            .collect();
        let top_s = extent(medians.iter().copied()).map_or(1.0, |(_, m)| m);
        let (_, s_hi) = padded(Some((0.0, top_s.max(1e-3))), 0.05, 1e-3);
        let secs = Frame {
            x: Scale {
                lo,
                hi,
                a,
                b: a + PANEL_W,
            },
            y: Scale {
                lo: 0.0,
                hi: s_hi,
                a: top + PANEL_H,
                b: top,
            },
        };
        svg.open(&format!(r#"class="seconds" {}"#, secs.data_attrs()));
        secs.axes(&mut svg, &x_title, "median time, s", 6, 5);
        let pts: Vec<(f64, f64)> = panel
            .points
            .iter()
            .zip(&xs)
            .map(|(p, &x)| (x, p.median_seconds.unwrap_or(f64::NAN)))
            .collect();
        svg.polyline(
            &secs.map(pts.iter().copied()),
            &Stroke::solid(ORANGE, 1.2),
            "median",
        );
        for &(x, s) in &pts {
            if s.is_finite() {
                svg.marker(Marker::Dot, secs.px((x, s)), ORANGE, "median");
            }
        }
        svg.close();
        let note = "tasks achieved / finished per value";
        svg.text(
            (
                LEFT + PANEL_W - text_width(note, 10.0),
                top + PANEL_H + 48.0,
            ),
            note,
            10.0,
            Anchor::Start,
            INK,
        );
        svg.close();
    }
    svg.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_intervals_hold_the_rate() {
        let (l, u) = wilson_interval(19, 20);
        assert!((l - 0.7639).abs() < 1e-4 && u > 0.95 && u < 1.0);
        assert_eq!(wilson_interval(0, 0), (0.0, 1.0));
        let (l, u) = wilson_interval(0, 4);
        assert_eq!(l, 0.0);
        assert!(u > 0.4 && u < 0.6);
    }

    #[test]
    fn the_figure_has_one_group_per_key() {
        let point = |label: &str, x| SweepPoint {
            label: label.into(),
            x,
            tasks: 2,
            achieved: 1,
            median_seconds: Some(1.5),
        };
        let svg = sweep_svg(
            "t",
            &[
                SweepPanel {
                    key: "robustness.seed".into(),
                    points: vec![point("1", Some(1.0)), point("2", Some(2.0))],
                },
                SweepPanel {
                    key: "plan.replan".into(),
                    points: vec![point("round", None), point("never", None)],
                },
            ],
        );
        assert_eq!(svg.matches(r#"class="grid-key""#).count(), 2);
        assert!(svg.contains("0 = round, 1 = never"));
        assert!(svg.ends_with("</svg>\n"));
    }
}
