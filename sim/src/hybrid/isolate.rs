//! Event isolation: the time of a contact that the contact search
//! (`search`) has bracketed, by the Illinois method on the dense output
//! (its first trial points from the cubic Hermite model of `d(t)` when the
//! bracket is the whole step), and the search's cheap first guess for a
//! grazing pair: a dip below zero of that model, confirmed on the dense
//! output.
//!
//! The dense output of a pair is its bodies' flights from the step's start
//! to the trial time (the same function the step takes), so a root found
//! is the state a step of that length reaches.

use super::search::POSITIVE;
use super::simulator::Simulator;
use super::witness::WitnessValue;
use crate::dynamics::ball_flight;
use crate::flight::held_input_flight;
use crate::geometry::{self, Pair};

impl Simulator<'_> {
    /// Dense output at `s ∈ [0, h]` of the last step, for the bodies of pair
    /// `k` only (the quads' flight over `s`, [`held_input_flight`], the
    /// same function the step takes; exact flight for the balls), and the
    /// pair's witness distance there.
    fn interpolated_distance(&mut self, k: usize, s: f64) -> f64 {
        if let Pair::QuadBall { quad: i, ball: j } = self.slots[k].pair {
            // The common case, without the scratch state or the rate.
            let g = self.model.world.gravity;
            let (xq, aq) =
                held_input_flight(g, &self.state.quads[i], &self.axes[i], self.thrust[i], s);
            let xb = ball_flight(&self.model.world, &self.state.balls[j], s);
            return geometry::quad_ball_distance_with_axes(
                &self.model.quads[i],
                &xq,
                &aq,
                &self.model.balls[j],
                &xb,
            );
        }
        self.dense_witness(k, s).distance
    }

    /// For a witness positive at both ends, the time of a dip below zero of
    /// its cubic Hermite model, confirmed on the dense output.
    // Out of line (as `isolate`): the scan of `earliest_crossing` that
    // calls them then keeps its values in registers.
    #[inline(never)]
    pub(super) fn grazing_dip(
        &mut self,
        w0: WitnessValue,
        w1: WitnessValue,
        h: f64,
        k: usize,
    ) -> Option<f64> {
        let (p0, p1) = (w0.distance, w1.distance);
        let (m0, m1) = (w0.rate * h, w1.rate * h);
        if p0.min(p1) - (4.0 / 27.0) * (m0.abs() + m1.abs()) > 0.0 {
            return None;
        }
        let [a, b, m0, p0] = hermite_cubic(w0, w1, h);
        let cubic = |th: f64| ((a * th + b) * th + m0) * th + p0;
        // p'(θ) = 3a θ² + 2b θ + m0.
        let mut candidates = [f64::NAN; 2];
        if a.abs() < 1e-300 {
            if b.abs() > 1e-300 {
                candidates[0] = -m0 / (2.0 * b);
            }
        } else {
            let disc = b * b - 3.0 * a * m0;
            if disc >= 0.0 {
                let r = disc.sqrt();
                candidates = [(-b - r) / (3.0 * a), (-b + r) / (3.0 * a)];
            }
        }
        let mut dip: Option<f64> = None;
        for th in candidates {
            if th > 0.0 && th < 1.0 && cubic(th) <= 0.0 && dip.is_none_or(|d| th < d) {
                dip = Some(th);
            }
        }
        let th = dip?;
        let d = self.interpolated_distance(k, th * h);
        (d <= 0.0).then_some(th * h)
    }

    /// Illinois iteration on the dense output for the root of witness `k` in
    /// `(lo, hi]` (`lo` and its positive distance given). With `model` (the witness at both ends of a step whose
    /// end is inside), the first two trial points come from the cubic
    /// Hermite model of `d(t)` (its root, then a Newton step with its slope),
    /// which the dense output's distance matches to `O(h⁴)`; the bracket
    /// keeps the iteration safe either way.
    #[inline(never)]
    pub(super) fn isolate(
        &mut self,
        k: usize,
        (mut a, mut fa): (f64, f64),
        hi: f64,
        h: f64,
        model: Option<[WitnessValue; 2]>,
    ) -> f64 {
        let tol_t = self.settings.sim_event_time_tol;
        let tol_d = self.settings.sim_event_distance_tol;
        let mut b = hi;
        let mut fb = self.interpolated_distance(k, b);
        // `fb` is halved by the Illinois rule; `fb_true` is `d(b)`.
        let mut fb_true = fb;
        let mut side = 0i8;
        let mut guess = model.and_then(|[w0, w1]| hermite_root(w0, w1, h));
        // The model's root, then one Newton step from it.
        let mut newton = true;
        for _ in 0..200 {
            // Refine well past the tolerances: Illinois converges
            // superlinearly, and the post-impact velocities inherit the error.
            if b - a <= 1e-3 * tol_t || fb_true.abs() <= POSITIVE * tol_d {
                break;
            }
            let (c, slope) = match guess.take().filter(|&(g, _)| g > a && g < b) {
                Some((g, slope)) => (g, Some(slope)),
                None => ((a * fb - b * fa) / (fb - fa), None),
            };
            let c = if c.is_finite() && c > a && c < b {
                c
            } else {
                0.5 * (a + b)
            };
            let fc = self.interpolated_distance(k, c);
            if fc.abs() <= POSITIVE * tol_d {
                return c;
            }
            // After the model's root, a Newton step with the model's slope.
            if std::mem::take(&mut newton) {
                guess = slope.map(|m| (c - fc / m, m));
            }
            if fc > 0.0 {
                a = c;
                fa = fc;
                if side == 1 {
                    fb *= 0.5;
                }
                side = 1;
            } else {
                b = c;
                fb = fc;
                fb_true = fc;
                if side == -1 {
                    fa *= 0.5;
                }
                side = -1;
            }
        }
        b
    }
}

/// The cubic Hermite model of a witness over a step of length `h` from
/// its values and rates at both ends, in the step's fraction `θ ∈ [0, 1]`:
/// `p(θ) = a θ³ + b θ² + m₀ θ + p₀`, returned as `[a, b, m₀, p₀]`
/// (`p'(θ) = 3a θ² + 2b θ + m₀`).
fn hermite_cubic(w0: WitnessValue, w1: WitnessValue, h: f64) -> [f64; 4] {
    let (p0, p1) = (w0.distance, w1.distance);
    let (m0, m1) = (w0.rate * h, w1.rate * h);
    [
        2.0 * p0 + m0 - 2.0 * p1 + m1,
        -3.0 * p0 - 2.0 * m0 + 3.0 * p1 - m1,
        m0,
        p0,
    ]
}

/// The root in `(0, h)` of the cubic Hermite model of a witness over a
/// step from its values and rates at both ends (`w0` positive, `w1` not),
/// by Newton's method from the secant, and the model's slope there (per
/// second); `None` if Newton leaves the interval or the slope vanishes.
fn hermite_root(w0: WitnessValue, w1: WitnessValue, h: f64) -> Option<(f64, f64)> {
    let [a, b, m0, p0] = hermite_cubic(w0, w1, h);
    let mut th = p0 / (p0 - w1.distance);
    let mut slope = f64::NAN;
    for _ in 0..4 {
        let p = ((a * th + b) * th + m0) * th + p0;
        slope = (3.0 * a * th + 2.0 * b) * th + m0;
        th -= p / slope;
        if !(th > 0.0 && th < 1.0) {
            return None;
        }
    }
    (slope.is_finite() && slope != 0.0).then_some((th * h, slope / h))
}
