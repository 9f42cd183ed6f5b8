//! The simulator benchmark's scene and controller: 3 quads held by a PD
//! law, a ball bouncing on each. `cargo bench -p sim`, `volley bench` and
//! the simulator's tests share it.

use crate::hybrid::{Controller, SimError, SimSettings, SimStatus, Simulator};
use crate::{BallParams, Model, QuadInput, QuadParams, SceneState, World};
use nalgebra::{Vector4, Vector6};

/// Altitude-and-attitude PD hold at each quad's start position.
pub struct Hold {
    targets: Vec<(f64, f64)>,
    hover: f64,
    inertia_over_arm: f64,
}

impl Hold {
    /// Holds every quad of `model` at its position in `start`.
    pub fn new(model: &Model, start: &SceneState) -> Self {
        Self {
            targets: start.quads.iter().map(|q| (q[0], q[1])).collect(),
            hover: model.quads[0].hover_thrust(&model.world),
            inertia_over_arm: model.quads[0].inertia / model.quads[0].arm,
        }
    }
}

impl Controller for Hold {
    fn control(&mut self, _t: f64, s: &SceneState, inputs: &mut [QuadInput]) {
        for ((u, x), (tx, ty)) in inputs.iter_mut().zip(&s.quads).zip(&self.targets) {
            // Desired vertical acceleration and pitch, then θ̈ = 100 e − 20 θ̇.
            let ay = 25.0 * (ty - x[1]) - 10.0 * x[4];
            let thrust = self.hover * (1.0 + ay / 9.81) / x[2].cos().max(0.5);
            let pitch_ref = (0.2 * (x[0] - tx) + 0.3 * x[3]).clamp(-0.3, 0.3);
            let diff = (100.0 * (pitch_ref - x[2]) - 20.0 * x[5]) * self.inertia_over_arm / 2.0;
            *u = QuadInput::new(thrust + diff, thrust - diff);
        }
    }
}

/// 3 default quads at x = −1.5, 0, 1.5 (height 0.6 m) with a ball above
/// each (heights 1.2, 1.3, 1.4 m), moved sideways by `offsets`.
pub fn scene(offsets: [f64; 3]) -> (Model, SceneState) {
    let model = Model {
        world: World::default(),
        quads: vec![QuadParams::default(); 3],
        balls: vec![BallParams::default(); 3],
    };
    let xs = [-1.5, 0.0, 1.5];
    let start = SceneState {
        quads: xs
            .iter()
            .map(|&x| Vector6::new(x, 0.6, 0.0, 0.0, 0.0, 0.0))
            .collect(),
        balls: xs
            .iter()
            .zip(offsets)
            .enumerate()
            .map(|(i, (&x, dx))| Vector4::new(x + dx, 1.2 + 0.1 * i as f64, 0.0, 0.0))
            .collect(),
    };
    (model, start)
}

/// Duration of one benchmark run, s.
pub const DURATION: f64 = 10.0;

/// Control rate of the benchmark, Hz.
pub const CONTROL_RATE: f64 = 200.0;

/// A simulator of the benchmark scene `(model, start)` with default settings.
pub fn simulator<'m>(model: &'m Model, start: &SceneState) -> Result<Simulator<'m>, SimError> {
    Simulator::new(model, start.clone(), CONTROL_RATE, SimSettings::default())
}

/// One benchmark run of `sim` from `start` ([`Simulator::restart`], so the
/// log's memory is reused) under [`Hold`]: its status and number of events.
pub fn run(
    sim: &mut Simulator,
    model: &Model,
    start: &SceneState,
) -> Result<(SimStatus, usize), SimError> {
    sim.restart(start.clone())?;
    let mut ctl = Hold::new(model, start);
    let status = sim.advance_to(DURATION, &mut ctl);
    Ok((status, sim.log().events.len()))
}

/// How [`median_run_time`] repeats the benchmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Repeat {
    /// One simulator, restarted for each run (its log's memory kept).
    Restarted,
    /// A new simulator for each run.
    Fresh,
}

/// The median wall time of `runs` benchmark runs (s; the median, because
/// a machine's speed drifts and a few slow runs should not decide), and
/// the number of events of a run.
pub fn median_run_time(
    model: &Model,
    start: &SceneState,
    runs: usize,
    repeat: Repeat,
) -> Result<(f64, usize), SimError> {
    let mut kept = simulator(model, start)?;
    let (_, events) = run(&mut kept, model, start)?;
    let mut walls = Vec::with_capacity(runs.max(1));
    for _ in 0..runs.max(1) {
        let started = std::time::Instant::now();
        let result = match repeat {
            Repeat::Restarted => run(&mut kept, model, start)?,
            Repeat::Fresh => run(&mut simulator(model, start)?, model, start)?,
        };
        std::hint::black_box(result);
        walls.push(started.elapsed().as_secs_f64());
    }
    walls.sort_by(f64::total_cmp);
    Ok((walls[walls.len() / 2], events))
}
