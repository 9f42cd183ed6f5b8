//! A small SVG writer: coordinates at 0.001 px (plotters' SVG backend
//! rounds them to whole pixels), and the plot's markers.

use std::fmt::Write as _;

use super::style::{Dash, Rgb, Stroke};

/// Font of every text.
pub(super) const FONT: &str = "DejaVu Sans, Helvetica, Arial, sans-serif";

/// A coordinate or length at 0.001 px, without trailing zeros or `-0`.
/// Non-finite values (never written by the callers, who skip them) and
/// values beyond ±10⁶ px are clamped, so the file always parses.
pub(super) fn num(v: f64) -> String {
    let v = if v.is_finite() {
        v.clamp(-1e6, 1e6)
    } else {
        0.0
    };
    let mut s = format!("{v:.3}");
    if s.contains('.') {
        while s.ends_with('0') {
            s.pop();
        }
        if s.ends_with('.') {
            s.pop();
        }
    }
    if s == "-0" {
        s = "0".to_owned();
    }
    s
}

/// Escapes text for an SVG text node or attribute.
pub(super) fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A rough width of `text` at `size` px in the sans-serif font (for
/// layout only: legends, label placement).
pub(super) fn text_width(text: &str, size: f64) -> f64 {
    text.chars().count() as f64 * size * 0.58
}

/// Horizontal text anchor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Anchor {
    Start,
    Middle,
    End,
}

impl Anchor {
    fn as_str(self) -> &'static str {
        match self {
            Anchor::Start => "start",
            Anchor::Middle => "middle",
            Anchor::End => "end",
        }
    }
}

/// An SVG document being written.
pub(super) struct Svg {
    out: String,
}

impl Svg {
    /// A `width` × `height` px document on white.
    pub fn new(width: f64, height: f64) -> Self {
        let (w, h) = (num(width), num(height));
        let mut out = String::with_capacity(64 * 1024);
        let _ = write!(
            out,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="{FONT}">"#
        );
        out.push('\n');
        let _ = writeln!(out, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
        Self { out }
    }

    /// The finished document.
    pub fn finish(mut self) -> String {
        self.out.push_str("</svg>\n");
        self.out
    }

    /// Opens a group with the given raw attributes (already escaped).
    pub fn open(&mut self, attrs: &str) {
        let _ = writeln!(self.out, "<g {attrs}>");
    }

    /// Raw markup (already escaped).
    pub fn raw(&mut self, markup: &str) {
        self.out.push_str(markup);
        self.out.push('\n');
    }

    /// Closes the last group.
    pub fn close(&mut self) {
        self.out.push_str("</g>\n");
    }

    fn stroke_attrs(s: &Stroke) -> String {
        let mut a = format!(
            r#"fill="none" stroke="{}" stroke-width="{}""#,
            s.color.hex(),
            num(s.width)
        );
        if s.opacity < 1.0 {
            let _ = write!(a, r#" stroke-opacity="{}""#, num(s.opacity));
        }
        if let Some(d) = s.dash.array() {
            let _ = write!(a, r#" stroke-dasharray="{d}""#);
        }
        if s.dash == Dash::Dotted || s.dash == Dash::Solid {
            a.push_str(r#" stroke-linecap="round""#);
        }
        a.push_str(r#" stroke-linejoin="round""#);
        a
    }

    /// A polyline through the finite points, split where a point is not
    /// finite; `class` names what it shows.
    pub fn polyline(&mut self, pts: &[(f64, f64)], stroke: &Stroke, class: &str) {
        let attrs = Self::stroke_attrs(stroke);
        for run in pts.split(|(x, y)| !(x.is_finite() && y.is_finite())) {
            if run.len() < 2 {
                continue;
            }
            let mut p = String::with_capacity(run.len() * 16);
            for (k, (x, y)) in run.iter().enumerate() {
                if k > 0 {
                    p.push(' ');
                }
                p.push_str(&num(*x));
                p.push(',');
                p.push_str(&num(*y));
            }
            let _ = writeln!(
                self.out,
                r#"<polyline class="{class}" points="{p}" {attrs}/>"#
            );
        }
    }

    /// A straight line.
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), stroke: &Stroke, class: &str) {
        self.polyline(&[a, b], stroke, class);
    }

    /// A closed polygon, filled and stroked.
    pub fn polygon(
        &mut self,
        pts: &[(f64, f64)],
        fill: Option<(Rgb, f64)>,
        stroke: Option<&Stroke>,
        class: &str,
    ) {
        if pts.iter().any(|(x, y)| !(x.is_finite() && y.is_finite())) {
            return;
        }
        let p: Vec<String> = pts
            .iter()
            .map(|(x, y)| format!("{},{}", num(*x), num(*y)))
            .collect();
        let _ = writeln!(
            self.out,
            r#"<polygon class="{class}" points="{}" {}/>"#,
            p.join(" "),
            Self::paint(fill, stroke)
        );
    }

    fn paint(fill: Option<(Rgb, f64)>, stroke: Option<&Stroke>) -> String {
        let mut a = match fill {
            Some((c, o)) if o < 1.0 => format!(r#"fill="{}" fill-opacity="{}""#, c.hex(), num(o)),
            Some((c, _)) => format!(r#"fill="{}""#, c.hex()),
            None => r#"fill="none""#.to_owned(),
        };
        if let Some(s) = stroke {
            let sa = Self::stroke_attrs(s);
            // stroke_attrs starts with fill="none"; keep ours.
            a.push(' ');
            a.push_str(sa.trim_start_matches(r#"fill="none" "#));
        }
        a
    }

    /// An axis-aligned rectangle from its corner (x, y) and size.
    pub fn rect(
        &mut self,
        (x, y, w, h): (f64, f64, f64, f64),
        fill: Option<(Rgb, f64)>,
        stroke: Option<&Stroke>,
        class: &str,
    ) {
        let _ = writeln!(
            self.out,
            r#"<rect class="{class}" x="{}" y="{}" width="{}" height="{}" {}/>"#,
            num(x),
            num(y),
            num(w.max(0.0)),
            num(h.max(0.0)),
            Self::paint(fill, stroke)
        );
    }

    /// A circle.
    pub fn circle(
        &mut self,
        c: (f64, f64),
        r: f64,
        fill: Option<(Rgb, f64)>,
        stroke: Option<&Stroke>,
        class: &str,
    ) {
        if !(c.0.is_finite() && c.1.is_finite()) {
            return;
        }
        let _ = writeln!(
            self.out,
            r#"<circle class="{class}" cx="{}" cy="{}" r="{}" {}/>"#,
            num(c.0),
            num(c.1),
            num(r),
            Self::paint(fill, stroke)
        );
    }

    /// A label over the plot's lines: a white halo keeps it legible.
    pub fn label(&mut self, at: (f64, f64), text: &str, size: f64, color: Rgb) {
        self.text_with(
            at,
            text,
            size,
            Anchor::Start,
            color,
            r#"stroke="white" stroke-width="3" stroke-linejoin="round" paint-order="stroke""#,
        );
    }

    /// A text whose baseline starts (or is centred, or ends) at (x, y).
    pub fn text(&mut self, at: (f64, f64), text: &str, size: f64, anchor: Anchor, color: Rgb) {
        self.text_with(at, text, size, anchor, color, "");
    }

    /// [`Svg::text`] with extra raw attributes (e.g. a rotation).
    pub fn text_with(
        &mut self,
        at: (f64, f64),
        text: &str,
        size: f64,
        anchor: Anchor,
        color: Rgb,
        extra: &str,
    ) {
        let _ = writeln!(
            self.out,
            r#"<text x="{}" y="{}" font-size="{}" text-anchor="{}" fill="{}"{}{}>{}</text>"#,
            num(at.0),
            num(at.1),
            num(size),
            anchor.as_str(),
            color.hex(),
            if extra.is_empty() { "" } else { " " },
            extra,
            escape(text)
        );
    }

    /// One of the plot's markers, centred at `c`.
    pub fn marker(&mut self, m: Marker, c: (f64, f64), color: Rgb, class: &str) {
        let (x, y) = c;
        match m {
            Marker::Ring => {
                self.circle(c, 5.0, None, Some(&Stroke::solid(color, 1.6)), class);
            }
            Marker::Dot => self.circle(
                c,
                3.2,
                Some((color, 1.0)),
                Some(&Stroke::solid(Rgb(255, 255, 255), 0.8)),
                class,
            ),
            Marker::Down => self.polygon(
                &[(x - 5.0, y - 4.0), (x + 5.0, y - 4.0), (x, y + 4.5)],
                Some((Rgb(255, 255, 255), 1.0)),
                Some(&Stroke::solid(color, 1.4)),
                class,
            ),
            Marker::Diamond { filled } => self.polygon(
                &[(x, y - 5.0), (x + 4.5, y), (x, y + 5.0), (x - 4.5, y)],
                Some((if filled { color } else { Rgb(255, 255, 255) }, 1.0)),
                Some(&Stroke::solid(color, 1.2)),
                class,
            ),
            Marker::Cross => {
                let s = Stroke::solid(color, 1.8);
                self.line((x - 4.0, y - 4.0), (x + 4.0, y + 4.0), &s, class);
                self.line((x - 4.0, y + 4.0), (x + 4.0, y - 4.0), &s, class);
            }
            Marker::Tick => self.line((x, y - 8.0), (x, y + 8.0), &tick_stroke(color), class),
        }
    }
}

/// The stroke of a simulated impact's line across a time panel.
pub(super) fn tick_stroke(color: Rgb) -> Stroke {
    Stroke::solid(color, 1.0).with_opacity(0.6)
}

/// Markers, the same in the plot and in its legend.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Marker {
    /// A planned impact in the x–y plane (open ring).
    Ring,
    /// A simulated impact in the x–y plane (filled dot).
    Dot,
    /// A planned impact on a time axis (open triangle at the top edge).
    Down,
    /// A re-plan on a time axis (diamond at the bottom edge; open when it
    /// did not solve and the previous plan was kept).
    Diamond { filled: bool },
    /// A ball's start.
    Cross,
    /// A simulated impact on a time axis (a thin full-height line; in the
    /// legend a short one).
    Tick,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_keep_a_thousandth_of_a_pixel() {
        assert_eq!(num(12.3456), "12.346");
        assert_eq!(num(-0.0001), "0");
        assert_eq!(num(5.0), "5");
        assert_eq!(num(f64::NAN), "0");
        assert_eq!(num(1e300), "1000000");
    }
}
