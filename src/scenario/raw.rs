//! The raw shape of a scenario file: every table and key of the format,
//! read from the parsed document with [`super::reader`] (each value of its
//! type, nothing range-checked yet).

use toml::de::DeTable;

use super::reader::{Integer, Source, TableReader};
use super::ScenarioError;

const TOP_KEYS: &[&str] = &[
    "name",
    "description",
    "world",
    "quad_defaults",
    "ball_defaults",
    "quads",
    "balls",
    "task",
    "plan",
    "robustness",
    "sequence",
    "juggle",
];
const JUGGLE_KEYS: &[&str] = &["horizon", "arena"];
const WORLD_KEYS: &[&str] = &["gravity", "ground"];
const QUAD_PARAM_KEYS: &[&str] = &[
    "mass",
    "inertia",
    "arm",
    "half_width",
    "half_height",
    "thrust_max",
    "pitch_max",
];
const QUAD_KEYS: &[&str] = &[
    "start",
    "goal",
    "mass",
    "inertia",
    "arm",
    "half_width",
    "half_height",
    "thrust_max",
    "pitch_max",
];
const BALL_PARAM_KEYS: &[&str] = &["mass", "radius", "restitution"];
const BALL_KEYS: &[&str] = &[
    "start",
    "goal",
    "tolerance",
    "goal_velocity",
    "velocity_tolerance",
    "mass",
    "radius",
    "restitution",
];
const TASK_KEYS: &[&str] = &["duration_max", "duration_min"];
const PLAN_KEYS: &[&str] = &[
    "knots",
    "h_min",
    "h_max",
    "max_impacts",
    "candidates",
    "control_rate",
    "replan",
    "goal_margin",
    "contact",
    "contact_margin",
    "quad_separation",
    "clearance",
    "time_limit",
    "robustness_weight",
    "goal_weight",
];
const ROBUSTNESS_KEYS: &[&str] = &[
    "trials",
    "seed",
    "start_position",
    "start_velocity",
    "restitution",
    "thrust",
];
const SEQUENCE_KEYS: &[&str] = &["impacts"];
const IMPACT_KEYS: &[&str] = &["quad", "ball", "knot", "offset"];

pub(super) struct RawScenario {
    pub(super) name: String,
    pub(super) description: Option<String>,
    pub(super) world: Option<RawWorld>,
    pub(super) quad_defaults: Option<RawQuadParams>,
    pub(super) ball_defaults: Option<RawBallParams>,
    pub(super) quads: Vec<RawQuad>,
    pub(super) balls: Vec<RawBall>,
    pub(super) task: RawTask,
    pub(super) plan: Option<RawPlan>,
    pub(super) robustness: Option<RawRobustness>,
    pub(super) sequence: Option<RawSequence>,
    pub(super) juggle: Option<RawJuggle>,
}

/// The `[juggle]` table.
#[derive(Default)]
pub(super) struct RawJuggle {
    pub(super) horizon: Option<f64>,
    pub(super) arena: Option<Vec<f64>>,
}

pub(super) struct RawWorld {
    pub(super) gravity: Option<f64>,
    pub(super) ground: Option<f64>,
}

#[derive(Default)]
pub(super) struct RawQuadParams {
    pub(super) mass: Option<f64>,
    pub(super) inertia: Option<f64>,
    pub(super) arm: Option<f64>,
    pub(super) half_width: Option<f64>,
    pub(super) half_height: Option<f64>,
    pub(super) thrust_max: Option<f64>,
    pub(super) pitch_max: Option<f64>,
}

pub(super) struct RawQuad {
    pub(super) start: Vec<f64>,
    pub(super) goal: Option<Vec<f64>>,
    pub(super) params: RawQuadParams,
}

#[derive(Default)]
pub(super) struct RawBallParams {
    pub(super) mass: Option<f64>,
    pub(super) radius: Option<f64>,
    pub(super) restitution: Option<f64>,
}

pub(super) struct RawBall {
    pub(super) start: Vec<f64>,
    pub(super) goal: Vec<f64>,
    pub(super) tolerance: Option<f64>,
    pub(super) goal_velocity: Option<Vec<f64>>,
    pub(super) velocity_tolerance: Option<f64>,
    pub(super) params: RawBallParams,
}

pub(super) struct RawTask {
    pub(super) duration_max: f64,
    pub(super) duration_min: Option<f64>,
}

#[derive(Default)]
pub(super) struct RawPlan {
    pub(super) knots: Option<Integer>,
    pub(super) h_min: Option<f64>,
    pub(super) h_max: Option<f64>,
    pub(super) max_impacts: Option<Integer>,
    pub(super) candidates: Option<Integer>,
    pub(super) control_rate: Option<f64>,
    pub(super) replan: Option<String>,
    pub(super) goal_margin: Option<f64>,
    pub(super) contact: Option<String>,
    pub(super) contact_margin: Option<f64>,
    pub(super) quad_separation: Option<f64>,
    pub(super) clearance: Option<f64>,
    pub(super) time_limit: Option<f64>,
    pub(super) robustness_weight: Option<f64>,
    pub(super) goal_weight: Option<f64>,
}

#[derive(Default)]
pub(super) struct RawRobustness {
    pub(super) trials: Option<Integer>,
    pub(super) seed: Option<Integer>,
    pub(super) start_position: Option<f64>,
    pub(super) start_velocity: Option<f64>,
    pub(super) restitution: Option<f64>,
    pub(super) thrust: Option<f64>,
}

pub(super) struct RawSequence {
    pub(super) impacts: Vec<RawImpact>,
}

pub(super) struct RawImpact {
    pub(super) quad: Integer,
    pub(super) ball: Integer,
    pub(super) knot: Integer,
    pub(super) offset: Option<f64>,
}

fn quad_params(t: &TableReader<'_, '_>) -> Result<RawQuadParams, ScenarioError> {
    Ok(RawQuadParams {
        mass: t.number("mass")?,
        inertia: t.number("inertia")?,
        arm: t.number("arm")?,
        half_width: t.number("half_width")?,
        half_height: t.number("half_height")?,
        thrust_max: t.number("thrust_max")?,
        pitch_max: t.number("pitch_max")?,
    })
}

fn ball_params(t: &TableReader<'_, '_>) -> Result<RawBallParams, ScenarioError> {
    Ok(RawBallParams {
        mass: t.number("mass")?,
        radius: t.number("radius")?,
        restitution: t.number("restitution")?,
    })
}

/// The raw scenario of a parsed document: every key known, every value of
/// its type.
pub(super) fn read(src: Source<'_>, doc: &DeTable<'_>) -> Result<RawScenario, ScenarioError> {
    let top = TableReader::new(src, doc, Vec::new(), TOP_KEYS)?;
    let world = top
        .table("world", WORLD_KEYS)?
        .map(|t| -> Result<_, ScenarioError> {
            Ok(RawWorld {
                gravity: t.number("gravity")?,
                ground: t.number("ground")?,
            })
        })
        .transpose()?;
    let quad_defaults = top
        .table("quad_defaults", QUAD_PARAM_KEYS)?
        .map(|t| quad_params(&t))
        .transpose()?;
    let ball_defaults = top
        .table("ball_defaults", BALL_PARAM_KEYS)?
        .map(|t| ball_params(&t))
        .transpose()?;
    let mut quads = Vec::new();
    for t in top.tables("quads", QUAD_KEYS)? {
        quads.push(RawQuad {
            start: t.require("start", t.numbers("start")?)?,
            goal: t.numbers("goal")?,
            params: quad_params(&t)?,
        });
    }
    let mut balls = Vec::new();
    for t in top.tables("balls", BALL_KEYS)? {
        balls.push(RawBall {
            start: t.require("start", t.numbers("start")?)?,
            goal: t.require("goal", t.numbers("goal")?)?,
            tolerance: t.number("tolerance")?,
            goal_velocity: t.numbers("goal_velocity")?,
            velocity_tolerance: t.number("velocity_tolerance")?,
            params: ball_params(&t)?,
        });
    }
    let task = top.require("task", top.table("task", TASK_KEYS)?)?;
    let task = RawTask {
        duration_max: task.require("duration_max", task.number("duration_max")?)?,
        duration_min: task.number("duration_min")?,
    };
    let plan = top
        .table("plan", PLAN_KEYS)?
        .map(|t| -> Result<_, ScenarioError> {
            Ok(RawPlan {
                knots: t.integer("knots")?,
                h_min: t.number("h_min")?,
                h_max: t.number("h_max")?,
                max_impacts: t.integer("max_impacts")?,
                candidates: t.integer("candidates")?,
                control_rate: t.number("control_rate")?,
                replan: t.string("replan")?,
                goal_margin: t.number("goal_margin")?,
                contact: t.string("contact")?,
                contact_margin: t.number("contact_margin")?,
                quad_separation: t.number("quad_separation")?,
                clearance: t.number("clearance")?,
                time_limit: t.number("time_limit")?,
                robustness_weight: t.number("robustness_weight")?,
                goal_weight: t.number("goal_weight")?,
            })
        })
        .transpose()?;
    let robustness = top
        .table("robustness", ROBUSTNESS_KEYS)?
        .map(|t| -> Result<_, ScenarioError> {
            Ok(RawRobustness {
                trials: t.integer("trials")?,
                seed: t.integer("seed")?,
                start_position: t.number("start_position")?,
                start_velocity: t.number("start_velocity")?,
                restitution: t.number("restitution")?,
                thrust: t.number("thrust")?,
            })
        })
        .transpose()?;
    let juggle = top
        .table("juggle", JUGGLE_KEYS)?
        .map(|t| -> Result<_, ScenarioError> {
            Ok(RawJuggle {
                horizon: t.number("horizon")?,
                arena: t.numbers("arena")?,
            })
        })
        .transpose()?;
    let sequence = match top.table("sequence", SEQUENCE_KEYS)? {
        Some(t) => {
            let mut impacts = Vec::new();
            if !t.has("impacts") {
                return Err(t.missing("impacts"));
            }
            let list = t.tables("impacts", IMPACT_KEYS)?;
            for m in list {
                impacts.push(RawImpact {
                    quad: m.require("quad", m.integer("quad")?)?,
                    ball: m.require("ball", m.integer("ball")?)?,
                    knot: m.require("knot", m.integer("knot")?)?,
                    offset: m.number("offset")?,
                });
            }
            Some(RawSequence { impacts })
        }
        None => None,
    };
    Ok(RawScenario {
        name: top.require("name", top.string("name")?)?,
        description: top.string("description")?,
        world,
        quad_defaults,
        ball_defaults,
        quads,
        balls,
        task,
        plan,
        robustness,
        sequence,
        juggle,
    })
}
