//! Colours and line styles shared by every figure and the replay.
//!
//! **One colour family per agent.** Quad i gets a hue; its balls (the
//! balls it hits most often in the plan) and their goals get lighter shades
//! of that hue, and quad i itself the darkest. Every SVG and the replay take
//! their colours from one [`Palette`].
//!
//! **Planned against simulated without colour.** The kinds of line differ
//! in dash pattern and width, so they stay apart in greyscale print:
//! simulated runs are wide translucent solid bands, the first plan a thin
//! dashed line on top of them, and the reference actually followed (after
//! re-plans) a thin dash-dotted line.

use super::data::Data;

/// An sRGB colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    /// `#rrggbb`.
    pub fn hex(self) -> String {
        format!("#{:02x}{:02x}{:02x}", self.0, self.1, self.2)
    }

    /// A colour from hue (degrees), saturation and lightness (0–1).
    fn hsl(h: f64, s: f64, l: f64) -> Self {
        let c = (1.0 - (2.0 * l - 1.0).abs()) * s;
        let hp = (h.rem_euclid(360.0)) / 60.0;
        let x = c * (1.0 - (hp % 2.0 - 1.0).abs());
        let (r, g, b) = match hp as u32 {
            0 => (c, x, 0.0),
            1 => (x, c, 0.0),
            2 => (0.0, c, x),
            3 => (0.0, x, c),
            4 => (x, 0.0, c),
            _ => (c, 0.0, x),
        };
        let m = l - c / 2.0;
        let q = |v: f64| ((v + m) * 255.0).round().clamp(0.0, 255.0) as u8;
        Rgb(q(r), q(g), q(b))
    }
}

/// Neutral ink for text, axes and the legend's line-kind samples.
pub(super) const INK: Rgb = Rgb(40, 40, 40);
/// Grid lines.
pub(super) const GRID: Rgb = Rgb(228, 228, 228);
/// The ground.
pub(super) const GROUND: Rgb = Rgb(120, 96, 70);
/// Re-plan markers.
pub(super) const REPLAN: Rgb = Rgb(20, 20, 20);

/// Hues of the agents' families, far apart and, for the first four,
/// distinct to the common colour-vision deficiencies (blue, orange, green,
/// purple).
const HUES: [f64; 8] = [212.0, 26.0, 135.0, 282.0, 350.0, 185.0, 48.0, 318.0];

/// Lightness of a family's shades: the quad, then its balls in order.
const QUAD_LIGHTNESS: f64 = 0.35;
const BALL_LIGHTNESS: [f64; 4] = [0.47, 0.62, 0.38, 0.72];

/// Every body's colour.
#[derive(Debug, Clone)]
pub(super) struct Palette {
    /// Per quad.
    pub quads: Vec<Rgb>,
    /// Per ball (and its goal).
    pub balls: Vec<Rgb>,
    /// Per ball, the quad whose family it is in.
    pub owners: Vec<usize>,
}

impl Palette {
    /// The palette of `d`: each ball joins the family of the quad that hits
    /// it most often in the first plan (then in the re-plans, then in the
    /// simulation); a ball no quad hits, of quad `j mod quads`.
    pub fn new(d: &Data<'_>) -> Self {
        let nq = d.n_quads.max(1);
        let mut hits = vec![vec![0usize; nq]; d.n_balls];
        let mut count = |q: usize, b: usize, w: usize| {
            if let Some(row) = hits.get_mut(b) {
                if let Some(c) = row.get_mut(q) {
                    *c += w;
                }
            }
        };
        for m in d.plan.iter().flat_map(|p| &p.impacts) {
            count(m.quad, m.ball, 10_000);
        }
        for s in d.segments.iter().skip(1) {
            for m in &s.trajectory.impacts {
                count(m.quad, m.ball, 100);
            }
        }
        for (q, b, _) in d.simulated_impacts() {
            count(q, b, 1);
        }
        let owners: Vec<usize> = hits
            .iter()
            .enumerate()
            .map(|(j, row)| {
                let best = row.iter().copied().max().unwrap_or(0);
                if best == 0 {
                    j % nq
                } else {
                    row.iter().position(|&c| c == best).unwrap_or(0)
                }
            })
            .collect();
        let hue = |q: usize| HUES[q % HUES.len()];
        let quads = (0..d.n_quads)
            .map(|q| Rgb::hsl(hue(q), 0.78, QUAD_LIGHTNESS))
            .collect();
        let mut shade = vec![0usize; nq];
        let balls = owners
            .iter()
            .map(|&q| {
                let k = shade[q];
                shade[q] += 1;
                Rgb::hsl(hue(q), 0.72, BALL_LIGHTNESS[k % BALL_LIGHTNESS.len()])
            })
            .collect();
        Self {
            quads,
            balls,
            owners,
        }
    }

    /// Quad i's colour.
    pub fn quad(&self, i: usize) -> Rgb {
        self.quads.get(i).copied().unwrap_or(INK)
    }

    /// Ball j's (and goal j's) colour.
    pub fn ball(&self, j: usize) -> Rgb {
        self.balls.get(j).copied().unwrap_or(INK)
    }
}

/// A dash pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Dash {
    Solid,
    /// The first plan.
    Dashed,
    /// Dash-dot (a chain line): the reference followed.
    Chain,
    /// Reference lines (hover thrust, zero).
    Dotted,
}

impl Dash {
    /// The SVG `stroke-dasharray` (and canvas `setLineDash`) of the pattern,
    /// px; `None` for solid.
    pub fn array(self) -> Option<&'static str> {
        match self {
            Dash::Solid => None,
            Dash::Dashed => Some("7 4"),
            Dash::Chain => Some("9 3 2 3"),
            Dash::Dotted => Some("2 3"),
        }
    }
}

/// How a line is stroked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Stroke {
    pub color: Rgb,
    pub width: f64,
    pub dash: Dash,
    pub opacity: f64,
}

impl Stroke {
    pub fn solid(color: Rgb, width: f64) -> Self {
        Self {
            color,
            width,
            dash: Dash::Solid,
            opacity: 1.0,
        }
    }

    pub fn with_opacity(self, opacity: f64) -> Self {
        Self { opacity, ..self }
    }
}

/// The kinds of line every figure draws, each with its own width and dash.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum LineKind {
    /// A simulated run: a wide translucent band.
    Simulated,
    /// The first plan: thin, dashed, drawn over the band.
    FirstPlan,
    /// The reference actually tracked, segment by segment: thin, dash-dotted.
    Followed,
}

impl LineKind {
    /// The stroke of this kind in colour `c`.
    pub fn stroke(self, c: Rgb) -> Stroke {
        match self {
            LineKind::Simulated => Stroke {
                color: c,
                width: 3.6,
                dash: Dash::Solid,
                opacity: 0.45,
            },
            LineKind::FirstPlan => Stroke {
                color: c,
                width: 1.4,
                dash: Dash::Dashed,
                opacity: 1.0,
            },
            LineKind::Followed => Stroke {
                color: c,
                width: 1.4,
                dash: Dash::Chain,
                opacity: 1.0,
            },
        }
    }
}
