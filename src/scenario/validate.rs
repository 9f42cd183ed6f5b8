//! Validation: the file's raw values ([`super::raw`]), range by range,
//! into a [`Scenario`]: [`Validator::scenario`] checks each number's range
//! and the values against each other, resolves the parameter defaults and
//! builds the typed scenario.

use std::collections::HashMap;
use std::path::Path;

use control::{ReplanRule, RobustnessSettings};
use nalgebra::Vector2;
use sim::geometry::{self, Pair};
use sim::{BallParams, BallState, Model, QuadParams, QuadState, SceneState, World};
use task::{BallGoal, ContactMode, Impact, Task};

use super::raw::{
    RawBallParams, RawJuggle, RawPlan, RawQuadParams, RawRobustness, RawScenario, RawSequence,
    RawTask, RawWorld,
};
use super::reader::Integer;
use super::{
    PlanSettings, Scenario, ScenarioError, MAX_BALLS, MAX_CONTROL_SAMPLES, MAX_KNOT_BODIES,
    MAX_QUADS,
};
use task::keys;
use task::ranges::*;

// ---------------------------------------------------------------------------
// Ranges: raw → Scenario.

pub(super) use task::ranges::fmt_num;

/// `v` rounded to 1e-9, so that computed values print short (`5.6`, not `5.6000000000000005`).
fn rounded(v: f64) -> f64 {
    (v * 1e9).round() / 1e9
}

fn fmt_array(values: &[f64]) -> String {
    let items: Vec<String> = values.iter().map(|v| fmt_num(*v)).collect();
    format!("[{}]", items.join(", "))
}

fn plural(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

pub(super) struct Validator<'a> {
    pub(super) path: &'a Path,
}

impl Validator<'_> {
    fn invalid(
        &self,
        field: impl Into<String>,
        value: Option<String>,
        expected: impl Into<String>,
    ) -> ScenarioError {
        ScenarioError::Invalid {
            path: self.path.to_path_buf(),
            field: field.into(),
            value,
            expected: expected.into(),
        }
    }

    fn number(&self, field: &str, v: f64, rule: Rule) -> Result<f64, ScenarioError> {
        if rule.holds(v) {
            Ok(v)
        } else {
            Err(self.invalid(field, Some(fmt_num(v)), rule.expected()))
        }
    }

    /// `value` checked against `rule` if given, else `default`.
    fn optional(
        &self,
        field: &str,
        value: Option<f64>,
        default: f64,
        rule: Rule,
    ) -> Result<f64, ScenarioError> {
        value.map_or(Ok(default), |v| self.number(field, v, rule))
    }

    /// An array of exactly `N` numbers, entry `i` in `rules[i]`; `layout`
    /// names its entries.
    fn array<const N: usize>(
        &self,
        field: &str,
        values: &[f64],
        layout: &str,
        rules: &[Rule; N],
    ) -> Result<[f64; N], ScenarioError> {
        let out: [f64; N] = values.try_into().map_err(|_| {
            self.invalid(
                field,
                Some(fmt_array(values)),
                format!("{N} numbers {layout}, got {}", values.len()),
            )
        })?;
        for (i, (v, rule)) in out.iter().zip(rules).enumerate() {
            self.number(&format!("{field}[{i}]"), *v, *rule)?;
        }
        Ok(out)
    }

    /// An integer in `lo..=hi`; `what` describes it.
    fn integer(
        &self,
        field: &str,
        v: &Integer,
        lo: usize,
        hi: usize,
        what: &str,
        note: &str,
    ) -> Result<usize, ScenarioError> {
        let out_of_range = |shown: String| {
            self.invalid(field, Some(shown), format!("{what} in {lo}..={hi}{note}"))
        };
        match v {
            Integer::Value(v) => match usize::try_from(*v) {
                Ok(u) if (lo..=hi).contains(&u) => Ok(u),
                _ => Err(out_of_range(v.to_string())),
            },
            Integer::Huge(text) => Err(out_of_range(text.clone())),
        }
    }

    pub(super) fn scenario(&self, raw: RawScenario) -> Result<Scenario, ScenarioError> {
        let name = self.name(&raw.name)?;
        let world = self.world(raw.world)?;
        let quad_defaults = self.quad_params(
            "quad_defaults",
            &raw.quad_defaults.unwrap_or_default(),
            QuadParams::default(),
        )?;
        let ball_defaults = self.ball_params(
            "ball_defaults",
            &raw.ball_defaults.unwrap_or_default(),
            BallParams::default(),
        )?;

        self.count("quads", raw.quads.len(), MAX_QUADS, "quad", "[[quads]]")?;
        self.count("balls", raw.balls.len(), MAX_BALLS, "ball", "[[balls]]")?;

        let mut model = Model {
            world,
            quads: Vec::with_capacity(raw.quads.len()),
            balls: Vec::with_capacity(raw.balls.len()),
        };
        let mut start = SceneState::default();
        let mut quad_goals = Vec::with_capacity(raw.quads.len());
        for (i, q) in raw.quads.iter().enumerate() {
            let p = format!("quads[{i}]");
            model
                .quads
                .push(self.quad_params(&p, &q.params, quad_defaults)?);
            let s = self.array::<6>(
                &format!("{p}.start"),
                &q.start,
                "[x, y, θ, ẋ, ẏ, θ̇]",
                &QUAD_STATE,
            )?;
            start.quads.push(QuadState::from(s));
            let goal = match &q.goal {
                Some(g) => Some(QuadState::from(self.array::<6>(
                    &format!("{p}.goal"),
                    g,
                    "[x, y, θ, ẋ, ẏ, θ̇]",
                    &QUAD_STATE,
                )?)),
                None => None,
            };
            quad_goals.push(goal);
        }
        let mut ball_goals = Vec::with_capacity(raw.balls.len());
        for (j, b) in raw.balls.iter().enumerate() {
            let p = format!("balls[{j}]");
            model
                .balls
                .push(self.ball_params(&p, &b.params, ball_defaults)?);
            let s =
                self.array::<4>(&format!("{p}.start"), &b.start, "[x, y, ẋ, ẏ]", &BALL_STATE)?;
            start.balls.push(BallState::from(s));
            let position = Vector2::from(self.array::<2>(
                &format!("{p}.goal"),
                &b.goal,
                "[x, y]",
                &[COORDINATE; 2],
            )?);
            let tolerance =
                self.optional(&format!("{p}.tolerance"), b.tolerance, 0.05, TOLERANCE)?;
            let velocity = match &b.goal_velocity {
                Some(v) => Some(Vector2::from(self.array::<2>(
                    &format!("{p}.goal_velocity"),
                    v,
                    "[ẋ, ẏ]",
                    &[SPEED; 2],
                )?)),
                None => None,
            };
            let velocity_tolerance = self.optional(
                &format!("{p}.velocity_tolerance"),
                b.velocity_tolerance,
                0.5,
                VELOCITY_TOLERANCE,
            )?;
            ball_goals.push(BallGoal {
                position,
                tolerance,
                velocity,
                velocity_tolerance,
                apex: false,
            });
        }

        let (duration_min, duration_max) = self.task(&raw.task)?;
        let plan = self.plan(
            &raw.plan.unwrap_or_default(),
            (duration_min, duration_max),
            (model.quads.len(), model.balls.len()),
        )?;
        self.contact_margin(&plan, &model)?;
        let robustness = self.robustness(&raw.robustness.unwrap_or_default())?;
        let juggle = self.juggle(&raw.juggle.unwrap_or_default())?;
        let sequence = match &raw.sequence {
            Some(seq) => Some(self.sequence(seq, &plan, &model)?),
            None => None,
        };

        self.start_state(&model, &start)?;
        self.goals(&model, &quad_goals, &ball_goals)?;

        let task = Task {
            model,
            start,
            quad_goals,
            ball_goals,
            duration_min,
            duration_max,
        };
        // The one check the NLP and the sequencer make too: the fields
        // above were checked one by one with the same rules (for messages
        // that name the file's own keys), so this only fails if the two
        // drift apart.
        task.validate().map_err(|e| self.task_error(e))?;
        Ok(Scenario {
            path: self.path.to_path_buf(),
            name,
            description: raw.description,
            task,
            plan,
            robustness,
            sequence,
            juggle,
        })
    }

    fn juggle(&self, raw: &RawJuggle) -> Result<control::JuggleSettings, ScenarioError> {
        let d = control::JuggleSettings::default();
        let horizon = self.optional("juggle.horizon", raw.horizon, d.horizon, JUGGLE_HORIZON)?;
        let arena = match &raw.arena {
            None => d.arena,
            Some(v) => {
                let a = self.array("juggle.arena", v, "[x_min, x_max]", &[COORDINATE; 2])?;
                if a[0] >= a[1] {
                    return Err(self.invalid(
                        "juggle.arena",
                        Some(fmt_array(v)),
                        "[x_min, x_max] with x_min < x_max",
                    ));
                }
                a
            }
        };
        Ok(control::JuggleSettings {
            horizon,
            arena,
            ..d
        })
    }

    /// A [`task::TaskError`] as the file's error.
    fn task_error(&self, e: task::TaskError) -> ScenarioError {
        match e {
            task::TaskError::Invalid {
                field,
                value,
                expected,
            } => self.invalid(field, Some(value), expected),
            other => self.invalid(other.field().to_string(), None, other.to_string()),
        }
    }

    fn name(&self, name: &str) -> Result<String, ScenarioError> {
        let ok = !name.is_empty()
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if ok {
            Ok(name.to_string())
        } else {
            Err(self.invalid(
                "name",
                Some(format!("{name:?}")),
                "a non-empty name of letters, digits, '-' and '_'",
            ))
        }
    }

    fn world(&self, raw: Option<RawWorld>) -> Result<World, ScenarioError> {
        let d = World::default();
        let Some(raw) = raw else { return Ok(d) };
        Ok(World {
            gravity: self.optional("world.gravity", raw.gravity, d.gravity, GRAVITY)?,
            ground: self.optional("world.ground", raw.ground, d.ground, COORDINATE)?,
        })
    }

    fn quad_params(
        &self,
        table: &str,
        raw: &RawQuadParams,
        base: QuadParams,
    ) -> Result<QuadParams, ScenarioError> {
        let f = |key: &str, v: Option<f64>, d: f64, rule: Rule| {
            self.optional(&format!("{table}.{key}"), v, d, rule)
        };
        Ok(QuadParams {
            mass: f("mass", raw.mass, base.mass, MASS)?,
            inertia: f("inertia", raw.inertia, base.inertia, INERTIA)?,
            arm: f("arm", raw.arm, base.arm, SIZE)?,
            half_width: f("half_width", raw.half_width, base.half_width, SIZE)?,
            half_height: f("half_height", raw.half_height, base.half_height, SIZE)?,
            thrust_max: f("thrust_max", raw.thrust_max, base.thrust_max, THRUST)?,
            pitch_max: f("pitch_max", raw.pitch_max, base.pitch_max, PITCH_MAX)?,
        })
    }

    fn ball_params(
        &self,
        table: &str,
        raw: &RawBallParams,
        base: BallParams,
    ) -> Result<BallParams, ScenarioError> {
        let f = |key: &str, v: Option<f64>, d: f64, rule: Rule| {
            self.optional(&format!("{table}.{key}"), v, d, rule)
        };
        Ok(BallParams {
            mass: f("mass", raw.mass, base.mass, MASS)?,
            radius: f("radius", raw.radius, base.radius, SIZE)?,
            restitution: f(
                "restitution",
                raw.restitution,
                base.restitution,
                RESTITUTION,
            )?,
        })
    }

    fn count(
        &self,
        field: &str,
        n: usize,
        max: usize,
        what: &str,
        table: &str,
    ) -> Result<(), ScenarioError> {
        if (1..=max).contains(&n) {
            Ok(())
        } else {
            Err(self.invalid(
                field,
                None,
                format!(
                    "between 1 and {max} {what}s (one {table} table each, at most {max}), got {n}"
                ),
            ))
        }
    }

    /// `(duration_min, duration_max)`.
    fn task(&self, raw: &RawTask) -> Result<(f64, f64), ScenarioError> {
        let duration_max = self.number("task.duration_max", raw.duration_max, DURATION)?;
        let duration_min =
            self.optional("task.duration_min", raw.duration_min, 0.0, DURATION_MIN)?;
        if duration_min > duration_max {
            return Err(self.invalid(
                "task.duration_min",
                Some(fmt_num(duration_min)),
                format!("<= task.duration_max = {}", fmt_num(duration_max)),
            ));
        }
        Ok((duration_min, duration_max))
    }

    fn plan(
        &self,
        raw: &RawPlan,
        window: (f64, f64),
        bodies: (usize, usize),
    ) -> Result<PlanSettings, ScenarioError> {
        let d = PlanSettings::default();
        let (knots, h_min, h_max) = self.grid(raw, &d, window, bodies)?;
        let max_impacts = self.plan_int(&raw.max_impacts, d.max_impacts, keys::MAX_IMPACTS)?;
        let candidates = self.plan_int(&raw.candidates, d.candidates, keys::CANDIDATES)?;
        let control_rate = self.control_rate(raw, &d, window.1)?;
        let goal_margin = self.optional(
            "plan.goal_margin",
            raw.goal_margin,
            d.goal_margin,
            keys::GOAL_MARGIN.rule,
        )?;
        let length = |key: keys::NumKey, v: Option<f64>, default: f64| {
            self.optional(&format!("plan.{}", key.name), v, default, key.rule)
        };
        let (replan, contact) = self.modes(raw, &d)?;
        let time_limit =
            self.optional("plan.time_limit", raw.time_limit, d.time_limit, TIME_LIMIT)?;
        Ok(PlanSettings {
            knots,
            h_min,
            h_max,
            max_impacts,
            candidates,
            control_rate,
            replan,
            goal_margin,
            contact,
            contact_margin: length(keys::CONTACT_MARGIN, raw.contact_margin, d.contact_margin)?,
            quad_separation: length(
                keys::QUAD_SEPARATION,
                raw.quad_separation,
                d.quad_separation,
            )?,
            clearance: length(keys::CLEARANCE, raw.clearance, d.clearance)?,
            time_limit,
            robustness_weight: self.optional(
                "plan.robustness_weight",
                raw.robustness_weight,
                d.robustness_weight,
                keys::ROBUSTNESS_WEIGHT.rule,
            )?,
            goal_weight: self.optional(
                "plan.goal_weight",
                raw.goal_weight,
                d.goal_weight,
                keys::GOAL_WEIGHT.rule,
            )?,
            steps: d.steps,
        })
    }

    /// `[plan]` integer key `key`: `v` in its bounds, else its default.
    fn plan_int(
        &self,
        v: &Option<Integer>,
        default: usize,
        key: keys::IntKey,
    ) -> Result<usize, ScenarioError> {
        v.as_ref().map_or(Ok(default), |v| {
            self.integer(
                &format!("plan.{}", key.name),
                v,
                key.min,
                key.max,
                "an integer",
                "",
            )
        })
    }

    /// `(knots, h_min, h_max)`: each in its range, and a grid that can
    /// reach the duration window and is not too large for the bodies.
    fn grid(
        &self,
        raw: &RawPlan,
        d: &PlanSettings,
        (duration_min, duration_max): (f64, f64),
        (quads, balls): (usize, usize),
    ) -> Result<(usize, f64, f64), ScenarioError> {
        let knots = self.plan_int(&raw.knots, d.knots, keys::KNOTS)?;
        let h_min = self.optional("plan.h_min", raw.h_min, d.h_min, keys::H_MIN.rule)?;
        let h_max = self.optional("plan.h_max", raw.h_max, d.h_max, keys::H_MAX.rule)?;
        if h_min > h_max {
            return Err(self.invalid(
                "plan.h_min",
                Some(fmt_num(h_min)),
                format!("<= plan.h_max = {}", fmt_num(h_max)),
            ));
        }
        // The grid's duration lies in [knots·h_min, knots·h_max]; it must meet
        // [duration_min, duration_max]. A relative slack absorbs rounding
        // (80 × 0.05 is not exactly 4.0).
        let slack = 1e-12;
        let n = knots as f64;
        if n * h_max < duration_min * (1.0 - slack) {
            return Err(self.invalid(
                "plan.knots, plan.h_max",
                Some(format!("{knots}, {}", fmt_num(h_max))),
                format!(
                    "knots × h_max >= task.duration_min = {} s, got {} s (the grid cannot reach the duration window)",
                    fmt_num(duration_min),
                    fmt_num(rounded(n * h_max))
                ),
            ));
        }
        if n * h_min > duration_max * (1.0 + slack) {
            return Err(self.invalid(
                "plan.knots, plan.h_min",
                Some(format!("{knots}, {}", fmt_num(h_min))),
                format!(
                    "knots × h_min <= task.duration_max = {} s, got {} s (the grid cannot reach the duration window)",
                    fmt_num(duration_max),
                    fmt_num(rounded(n * h_min))
                ),
            ));
        }
        let bodies = quads + balls;
        if knots * bodies > MAX_KNOT_BODIES {
            return Err(self.invalid(
                "plan.knots",
                Some(knots.to_string()),
                format!(
                    "plan.knots × bodies (quads + balls = {bodies}) <= {MAX_KNOT_BODIES}, got {} \
                     (the largest collocation problems that solve in about 10 s)",
                    knots * bodies
                ),
            ));
        }
        Ok((knots, h_min, h_max))
    }

    /// `plan.control_rate` in its range, with at most
    /// [`MAX_CONTROL_SAMPLES`] samples over `duration_max`.
    fn control_rate(
        &self,
        raw: &RawPlan,
        d: &PlanSettings,
        duration_max: f64,
    ) -> Result<f64, ScenarioError> {
        let control_rate = self.optional(
            "plan.control_rate",
            raw.control_rate,
            d.control_rate,
            CONTROL_RATE,
        )?;
        let samples = duration_max * control_rate;
        if samples > MAX_CONTROL_SAMPLES {
            return Err(self.invalid(
                "plan.control_rate",
                Some(fmt_num(control_rate)),
                format!(
                    "task.duration_max × plan.control_rate <= {} samples, got {}",
                    short(MAX_CONTROL_SAMPLES),
                    short(samples.round())
                ),
            ));
        }
        Ok(control_rate)
    }

    /// `(plan.replan, plan.contact)`, each one of its names.
    fn modes(
        &self,
        raw: &RawPlan,
        d: &PlanSettings,
    ) -> Result<(ReplanRule, ContactMode), ScenarioError> {
        let replan = match raw.replan.as_deref() {
            None => d.replan,
            Some("round") => ReplanRule::Round,
            Some("impact") => ReplanRule::Impact,
            Some("never") => ReplanRule::Never,
            Some(other) => {
                return Err(self.invalid(
                    "plan.replan",
                    Some(format!("{other:?}")),
                    "one of \"round\", \"impact\", \"never\"",
                ))
            }
        };
        let contact = match raw.contact.as_deref() {
            None => d.contact,
            Some("free") => ContactMode::Free,
            Some("center") => ContactMode::Center,
            Some(other) => {
                return Err(self.invalid(
                    "plan.contact",
                    Some(format!("{other:?}")),
                    "one of \"free\", \"center\"",
                ))
            }
        };
        Ok((replan, contact))
    }

    /// A free contact point must fit on every quad's top face.
    fn contact_margin(&self, plan: &PlanSettings, model: &Model) -> Result<(), ScenarioError> {
        if plan.contact != ContactMode::Free {
            return Ok(());
        }
        for (i, q) in model.quads.iter().enumerate() {
            if plan.contact_margin >= q.half_width {
                return Err(self.invalid(
                    "plan.contact_margin",
                    Some(fmt_num(plan.contact_margin)),
                    format!(
                        "less than every quad's half_width (quads[{i}].half_width = {}) with plan.contact = \"free\"",
                        fmt_num(q.half_width)
                    ),
                ));
            }
        }
        Ok(())
    }

    fn robustness(&self, raw: &RawRobustness) -> Result<RobustnessSettings, ScenarioError> {
        let d = RobustnessSettings::default();
        let trials = raw.trials.as_ref().map_or(Ok(d.trials), |v| {
            self.integer("robustness.trials", v, 0, 10_000, "an integer", "")
        })?;
        let seed = match &raw.seed {
            None => d.seed,
            Some(Integer::Value(v)) if *v >= 0 => *v as u64,
            Some(Integer::Value(v)) => {
                return Err(self.invalid("robustness.seed", Some(v.to_string()), "an integer >= 0"))
            }
            Some(Integer::Huge(text)) => {
                return Err(self.invalid(
                    "robustness.seed",
                    Some(text.clone()),
                    format!("an integer in 0..={}", i64::MAX),
                ))
            }
        };
        let sigma = |field: &str, v: Option<f64>, default: f64, rule: Rule| {
            self.optional(field, v, default, rule)
        };
        Ok(RobustnessSettings {
            trials,
            seed,
            start_position: sigma(
                "robustness.start_position",
                raw.start_position,
                d.start_position,
                SIGMA_POSITION,
            )?,
            start_velocity: sigma(
                "robustness.start_velocity",
                raw.start_velocity,
                d.start_velocity,
                SIGMA_VELOCITY,
            )?,
            restitution: sigma(
                "robustness.restitution",
                raw.restitution,
                d.restitution,
                SIGMA_RELATIVE,
            )?,
            thrust: sigma("robustness.thrust", raw.thrust, d.thrust, SIGMA_RELATIVE)?,
        })
    }

    fn sequence(
        &self,
        raw: &RawSequence,
        plan: &PlanSettings,
        model: &Model,
    ) -> Result<Vec<Impact>, ScenarioError> {
        let (quads, balls) = (model.quads.len(), model.balls.len());
        if raw.impacts.len() > plan.max_impacts {
            return Err(self.invalid(
                "sequence.impacts",
                None,
                format!(
                    "at most plan.max_impacts = {} impacts, got {}",
                    plan.max_impacts,
                    raw.impacts.len()
                ),
            ));
        }
        let mut out: Vec<Impact> = Vec::with_capacity(raw.impacts.len());
        let mut by_ball: HashMap<(usize, usize), usize> = HashMap::new();
        let mut by_quad: HashMap<(usize, usize), usize> = HashMap::new();
        for (i, imp) in raw.impacts.iter().enumerate() {
            let p = format!("sequence.impacts[{i}]");
            let quad = self.integer(
                &format!("{p}.quad"),
                &imp.quad,
                0,
                quads.saturating_sub(1),
                "a quad index",
                &format!(" (the scenario has {})", plural(quads, "quad", "quads")),
            )?;
            let ball = self.integer(
                &format!("{p}.ball"),
                &imp.ball,
                0,
                balls.saturating_sub(1),
                "a ball index",
                &format!(" (the scenario has {})", plural(balls, "ball", "balls")),
            )?;
            if plan.knots < 2 {
                return Err(self.invalid(
                    format!("{p}.knot"),
                    Some(match &imp.knot {
                        Integer::Value(v) => v.to_string(),
                        Integer::Huge(text) => text.clone(),
                    }),
                    format!(
                        "an interior knot of the grid, but plan.knots = {} has none",
                        plan.knots
                    ),
                ));
            }
            let knot = self.integer(
                &format!("{p}.knot"),
                &imp.knot,
                1,
                plan.knots - 1,
                "an interior knot",
                &format!(" (plan.knots = {})", plan.knots),
            )?;
            let offset = match imp.offset {
                None => None,
                Some(v) => {
                    let w = model.quads[quad].half_width;
                    let field = format!("{p}.offset");
                    let v = self.number(&field, v, OFFSET)?;
                    if v.abs() > w {
                        return Err(self.invalid(
                            field,
                            Some(fmt_num(v)),
                            format!(
                                "a point on quad {quad}'s top face, |offset| <= its half_width = {} m",
                                fmt_num(w)
                            ),
                        ));
                    }
                    // The NLP keeps a contact `contact_margin` inside the
                    // face's ends (README, "Input ranges"); a pinned offset
                    // beyond that is refused here rather than found
                    // infeasible after seconds of solving.
                    let inside = (w - plan.contact_margin).max(0.0);
                    if v.abs() > inside + 1e-12 {
                        return Err(self.invalid(
                            field,
                            Some(fmt_num(v)),
                            format!(
                                "a point at least plan.contact_margin = {} m inside the ends of quad {quad}'s top face, |offset| <= half_width − contact_margin = {} m",
                                fmt_num(plan.contact_margin),
                                fmt_num(rounded(inside))
                            ),
                        ));
                    }
                    Some(v)
                }
            };
            let spec = Impact {
                quad,
                ball,
                knot,
                offset,
            };
            let shown = format!("{{ quad = {quad}, ball = {ball}, knot = {knot} }}");
            if let Some(prev) = by_ball.insert((ball, knot), i) {
                return Err(self.invalid(
                    p,
                    Some(shown),
                    format!("at most one impact per (ball, knot), but sequence.impacts[{prev}] also has ball {ball} at knot {knot}"),
                ));
            }
            if let Some(prev) = by_quad.insert((quad, knot), i) {
                return Err(self.invalid(
                    p,
                    Some(shown),
                    format!("at most one impact per (quad, knot), but sequence.impacts[{prev}] also has quad {quad} at knot {knot}"),
                ));
            }
            out.push(spec);
        }
        Ok(out)
    }

    fn start_state(&self, model: &Model, start: &SceneState) -> Result<(), ScenarioError> {
        let found = geometry::overlaps(model, start);
        let Some(first) = found.first() else {
            return Ok(());
        };
        let ground = format!(
            "the ground (world.ground = {})",
            fmt_num(model.world.ground)
        );
        let (a, b, expected) = match first.pair {
            Pair::QuadBall { quad, ball } => (
                format!("quads[{quad}].start"),
                format!("balls[{ball}].start"),
                "the bodies apart at the start",
            ),
            Pair::BallBall { a, b } => (
                format!("balls[{a}].start"),
                format!("balls[{b}].start"),
                "the bodies apart at the start",
            ),
            Pair::QuadQuad { a, b } => (
                format!("quads[{a}].start"),
                format!("quads[{b}].start"),
                "the bodies apart at the start",
            ),
            Pair::QuadGround { quad } => (
                format!("quads[{quad}].start"),
                ground,
                "every body above the ground at the start",
            ),
            Pair::BallGround { ball } => (
                format!("balls[{ball}].start"),
                ground,
                "every body above the ground at the start",
            ),
        };
        let more = match found.len() {
            1 => String::new(),
            n => format!(
                " ({} more overlapping {})",
                n - 1,
                if n == 2 { "pair" } else { "pairs" }
            ),
        };
        Err(ScenarioError::Overlap {
            path: self.path.to_path_buf(),
            first: a,
            second: b,
            distance: first.distance,
            expected: format!("{expected}{more}"),
        })
    }

    /// Goals the bodies could never reach without touching the ground (a
    /// failure) are errors: a quad goal whose lowest corner is at or below
    /// the ground, a ball goal centre at or below `ground + radius`.
    fn goals(
        &self,
        model: &Model,
        quad_goals: &[Option<QuadState>],
        ball_goals: &[BallGoal],
    ) -> Result<(), ScenarioError> {
        let ground = model.world.ground;
        for (i, (params, goal)) in model.quads.iter().zip(quad_goals).enumerate() {
            let Some(goal) = goal else { continue };
            let (clearance, _) = geometry::quad_ground(&model.world, params, goal);
            if clearance <= 0.0 {
                return Err(self.invalid(
                    format!("quads[{i}].goal"),
                    Some(fmt_array(goal.as_slice())),
                    format!(
                        "the quad above the ground (world.ground = {}), but its lowest corner is {:.4} m from it",
                        fmt_num(ground),
                        clearance
                    ),
                ));
            }
        }
        for (j, (params, goal)) in model.balls.iter().zip(ball_goals).enumerate() {
            let floor = ground + params.radius;
            if goal.position[1] <= floor {
                return Err(self.invalid(
                    format!("balls[{j}].goal"),
                    Some(fmt_array(goal.position.as_slice())),
                    format!(
                        "a centre above world.ground + radius = {} m (the ball must not touch the ground)",
                        fmt_num(floor)
                    ),
                ));
            }
        }
        Ok(())
    }
}
