//! The x–y plane to scale, shared by `ball_paths.svg` and `strobe.svg`:
//! the frame (equal axes), the ground, the goal boxes in their balls'
//! colours, and the legend's agent entries.

use super::axes::{extent, padded, Frame, Scale};
use super::data::Data;
use super::legend::{Glyph, Legend, Placer};
use super::style::{Stroke, GROUND, INK};
use super::svg::{Anchor, Svg};

/// A figure of the x–y plane being drawn.
pub(super) struct WorldView {
    pub svg: Svg,
    pub frame: Frame,
    pub placer: Placer,
}

const PLOT_W: f64 = 1000.0;
const LEFT: f64 = 72.0;
const RIGHT: f64 = 24.0;
const BOTTOM: f64 = 48.0;
const TITLE_H: f64 = 34.0;
const WIDTH: f64 = LEFT + PLOT_W + RIGHT;

/// Legend entries of the agents: per quad its colour and its balls'.
pub(super) fn agent_entries(d: &Data<'_>, legend: &mut Legend) {
    let p = &d.palette;
    for i in 0..d.n_quads {
        let balls: Vec<usize> = (0..d.n_balls).filter(|&j| p.owners[j] == i).collect();
        let mut glyphs = vec![Glyph::Quad(p.quad(i))];
        glyphs.extend(balls.iter().map(|&j| Glyph::Ball(p.ball(j))));
        let label = match balls.as_slice() {
            [] => format!("quad {i}"),
            [j] => format!("quad {i}, ball {j}, goal {j}"),
            many => {
                let list: Vec<String> = many.iter().map(ToString::to_string).collect();
                format!("quad {i}; balls and goals {}", list.join(", "))
            }
        };
        legend.add(glyphs, label);
    }
}

/// Starts a figure of the plane showing `points` (and the goals and the
/// ground) to scale, with its title and legend; the ground and the goal
/// boxes are drawn, their labels placed.
pub(super) fn begin(
    d: &Data<'_>,
    title: &str,
    legend: &Legend,
    points: &[(f64, f64)],
) -> WorldView {
    let goals = &d.task.ball_goals;
    let gx = goals
        .iter()
        .flat_map(|g| [g.position.x - g.tolerance, g.position.x + g.tolerance]);
    let gy = goals
        .iter()
        .flat_map(|g| [g.position.y - g.tolerance, g.position.y + g.tolerance]);
    let ground = d.task.model.world.ground;
    let (mut x_lo, mut x_hi) = padded(extent(points.iter().map(|p| p.0).chain(gx)), 0.04, 0.2);
    let (mut y_lo, mut y_hi) = padded(
        extent(points.iter().map(|p| p.1).chain(gy).chain([ground])),
        0.06,
        0.2,
    );
    // Equal scaling: the plot's height follows the data's aspect within
    // limits; beyond them the shorter range is widened.
    let scale = Scale {
        lo: x_lo,
        hi: x_hi,
        a: 0.0,
        b: PLOT_W,
    }
    .per_unit();
    let want_h = (0.5 * y_hi - 0.5 * y_lo) * 2.0 * scale;
    let plot_h = if want_h.is_finite() {
        want_h.clamp(260.0, 900.0)
    } else {
        600.0
    };
    if scale > 0.0 && want_h.is_finite() && plot_h != want_h {
        // In half spans about the middle, so that nothing overflows.
        let limit = |v: f64| v.clamp(f64::MIN / 2.0, f64::MAX / 2.0);
        if plot_h > want_h {
            let (mid, half) = (0.5 * y_hi + 0.5 * y_lo, 0.5 * plot_h / scale);
            (y_lo, y_hi) = (limit(mid - half), limit(mid + half));
        } else {
            let mid = 0.5 * x_hi + 0.5 * x_lo;
            let half = (0.5 * y_hi - 0.5 * y_lo) * (PLOT_W / plot_h);
            (x_lo, x_hi) = (limit(mid - half), limit(mid + half));
        }
    }
    let legend_h = legend.height(WIDTH - 32.0);
    let top = TITLE_H + legend_h + 12.0;
    let height = top + plot_h + BOTTOM;
    let mut svg = Svg::new(WIDTH, height);
    svg.text((16.0, 24.0), title, 17.0, Anchor::Start, INK);
    legend.draw(&mut svg, 16.0, TITLE_H, WIDTH - 32.0);
    let frame = Frame {
        x: Scale {
            lo: x_lo,
            hi: x_hi,
            a: LEFT,
            b: LEFT + PLOT_W,
        },
        y: Scale {
            lo: y_lo,
            hi: y_hi,
            a: top + plot_h,
            b: top,
        },
    };
    frame.axes(
        &mut svg,
        "x [m]",
        "y [m]",
        12,
        (plot_h / 85.0).round() as usize,
    );
    let (l, t, r, b) = frame.bounds();
    svg.open(&format!(
        r#"class="plot" clip-path="url(#plot-area)" {}"#,
        frame.data_attrs()
    ));
    svg.raw(&format!(
        r#"<clipPath id="plot-area"><rect x="{}" y="{}" width="{}" height="{}"/></clipPath>"#,
        super::svg::num(l),
        super::svg::num(t),
        super::svg::num(r - l),
        super::svg::num(b - t)
    ));
    // Ground: the line, shaded below.
    let gy = frame.y.px(ground).clamp(t - 2.0, b + 2.0);
    svg.rect(
        (l, gy, r - l, (b - gy).max(0.0)),
        Some((GROUND, 0.12)),
        None,
        "ground",
    );
    svg.line((l, gy), (r, gy), &Stroke::solid(GROUND, 2.0), "ground");
    let mut placer = Placer::new((l + 2.0, t + 2.0, r - 2.0, b - 2.0));
    let boxes: Vec<_> = goals
        .iter()
        .map(|g| {
            let (x0, y0) = frame.px((g.position.x - g.tolerance, g.position.y + g.tolerance));
            let (x1, y1) = frame.px((g.position.x + g.tolerance, g.position.y - g.tolerance));
            (x0, y0, x1, y1)
        })
        .collect();
    for (j, bx) in boxes.iter().enumerate() {
        let c = d.palette.ball(j);
        svg.rect(
            (bx.0, bx.1, bx.2 - bx.0, bx.3 - bx.1),
            Some((c, 0.14)),
            Some(&Stroke::solid(c, 1.3)),
            &format!("goal goal-{j}"),
        );
        placer.take(*bx);
    }
    WorldView { svg, frame, placer }
}

impl WorldView {
    /// Places the goals' labels (after the caller has taken the boxes of
    /// its own marks), closes the plot group and returns the document.
    pub fn finish(mut self, d: &Data<'_>) -> String {
        for (j, g) in d.task.ball_goals.iter().enumerate() {
            let (x0, y0) = self
                .frame
                .px((g.position.x - g.tolerance, g.position.y + g.tolerance));
            let (x1, _) = self
                .frame
                .px((g.position.x + g.tolerance, g.position.y + g.tolerance));
            let label = format!("goal {j}");
            let at = self
                .placer
                .place((0.5 * (x0 + x1), y0), &label, 12.0, 3.0)
                .or_else(|| self.placer.place((x1, y0), &label, 12.0, 8.0));
            if let Some(at) = at {
                self.svg.label(at, &label, 12.0, d.palette.ball(j));
            }
        }
        self.svg.close();
        self.svg.finish()
    }
}

/// The stroke of a quad's outline drawn in the plane.
pub(super) fn quad_outline(c: super::style::Rgb) -> Stroke {
    Stroke::solid(c, 1.2)
}
