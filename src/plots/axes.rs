//! Scales, extents and axes with bounded tick computations (issue 17: on
//! gravity 1e308 the old tick loop never ended).

use super::style::{Stroke, INK};
use super::svg::{num, Anchor, Svg};

/// A linear map from data `[lo, hi]` onto pixels `[a, b]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Scale {
    pub lo: f64,
    pub hi: f64,
    pub a: f64,
    pub b: f64,
}

impl Scale {
    /// The pixel of `v` (finite for every finite `v`: the halves are
    /// subtracted, so even ±1e308 do not overflow).
    pub fn px(&self, v: f64) -> f64 {
        let span = 0.5 * self.hi - 0.5 * self.lo;
        let s = if span > 0.0 {
            (0.5 * v - 0.5 * self.lo) / span
        } else {
            0.5
        };
        self.a + s * (self.b - self.a)
    }

    /// Pixels per data unit.
    pub fn per_unit(&self) -> f64 {
        let span = 0.5 * self.hi - 0.5 * self.lo;
        if span > 0.0 {
            0.5 * (self.b - self.a) / span
        } else {
            0.0
        }
    }
}

/// The finite extent of some values, `None` when there are none.
pub(super) fn extent(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// `[lo, hi]` widened by `frac` of its span on each side, and to at least
/// `min_span` in all; `(-1, 1)` when there is nothing. Never overflows.
pub(super) fn padded(range: Option<(f64, f64)>, frac: f64, min_span: f64) -> (f64, f64) {
    let Some((lo, hi)) = range else {
        return (-1.0, 1.0);
    };
    let half = 0.5 * hi - 0.5 * lo;
    let mid = 0.5 * hi + 0.5 * lo;
    let half = (half * (1.0 + 2.0 * frac)).max(0.5 * min_span);
    let (lo, hi) = (mid - half, mid + half);
    if lo.is_finite() && hi.is_finite() && lo < hi {
        (lo, hi)
    } else {
        (f64::MIN / 2.0, f64::MAX / 2.0)
    }
}

/// About `target` round tick values inside `[lo, hi]`, and their step.
/// The loop is bounded by construction: at most 2 × `target` + 3 ticks,
/// whatever the values (issue 17: it looped forever on gravity 1e308).
pub(super) fn ticks(lo: f64, hi: f64, target: usize) -> (Vec<f64>, f64) {
    let target = target.max(1);
    let span = 0.5 * hi - 0.5 * lo;
    if !(lo.is_finite() && hi.is_finite() && span > 0.0) {
        return (
            vec![lo].into_iter().filter(|v| v.is_finite()).collect(),
            0.0,
        );
    }
    // 2 × the half span, divided first so it cannot overflow.
    let raw = span / target as f64 * 2.0;
    let mag = 10f64.powf(raw.log10().floor());
    if !(mag.is_finite() && mag > 0.0) {
        return (vec![lo, hi], 0.0);
    }
    let norm = raw / mag;
    let step = mag
        * [1.0, 2.0, 2.5, 5.0, 10.0]
            .into_iter()
            .find(|&s| s >= norm - 1e-9)
            .unwrap_or(10.0);
    let first = (lo / step).ceil();
    let last = (hi / step).floor();
    let count = last - first + 1.0;
    if !(count.is_finite() && count >= 1.0 && count <= 2.0 * target as f64 + 3.0) {
        return (vec![lo, hi], 0.0);
    }
    let out = (0..count as usize)
        .map(|k| (first + k as f64) * step)
        .map(|v| if v.abs() < step * 1e-9 { 0.0 } else { v })
        .collect();
    (out, step)
}

/// A tick label at the precision of its `step`: `0.25`, `-1.5`, `1e+308`.
pub(super) fn tick_label(v: f64, step: f64) -> String {
    if v == 0.0 {
        return "0".to_owned();
    }
    let big = v.abs() >= 1e5 || (step > 0.0 && step < 1e-4) || v.abs() < 1e-4;
    if big || !(step > 0.0 && step.is_finite()) {
        let s = format!("{v:.2e}");
        // 1.50e3 → 1.5e3
        return match s.split_once('e') {
            Some((m, e)) if m.contains('.') => {
                let m = m.trim_end_matches('0').trim_end_matches('.');
                format!("{m}e{e}")
            }
            _ => s,
        };
    }
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    let decimals = if (step / 10f64.powi(-(decimals as i32)) - 2.5).abs() < 1e-6 {
        decimals + 1
    } else {
        decimals
    };
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        "0".to_owned()
    } else {
        s.replace('-', "−")
    }
}

/// A plot area with its two scales (x right, y up).
#[derive(Debug, Clone, Copy)]
pub(super) struct Frame {
    pub x: Scale,
    pub y: Scale,
}

impl Frame {
    /// The pixel of a data point.
    pub fn px(&self, p: (f64, f64)) -> (f64, f64) {
        (self.x.px(p.0), self.y.px(p.1))
    }

    /// The pixels of data points.
    pub fn map(&self, pts: impl IntoIterator<Item = (f64, f64)>) -> Vec<(f64, f64)> {
        pts.into_iter().map(|p| self.px(p)).collect()
    }

    /// Left, top, right, bottom in pixels.
    pub fn bounds(&self) -> (f64, f64, f64, f64) {
        (self.x.a, self.y.b, self.x.b, self.y.a)
    }

    /// The frame's data mapping as attributes, for readers of the file
    /// (and the tests): `data-x="lo hi a b"`, `data-y` likewise.
    pub fn data_attrs(&self) -> String {
        let s = |k: &Scale| format!("{:e} {:e} {:e} {:e}", k.lo, k.hi, k.a, k.b);
        format!(r#"data-x="{}" data-y="{}""#, s(&self.x), s(&self.y))
    }

    /// Grid, ticks, tick labels and axis titles; clips nothing.
    pub fn axes(
        &self,
        svg: &mut Svg,
        x_title: &str,
        y_title: &str,
        x_ticks: usize,
        y_ticks: usize,
    ) {
        let (l, t, r, b) = self.bounds();
        let grid = Stroke::solid(super::style::GRID, 1.0);
        let ink = Stroke::solid(INK, 1.0);
        let (xs, xstep) = ticks(self.x.lo, self.x.hi, x_ticks);
        let (ys, ystep) = ticks(self.y.lo, self.y.hi, y_ticks);
        svg.open(r#"class="axes""#);
        for &v in &xs {
            let x = self.x.px(v);
            svg.line((x, t), (x, b), &grid, "grid");
        }
        for &v in &ys {
            let y = self.y.px(v);
            svg.line((l, y), (r, y), &grid, "grid");
        }
        svg.rect((l, t, r - l, b - t), None, Some(&ink), "frame");
        for &v in &xs {
            let x = self.x.px(v);
            svg.line((x, b), (x, b + 4.0), &ink, "tick");
            svg.text(
                (x, b + 16.0),
                &tick_label(v, xstep),
                11.0,
                Anchor::Middle,
                INK,
            );
        }
        for &v in &ys {
            let y = self.y.px(v);
            svg.line((l - 4.0, y), (l, y), &ink, "tick");
            svg.text(
                (l - 6.0, y + 4.0),
                &tick_label(v, ystep),
                11.0,
                Anchor::End,
                INK,
            );
        }
        svg.text(
            (0.5 * (l + r), b + 32.0),
            x_title,
            12.5,
            Anchor::Middle,
            INK,
        );
        let (yx, yy) = (l - 46.0, 0.5 * (t + b));
        svg.text_with(
            (yx, yy),
            y_title,
            12.5,
            Anchor::Middle,
            INK,
            &format!(r#"transform="rotate(-90 {} {})""#, num(yx), num(yy)),
        );
        svg.close();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_end_on_huge_and_tiny_ranges() {
        for (lo, hi) in [
            (-1e308, 1e308),
            (f64::MIN, f64::MAX),
            (0.0, 1e-320),
            (1.0, 1.0 + 1e-15),
            (-3.0, 2.0),
            (1e300, 1.0000001e300),
        ] {
            let (t, _) = ticks(lo, hi, 6);
            assert!(t.len() <= 15, "{lo}..{hi}: {} ticks", t.len());
            assert!(t.iter().all(|v| v.is_finite()));
        }
        let (t, step) = ticks(-3.0, 2.0, 5);
        assert_eq!(step, 1.0);
        assert_eq!(t, vec![-3.0, -2.0, -1.0, 0.0, 1.0, 2.0]);
    }

    #[test]
    fn scales_map_extremes_to_finite_pixels() {
        let s = Scale {
            lo: -1e308,
            hi: 1e308,
            a: 0.0,
            b: 100.0,
        };
        assert_eq!(s.px(0.0), 50.0);
        assert!(s.px(f64::MAX).is_finite());
        let (lo, hi) = padded(Some((-1e308, 1e308)), 0.1, 0.1);
        assert!(lo.is_finite() && hi.is_finite() && lo < hi);
    }

    #[test]
    fn tick_labels_follow_the_step() {
        assert_eq!(tick_label(0.25, 0.25), "0.25");
        assert_eq!(tick_label(-1.5, 0.5), "−1.5");
        assert_eq!(tick_label(2.0, 1.0), "2");
        assert_eq!(tick_label(1e308, 1e307), "1e308");
    }
}
