//! Legends whose samples are the very glyphs of the plot, and labels
//! placed where they overlap nothing.

use super::style::{Rgb, Stroke, INK};
use super::svg::{text_width, Anchor, Marker, Svg};

/// A legend sample: the glyph the plot draws.
#[derive(Debug, Clone, Copy)]
pub(super) enum Glyph {
    /// A line of that stroke.
    Line(Stroke),
    /// A quad's rectangle in its colour.
    Quad(Rgb),
    /// A quad's faint outline (a quad drawn at an instant of the plan).
    QuadOutline(Rgb),
    /// A ball's disc in its colour.
    Ball(Rgb),
    /// A goal box in its ball's colour.
    Goal(Rgb),
    /// A marker.
    Marker(Marker, Rgb),
    /// Shaded ground.
    Ground,
}

/// A legend: entries in rows that wrap at the figure's width.
pub(super) struct Legend {
    pub entries: Vec<(Vec<Glyph>, String)>,
}

const LEGEND_ROW: f64 = 22.0;
const LEGEND_SIZE: f64 = 12.5;

impl Legend {
    pub fn new() -> Self {
        Self {
            entries: Vec::new(),
        }
    }

    /// Adds an entry of one or more glyphs side by side.
    pub fn add(&mut self, glyphs: Vec<Glyph>, label: impl Into<String>) {
        self.entries.push((glyphs, label.into()));
    }

    fn entry_width(glyphs: &[Glyph], label: &str) -> f64 {
        glyphs.len() as f64 * 34.0 + 6.0 + text_width(label, LEGEND_SIZE) + 20.0
    }

    fn rows(&self, width: f64) -> Vec<Vec<usize>> {
        let mut rows: Vec<Vec<usize>> = vec![Vec::new()];
        let mut used = 0.0;
        for (i, (g, label)) in self.entries.iter().enumerate() {
            let w = Self::entry_width(g, label);
            if used + w > width && used > 0.0 {
                rows.push(Vec::new());
                used = 0.0;
            }
            used += w;
            if let Some(r) = rows.last_mut() {
                r.push(i);
            }
        }
        rows
    }

    /// Height of the legend at `width`.
    pub fn height(&self, width: f64) -> f64 {
        if self.entries.is_empty() {
            0.0
        } else {
            self.rows(width).len() as f64 * LEGEND_ROW + 6.0
        }
    }

    /// Draws the legend with its top-left corner at (x0, y0).
    pub fn draw(&self, svg: &mut Svg, x0: f64, y0: f64, width: f64) {
        svg.open(r#"class="legend""#);
        for (r, row) in self.rows(width).iter().enumerate() {
            let y = y0 + r as f64 * LEGEND_ROW + LEGEND_ROW / 2.0;
            let mut x = x0;
            for &i in row {
                let (glyphs, label) = &self.entries[i];
                let mut gx = x;
                for g in glyphs {
                    draw_glyph(svg, *g, gx, y);
                    gx += 34.0;
                }
                svg.text((gx + 4.0, y + 4.3), label, LEGEND_SIZE, Anchor::Start, INK);
                x += Self::entry_width(glyphs, label);
            }
        }
        svg.close();
    }
}

/// Draws a glyph in the 30 × 16 px box starting at (x, y − 8).
fn draw_glyph(svg: &mut Svg, g: Glyph, x: f64, y: f64) {
    let mid = (x + 15.0, y);
    match g {
        Glyph::Line(s) => svg.line((x, y), (x + 30.0, y), &s, "key"),
        Glyph::Quad(c) => svg.rect(
            (x + 2.0, y - 3.0, 26.0, 6.0),
            Some((c, 0.85)),
            Some(&Stroke::solid(c, 1.0)),
            "key",
        ),
        Glyph::QuadOutline(c) => svg.rect(
            (x + 2.0, y - 3.0, 26.0, 6.0),
            Some((c, 0.10)),
            Some(&Stroke::solid(c, 1.2).with_opacity(0.8)),
            "key",
        ),
        Glyph::Ball(c) => svg.circle(
            mid,
            5.5,
            Some((c, 1.0)),
            Some(&Stroke::solid(INK, 0.6)),
            "key",
        ),
        Glyph::Goal(c) => svg.rect(
            (x + 7.0, y - 7.0, 16.0, 14.0),
            Some((c, 0.14)),
            Some(&Stroke::solid(c, 1.2)),
            "key",
        ),
        Glyph::Marker(m, c) => svg.marker(m, mid, c, "key"),
        Glyph::Ground => {
            svg.rect(
                (x, y, 30.0, 7.0),
                Some((super::style::GROUND, 0.18)),
                None,
                "key",
            );
            svg.line(
                (x, y),
                (x + 30.0, y),
                &Stroke::solid(super::style::GROUND, 2.0),
                "key",
            );
        }
    }
}

// ---------------------------------------------------------------------------
// Label placement.

/// An axis-aligned box in pixels: left, top, right, bottom.
pub(super) type Boxed = (f64, f64, f64, f64);

fn overlaps(a: &Boxed, b: &Boxed) -> bool {
    a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3
}

/// Places labels where they overlap no box taken before (goal boxes, other
/// labels), within an area.
pub(super) struct Placer {
    taken: Vec<Boxed>,
    area: Boxed,
}

impl Placer {
    pub fn new(area: Boxed) -> Self {
        Self {
            taken: Vec::new(),
            area,
        }
    }

    /// Marks a box as taken.
    pub fn take(&mut self, b: Boxed) {
        self.taken.push(b);
    }

    /// The baseline start of a label of `text` at `size` near the point `p`:
    /// the first of eight positions around it, at `gap` px and then ever
    /// farther out, that is free and inside the area; `None` when none is.
    pub fn place(&mut self, p: (f64, f64), text: &str, size: f64, gap: f64) -> Option<(f64, f64)> {
        let w = text_width(text, size);
        let h = size;
        let (x, y) = p;
        let inside = |b: &Boxed| {
            b.0 >= self.area.0 && b.1 >= self.area.1 && b.2 <= self.area.2 && b.3 <= self.area.3
        };
        for ring in [1.0, 2.5, 4.5, 7.0] {
            let g = gap * ring;
            // Top-left corners of the candidate boxes.
            let candidates = [
                (x + g, y - g - h),
                (x - g - w, y - g - h),
                (x + g, y + g),
                (x - g - w, y + g),
                (x - w / 2.0, y - 1.5 * g - h),
                (x - w / 2.0, y + 1.5 * g),
                (x + 1.5 * g, y - h / 2.0),
                (x - 1.5 * g - w, y - h / 2.0),
            ];
            let free = candidates
                .iter()
                .map(|&(l, t)| (l, t, l + w, t + h))
                .find(|b| inside(b) && !self.taken.iter().any(|o| overlaps(b, o)));
            if let Some(b) = free {
                self.taken.push(b);
                return Some((b.0, b.3 - 0.2 * h));
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_avoid_taken_boxes() {
        let mut p = Placer::new((0.0, 0.0, 500.0, 500.0));
        p.take((100.0, 0.0, 200.0, 100.0));
        let at = p.place((100.0, 100.0), "ball 1", 12.0, 3.0);
        let (x, y) = at.expect("a place");
        let w = text_width("ball 1", 12.0);
        assert!(!overlaps(
            &(x, y - 12.0, x + w, y),
            &(100.0, 0.0, 200.0, 100.0)
        ));
    }
}
