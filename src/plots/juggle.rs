//! `juggle.svg`: a juggle over time. Top, every apex height (from each
//! impact's `ball_post`) per ball, with its station's band; bottom, the
//! slack of every window's plan made ahead (from its being ready to its
//! use; above 0 is real time).

use super::axes::{extent, padded, Frame, Scale};
use super::style::{Dash, Rgb, Stroke, INK};
use super::svg::{Anchor, Marker, Svg};

/// What the figure shows.
#[derive(Debug, Clone, PartialEq)]
pub struct JugglePlot {
    /// The scenario's name.
    pub name: String,
    /// Per ball, its station's height and half-width, m.
    pub stations: Vec<(f64, f64)>,
    /// Every apex: time, ball, height.
    pub apexes: Vec<(f64, usize, f64)>,
    /// Every window's plan made ahead: the time its window began, its slack.
    pub slack: Vec<(f64, f64)>,
    /// How long the juggle held, s.
    pub held: f64,
}

const W: f64 = 720.0;
const H: f64 = 220.0;
const LEFT: f64 = 70.0;
const TOP: f64 = 50.0;
const GAP: f64 = 80.0;
const HUES: [Rgb; 6] = [
    Rgb(31, 119, 180),
    Rgb(214, 110, 20),
    Rgb(44, 160, 44),
    Rgb(200, 40, 40),
    Rgb(148, 103, 189),
    Rgb(140, 86, 75),
];

/// Ball `j`'s colour.
fn color(j: usize) -> Rgb {
    HUES[j % HUES.len()]
}

/// A panel of height [`H`] from `top` over `time`, its y range `range`.
fn panel(time: Scale, range: (f64, f64), top: f64) -> Frame {
    Frame {
        x: time,
        y: Scale {
            lo: range.0,
            hi: range.1,
            a: top + H,
            b: top,
        },
    }
}

/// The figure.
pub fn juggle_svg(p: &JugglePlot) -> String {
    let mut svg = Svg::new(LEFT + W + 40.0, TOP + 2.0 * H + GAP + 60.0);
    svg.text(
        (LEFT, 24.0),
        &format!(
            "{}: apex heights and re-plan slack over {:.1} s held",
            p.name, p.held
        ),
        14.0,
        Anchor::Start,
        INK,
    );
    let (t_lo, t_hi) = padded(Some((0.0, p.held.max(1e-3))), 0.02, 1e-3);
    let time = Scale {
        lo: t_lo,
        hi: t_hi,
        a: LEFT,
        b: LEFT + W,
    };
    let heights = p
        .apexes
        .iter()
        .map(|a| a.2)
        .chain(p.stations.iter().flat_map(|s| [s.0 - s.1, s.0 + s.1]));
    let (y_lo, y_hi) = padded(extent(heights), 0.08, 0.1);
    let top = panel(time, (y_lo, y_hi), TOP);
    svg.open(&format!(r#"class="apexes" {}"#, top.data_attrs()));
    top.axes(&mut svg, "t, s", "apex height, m", 8, 5);
    for (j, &(y, tol)) in p.stations.iter().enumerate() {
        let band = Stroke {
            dash: Dash::Dashed,
            ..Stroke::solid(color(j), 1.0)
        };
        for edge in [y - tol, y + tol] {
            svg.line(top.px((t_lo, edge)), top.px((t_hi, edge)), &band, "station");
        }
    }
    for &(t, j, y) in &p.apexes {
        svg.marker(Marker::Dot, top.px((t, y)), color(j), "apex");
    }
    for j in 0..p.stations.len() {
        let at = (LEFT + 10.0 + 70.0 * j as f64, TOP - 6.0);
        svg.text(at, &format!("ball {j}"), 11.0, Anchor::Start, color(j));
    }
    svg.close();
    let b_top = TOP + H + GAP;
    let slacks = p.slack.iter().map(|s| s.1).chain([0.0]);
    let (s_lo, s_hi) = padded(extent(slacks), 0.08, 0.05);
    let bottom = panel(time, (s_lo, s_hi), b_top);
    svg.open(&format!(r#"class="slack" {}"#, bottom.data_attrs()));
    bottom.axes(&mut svg, "t, s", "slack, s", 8, 5);
    svg.line(
        bottom.px((t_lo, 0.0)),
        bottom.px((t_hi, 0.0)),
        &Stroke::solid(INK, 0.8),
        "zero",
    );
    for &(t, s) in &p.slack {
        svg.marker(Marker::Dot, bottom.px((t, s)), INK, "window");
    }
    svg.close();
    svg.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every apex and window is drawn, and the station bands per ball.
    #[test]
    fn draws_every_apex_and_window() {
        let p = JugglePlot {
            name: "j".into(),
            stations: vec![(1.3, 0.15), (1.3, 0.15)],
            apexes: vec![(0.4, 0, 1.31), (0.7, 1, 1.28), (1.1, 0, 1.33)],
            slack: vec![(0.5, 0.2), (0.9, -0.01)],
            held: 1.2,
        };
        let s = juggle_svg(&p);
        assert_eq!(s.matches(r#"class="apex""#).count(), 3);
        assert_eq!(s.matches(r#"class="window""#).count(), 2);
        assert_eq!(s.matches(r#"class="station""#).count(), 4);
        assert!(s.starts_with("<svg") && s.trim_end().ends_with("</svg>"));
    }
}
