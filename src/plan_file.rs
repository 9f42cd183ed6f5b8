//! Reading a `plan.json` for `volley evaluate`, trusting nothing in it.
//!
//! A plan may come from someone else: every field `evaluate` uses is
//! checked as a scenario's would be, with the same ranges and the shared
//! validators ([`task::ranges`], [`task::keys`], [`task::Task::validate`],
//! [`task::validate_impacts`], `CollocationSettings::validate`), before any
//! of it reaches the closed loop:
//!
//! * the file: a regular file ([`crate::input`]) of at most
//!   [`MAX_PLAN_BYTES`], JSON, `"format": "volley-plan/1"`;
//! * `planning.task`: every number in its range, the body counts;
//! * `planning.collocation`: the grid keys, `knots × bodies` capped;
//! * `planning.closed_loop`: `control_rate` in [1, 10⁵] Hz with at most
//!   10⁵ control samples over `duration_max`, `replan_time_limit`, the
//!   TVLQR weights, the simulator's settings and its work per second;
//! * `planning.ipopt`: the typed settings, and every stored option from
//!   the allow-list [`trajopt::ipopt::STORED_OPTIONS`] (never a file
//!   option), then checked by IPOPT itself;
//! * `candidates[i].sequence`: indices and interior knots of the task;
//! * `trajectory`: sizes of the task and grid, `t[0] = 0` and increasing
//!   within `duration_max`, states and inputs in range, its impacts those of
//!   the chosen sequence at their knots' times;
//! * `point`: the sizes of the NLP's layout, bound multipliers `>= 0`, its
//!   clearance groups pairs of existing bodies on existing intervals.
//!
//! Numbers read from JSON are finite (serde_json has no NaN or infinity).
//! The first failure is an [`EvaluateError::Invalid`]: the file, the JSON
//! path (`planning.closed_loop.control_rate`), the value and what was
//! expected (exit 2).

use std::collections::HashSet;
use std::path::Path;

use control::{ActivePlan, LoopSettings};
use serde::de::DeserializeOwned;
use serde_json::value::RawValue;
use serde_json::Value;
use task::ranges::{self, fmt_num, Rule};
use task::{keys, Impact, Task, TaskError};
use trajopt::{CollocationSettings, ContactMode, IpoptSettings, Pair, Trajectory, WarmStart};

use crate::evaluate::{EvaluateError, LoadedPlan};
use crate::plan::{PlanningDoc, PLAN_FORMAT};
use crate::scenario::MAX_CONTROL_SAMPLES;

/// Largest plan file `evaluate` reads, bytes (64 MiB: the largest plan of
/// the 16 tasks is under 2 MiB).
pub const MAX_PLAN_BYTES: u64 = 64 << 20;

/// Most candidates a plan may list (the sequencer's 64, the baseline, and room).
pub const MAX_PLAN_CANDIDATES: usize = 128;

/// A TVLQR weight (each diagonal entry of Q and R, the terminal scale).
const TVLQR_WEIGHT: Rule = Rule::above(0.0, 1e9, "");
/// A re-plan's own wall-clock budget.
const REPLAN_TIME_LIMIT: Rule = Rule::above(0.0, 86_400.0, "s");
/// The NLP's smallest approach speed at a planned impact.
const APPROACH_SPEED: Rule = Rule::closed(0.0, 100.0, "m/s");
/// The soft goals' weight of a plan made with them.
const TERMINAL_WEIGHT: Rule = Rule::above(0.0, 1e12, "1/m²");
/// The simulator's event tolerances (time, s; distance, m).
const EVENT_TOL: Rule = Rule::open(0.0, 1e-3, "");
/// The simulator's longest step.
const SIM_MAX_STEP: Rule = Rule::closed(1e-6, 1.0, "s");
/// Most simulator integration steps per simulated second (`sim_substeps ×
/// control_rate`, and `1 / sim_max_step`): the simulator's work per second
/// of a run is bounded as the control samples are.
const MAX_STEPS_PER_SECOND: f64 = 1e6;
/// Most simulator events of a run (`sim_max_events`).
const MAX_EVENTS: usize = 100_000;
/// Longest scenario name a plan may carry, bytes.
const MAX_NAME: usize = 256;
/// Slack on a planned input's bounds and a knot time's agreement (the
/// NLP's bounds hold exactly; its output is printed with 17 digits).
const SLACK: f64 = 1e-6;

/// Reads and checks the plan document at `path` (module documentation).
///
/// # Errors
/// [`EvaluateError`]: the file cannot be read, is not a regular file, is
/// too large, is not a Volley plan, or a field is out of range.
pub fn load(path: &Path) -> Result<LoadedPlan, EvaluateError> {
    let text = crate::input::read_capped(path, MAX_PLAN_BYTES, "plan").map_err(|e| match e {
        crate::input::InputError::Io(error) => EvaluateError::Read {
            path: path.to_path_buf(),
            error,
        },
        crate::input::InputError::TooLarge { size, limit } => EvaluateError::NotAPlan {
            path: path.to_path_buf(),
            reason: format!(
                "{size} bytes: expected a plan file of at most {} MiB ({limit} bytes)",
                limit >> 20
            ),
        },
        other => EvaluateError::Read {
            path: path.to_path_buf(),
            error: std::io::Error::other(other.to_string()),
        },
    })?;
    parse(&text, path)
}

/// Checks the plan document `text`; `path` names it in errors.
///
/// # Errors
/// As [`load`], but for the file itself.
pub fn parse(text: &str, path: &Path) -> Result<LoadedPlan, EvaluateError> {
    let checker = Checker { path };
    // The top level as raw sections: what `evaluate` does not use
    // (`simulation`) is skipped without being held, and each section is
    // size-checked before it is parsed, so a hostile file cannot make the
    // parse hold many times its size.
    let sections: Sections<'_> = serde_json::from_str(text).map_err(|e| {
        use serde_json::error::Category;
        match e.classify() {
            Category::Data => checker.not_a_plan(format!("expected a JSON object ({e})")),
            _ => checker.not_a_plan(format!(
                "not JSON ({e}, line {}, column {})",
                e.line(),
                e.column()
            )),
        }
    })?;
    let mut doc = serde_json::Map::new();
    for (key, raw, cap) in [
        ("format", sections.format, SMALL_SECTION),
        ("scenario", sections.scenario, SMALL_SECTION),
        ("chosen", sections.chosen, SMALL_SECTION),
        ("candidates", sections.candidates, CANDIDATES_SECTION),
        ("planning", sections.planning, PLANNING_SECTION),
        ("trajectory", sections.trajectory, TRAJECTORY_SECTION),
    ] {
        if let Some(raw) = raw {
            let value = checker.section(key, raw, cap)?;
            doc.insert(key.to_owned(), value);
        }
    }
    if let Some(raw) = sections.point {
        checker.cap("point", raw, POINT_SECTION)?;
    }
    checker.plan(&Value::Object(doc), sections.point)
}

/// The top-level keys of a plan that `evaluate` reads, as raw JSON text
/// (others are skipped).
#[derive(serde::Deserialize)]
struct Sections<'a> {
    #[serde(borrow, default)]
    format: Option<&'a RawValue>,
    #[serde(borrow, default)]
    scenario: Option<&'a RawValue>,
    #[serde(borrow, default)]
    chosen: Option<&'a RawValue>,
    #[serde(borrow, default)]
    candidates: Option<&'a RawValue>,
    #[serde(borrow, default)]
    planning: Option<&'a RawValue>,
    #[serde(borrow, default)]
    trajectory: Option<&'a RawValue>,
    #[serde(borrow, default)]
    point: Option<&'a RawValue>,
}

/// The point read straight into numbers (8 bytes each, not a JSON tree),
/// its groups kept raw until checked.
#[derive(serde::Deserialize)]
struct RawPoint<'a> {
    x: Vec<f64>,
    lambda: Vec<f64>,
    z_lower: Vec<f64>,
    z_upper: Vec<f64>,
    #[serde(borrow)]
    groups: &'a RawValue,
}

/// Largest `format`, `scenario` or `chosen`, bytes.
const SMALL_SECTION: usize = 4 << 10;
/// Largest `candidates` (128 candidates of 64 impacts take ~0.5 MB), bytes.
const CANDIDATES_SECTION: usize = 4 << 20;
/// Largest `planning` (a task of 16 + 16 bodies and the settings), bytes.
const PLANNING_SECTION: usize = 1 << 20;
/// Largest `trajectory` (`knots × bodies <= 1280` knots of states: ~1 MB), bytes.
const TRAJECTORY_SECTION: usize = 8 << 20;
/// Largest `point` (the primal–dual point, clearance rows included), bytes.
const POINT_SECTION: usize = 32 << 20;

/// The checks, with the file's name for errors.
struct Checker<'a> {
    path: &'a Path,
}

/// A JSON value's text in a message (shortened if long).
fn shown(v: &Value) -> String {
    let text = v.to_string();
    if text.chars().count() > 60 {
        let head: String = text.chars().take(57).collect();
        format!("{head}...")
    } else {
        text
    }
}

impl Checker<'_> {
    /// `raw` if it is at most `cap` bytes long.
    fn cap(&self, key: &str, raw: &RawValue, cap: usize) -> Result<(), EvaluateError> {
        let len = raw.get().len();
        if len > cap {
            return Err(self.invalid(
                key,
                format!("{len} bytes of JSON"),
                format!("at most {cap} bytes (no plan's {key} is larger)"),
            ));
        }
        Ok(())
    }

    /// The section `key` as a JSON value, if at most `cap` bytes long.
    fn section(&self, key: &str, raw: &RawValue, cap: usize) -> Result<Value, EvaluateError> {
        self.cap(key, raw, cap)?;
        serde_json::from_str(raw.get()).map_err(|e| self.invalid(key, "?", e.to_string()))
    }

    fn not_a_plan(&self, reason: String) -> EvaluateError {
        EvaluateError::NotAPlan {
            path: self.path.to_path_buf(),
            reason,
        }
    }

    fn invalid(
        &self,
        field: impl Into<String>,
        value: impl Into<String>,
        expected: impl Into<String>,
    ) -> EvaluateError {
        EvaluateError::Invalid {
            path: self.path.to_path_buf(),
            field: field.into(),
            value: value.into(),
            expected: expected.into(),
        }
    }

    /// The value at `field` (a key of `parent`), required.
    fn key<'v>(&self, parent: &'v Value, at: &str, key: &str) -> Result<&'v Value, EvaluateError> {
        let field = join(at, key);
        match parent.get(key) {
            Some(Value::Null) | None => Err(self.invalid(field, "null", "a value (it is missing)")),
            Some(v) => Ok(v),
        }
    }

    /// `value` as a `T`, or an error naming `field` with serde's reason.
    fn typed<T: DeserializeOwned>(&self, value: &Value, field: &str) -> Result<T, EvaluateError> {
        T::deserialize(value).map_err(|e| self.invalid(field, shown(value), e.to_string()))
    }

    /// An array at `field` of at most `max` entries.
    fn array<'v>(
        &self,
        value: &'v Value,
        field: &str,
        max: usize,
    ) -> Result<&'v [Value], EvaluateError> {
        match value {
            Value::Array(items) if items.len() <= max => Ok(items),
            Value::Array(items) => Err(self.invalid(
                field,
                format!("{} entries", items.len()),
                format!("at most {max} entries"),
            )),
            other => Err(self.invalid(field, shown(other), "an array")),
        }
    }

    fn number(
        &self,
        field: impl FnOnce() -> String,
        v: f64,
        rule: Rule,
    ) -> Result<(), EvaluateError> {
        if rule.holds(v) {
            Ok(())
        } else {
            Err(self.invalid(field(), fmt_num(v), rule.expected()))
        }
    }

    /// A task error of the task at `at`, its field mapped to the plan's path.
    fn task_error(&self, at: &str, e: TaskError) -> EvaluateError {
        match e {
            TaskError::Invalid {
                field,
                value,
                expected,
            } => self.invalid(task_path(at, &field), value, expected),
            other => self.invalid(at, "?", other.to_string()),
        }
    }

    fn plan(&self, doc: &Value, point_raw: Option<&RawValue>) -> Result<LoadedPlan, EvaluateError> {
        if !doc.is_object() {
            return Err(self.not_a_plan(format!("expected a JSON object, got {}", shown(doc))));
        }
        match doc.get("format").and_then(Value::as_str) {
            Some(PLAN_FORMAT) => {}
            Some(other) => {
                return Err(self.not_a_plan(format!("format = {other:?}, expected {PLAN_FORMAT:?}")))
            }
            None => return Err(self.not_a_plan(format!("no \"format\": {PLAN_FORMAT:?} key"))),
        }
        let name = match doc.get("scenario") {
            Some(Value::String(s)) if !s.is_empty() && s.len() <= MAX_NAME => s.clone(),
            Some(v) => {
                return Err(self.invalid(
                    "scenario",
                    shown(v),
                    format!("the scenario's name, a string of 1 to {MAX_NAME} bytes"),
                ))
            }
            None => return Err(self.invalid("scenario", "null", "the scenario's name")),
        };
        let planning_value = match doc.get("planning") {
            Some(Value::Null) | None => {
                return Err(self.not_a_plan("no \"planning\" (written by an older volley?)".into()))
            }
            Some(v) => v,
        };
        let planning = self.planning(planning_value)?;
        let task = &planning.task;
        let n = planning.collocation.knots;

        let candidates = self.array(
            self.key(doc, "", "candidates")?,
            "candidates",
            MAX_PLAN_CANDIDATES,
        )?;
        let mut sequences = Vec::with_capacity(candidates.len());
        for (i, c) in candidates.iter().enumerate() {
            let at = format!("candidates[{i}].sequence");
            let seq = self.sequence(
                self.key(c, &format!("candidates[{i}]"), "sequence")?,
                &at,
                task,
                n,
            )?;
            sequences.push(seq);
        }
        let chosen = match doc.get("chosen") {
            Some(Value::Null) | None => {
                return Err(self.not_a_plan("no chosen plan (\"chosen\" is null)".into()))
            }
            Some(v) => v,
        };
        let chosen_index = match chosen.as_u64() {
            Some(k) if (k as usize) < sequences.len() => k as usize,
            _ => {
                return Err(self.invalid(
                    "chosen",
                    shown(chosen),
                    format!(
                        "an index into candidates, 0..={} ({} listed)",
                        sequences.len().saturating_sub(1),
                        sequences.len()
                    ),
                ))
            }
        };
        let sequence = sequences.swap_remove(chosen_index);
        let trajectory_value = match doc.get("trajectory") {
            Some(Value::Null) | None => return Err(self.not_a_plan("no trajectory".into())),
            Some(v) => v,
        };
        let trajectory = self.trajectory(
            trajectory_value,
            task,
            &planning.collocation,
            &sequence,
            chosen_index,
        )?;
        let point_raw = match point_raw {
            Some(raw) if raw.get() != "null" => raw,
            _ => return Err(self.not_a_plan("no \"point\"".into())),
        };
        let point = self.point(point_raw, &planning, &sequence)?;
        let first = ActivePlan::from_parts(trajectory, point, &sequence, 0.0);
        Ok(LoadedPlan {
            name,
            planning,
            sequence,
            first,
        })
    }

    fn planning(&self, value: &Value) -> Result<PlanningDoc, EvaluateError> {
        let task: Task = self.typed(self.key(value, "planning", "task")?, "planning.task")?;
        task.validate()
            .map_err(|e| self.task_error("planning.task", e))?;
        let (nq, nb) = (task.model.quads.len(), task.model.balls.len());

        let at = "planning.collocation";
        let collocation: CollocationSettings =
            self.typed(self.key(value, "planning", "collocation")?, at)?;
        self.collocation(&collocation, &task)?;

        let at = "planning.closed_loop";
        let closed_loop: LoopSettings =
            self.typed(self.key(value, "planning", "closed_loop")?, at)?;
        self.closed_loop(&closed_loop, &task)?;

        let at = "planning.ipopt";
        let raw = self.key(value, "planning", "ipopt")?;
        let ipopt: IpoptSettings = self.typed(raw, at)?;
        let ipopt = self.ipopt(ipopt, raw)?;
        debug_assert!(nq > 0 && nb > 0);
        Ok(PlanningDoc {
            task,
            collocation,
            closed_loop,
            ipopt,
        })
    }

    fn collocation(&self, c: &CollocationSettings, task: &Task) -> Result<(), EvaluateError> {
        let at = "planning.collocation";
        let field = |name: &str| format!("{at}.{name}");
        let (nq, nb) = (task.model.quads.len(), task.model.balls.len());
        keys::KNOTS
            .check(c.knots)
            .and_then(|_| keys::check_grid_size(c.knots, nq + nb))
            .map_err(|e| self.task_error(at, e))?;
        self.number(
            || field("approach_speed_min"),
            c.approach_speed_min,
            APPROACH_SPEED,
        )?;
        if let trajopt::TerminalMode::Quadratic { weight } = c.terminal {
            self.number(
                || field("terminal.quadratic.weight"),
                weight,
                TERMINAL_WEIGHT,
            )?;
        }
        c.grid().validate().map_err(|e| self.task_error(at, e))?;
        keys::ROBUSTNESS_WEIGHT
            .check(c.robustness_weight)
            .and_then(|_| keys::GOAL_WEIGHT.check(c.goal_weight))
            .map_err(|e| self.task_error(at, e))?;
        if c.contact == ContactMode::Free {
            for (i, q) in task.model.quads.iter().enumerate() {
                if c.contact_margin >= q.half_width {
                    return Err(self.invalid(
                        field("contact_margin"),
                        fmt_num(c.contact_margin),
                        format!(
                            "less than every quad's half_width (planning.task.model.quads[{i}].half_width = {}) with contact = \"free\"",
                            fmt_num(q.half_width)
                        ),
                    ));
                }
            }
        }
        // The shared check, last: nothing above may have missed a key.
        c.validate()
            .map_err(|e| self.invalid(at, "?", e.to_string()))?;
        Ok(())
    }

    fn closed_loop(&self, s: &LoopSettings, task: &Task) -> Result<(), EvaluateError> {
        let at = "planning.closed_loop";
        let field = |name: &str| format!("{at}.{name}");
        self.number(
            || field("control_rate"),
            s.control_rate,
            ranges::CONTROL_RATE,
        )?;
        let samples = task.duration_max * s.control_rate;
        if samples > MAX_CONTROL_SAMPLES {
            return Err(self.invalid(
                field("control_rate"),
                fmt_num(s.control_rate),
                format!(
                    "planning.task.duration_max × {at}.control_rate <= {} samples, got {}",
                    ranges::short(MAX_CONTROL_SAMPLES),
                    ranges::short(samples.round())
                ),
            ));
        }
        self.number(
            || field("replan_time_limit"),
            s.replan_time_limit,
            REPLAN_TIME_LIMIT,
        )?;
        let t = &s.tvlqr;
        for (i, v) in t.tvlqr_q.iter().enumerate() {
            self.number(|| field(&format!("tvlqr.tvlqr_q[{i}]")), *v, TVLQR_WEIGHT)?;
        }
        for (i, v) in t.tvlqr_r.iter().enumerate() {
            self.number(|| field(&format!("tvlqr.tvlqr_r[{i}]")), *v, TVLQR_WEIGHT)?;
        }
        self.number(
            || field("tvlqr.tvlqr_qf_scale"),
            t.tvlqr_qf_scale,
            TVLQR_WEIGHT,
        )?;
        t.validate()
            .map_err(|e| self.invalid(field("tvlqr"), "?", e.to_string()))?;
        let sim = &s.sim;
        if !(1..=10_000).contains(&sim.sim_substeps) {
            return Err(self.invalid(
                field("sim.sim_substeps"),
                sim.sim_substeps.to_string(),
                "an integer in 1..=10000",
            ));
        }
        let per_second = sim.sim_substeps as f64 * s.control_rate;
        if per_second > MAX_STEPS_PER_SECOND {
            return Err(self.invalid(
                field("sim.sim_substeps"),
                sim.sim_substeps.to_string(),
                format!(
                    "sim_substeps × control_rate <= {} integration steps per second, got {}",
                    ranges::short(MAX_STEPS_PER_SECOND),
                    ranges::short(per_second)
                ),
            ));
        }
        self.number(|| field("sim.sim_max_step"), sim.sim_max_step, SIM_MAX_STEP)?;
        self.number(
            || field("sim.sim_event_time_tol"),
            sim.sim_event_time_tol,
            EVENT_TOL,
        )?;
        self.number(
            || field("sim.sim_event_distance_tol"),
            sim.sim_event_distance_tol,
            EVENT_TOL,
        )?;
        if !(1..=MAX_EVENTS).contains(&sim.sim_max_events) {
            return Err(self.invalid(
                field("sim.sim_max_events"),
                sim.sim_max_events.to_string(),
                format!("an integer in 1..={MAX_EVENTS}"),
            ));
        }
        sim.validate()
            .map_err(|e| self.invalid(field("sim"), "?", e.to_string()))?;
        Ok(())
    }

    fn ipopt(&self, s: IpoptSettings, raw: &Value) -> Result<IpoptSettings, EvaluateError> {
        let at = "planning.ipopt";
        if let Err(e) = s.validate() {
            return Err(match &e {
                trajopt::IpoptError::InvalidSetting { name, reason } => {
                    let value = raw.get(*name).map_or("?".to_owned(), shown);
                    let expected = reason
                        .split(", got ")
                        .next()
                        .unwrap_or(reason)
                        .trim_start_matches("must be ");
                    self.invalid(format!("{at}.{name}"), value, expected)
                }
                other => self.invalid(at, shown(raw), other.to_string()),
            });
        }
        if let Some(t) = s.ipopt_max_cpu_time {
            self.number(|| format!("{at}.ipopt_max_cpu_time"), t, ranges::TIME_LIMIT)?;
        }
        if s.ipopt_options.len() > trajopt::ipopt::STORED_OPTIONS.len() * 2 {
            return Err(self.invalid(
                format!("{at}.ipopt_options"),
                format!("{} entries", s.ipopt_options.len()),
                format!(
                    "at most {} entries",
                    trajopt::ipopt::STORED_OPTIONS.len() * 2
                ),
            ));
        }
        for (i, option) in s.ipopt_options.iter().enumerate() {
            trajopt::ipopt::check_stored_option(option).map_err(|expected| {
                self.invalid(
                    format!("{at}.ipopt_options[{i}]"),
                    serde_json::to_string(option).unwrap_or_else(|_| option.to_string()),
                    expected,
                )
            })?;
        }
        // IPOPT's own check of the values (ranges, types), before any work.
        trajopt::ipopt::check_options(&s).map_err(|e| {
            self.invalid(
                format!("{at}.ipopt_options"),
                s.ipopt_options
                    .iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join(" "),
                format!("options IPOPT accepts ({e})"),
            )
        })
    }

    fn sequence(
        &self,
        value: &Value,
        at: &str,
        task: &Task,
        knots: usize,
    ) -> Result<Vec<Impact>, EvaluateError> {
        let items = self.array(value, at, keys::MAX_IMPACTS.max)?;
        let mut out = Vec::with_capacity(items.len());
        for (m, item) in items.iter().enumerate() {
            let here = format!("{at}[{m}]");
            for key in ["quad", "ball", "knot"] {
                let v = self.key(item, &here, key)?;
                if v.as_u64().is_none() {
                    return Err(self.invalid(join(&here, key), shown(v), "an integer >= 0"));
                }
            }
            let imp: Impact = self.typed(item, &here)?;
            if let Some(s) = imp.offset {
                self.number(|| format!("{here}.offset"), s, ranges::OFFSET)?;
            }
            out.push(imp);
        }
        task::validate_impacts(task, &out, knots).map_err(|e| match e {
            TaskError::Invalid {
                field,
                value,
                expected,
            } => self.invalid(impact_path(at, &field), value, expected),
            other => self.invalid(at, "?", other.to_string()),
        })?;
        Ok(out)
    }

    fn trajectory(
        &self,
        value: &Value,
        task: &Task,
        collocation: &CollocationSettings,
        sequence: &[Impact],
        chosen: usize,
    ) -> Result<Trajectory, EvaluateError> {
        self.trajectory_sizes(value, (task, collocation), (sequence, chosen))?;
        let tr: Trajectory = self.typed(value, "trajectory")?;
        self.knot_times(&tr, task, collocation)?;
        self.samples(&tr, task)?;
        self.trajectory_impacts(&tr, task, sequence, chosen)?;
        Ok(tr)
    }

    /// The trajectory's array sizes, checked before the typed read so that
    /// it holds no more than the task's grid.
    fn trajectory_sizes(
        &self,
        value: &Value,
        (task, collocation): (&Task, &CollocationSettings),
        (sequence, chosen): (&[Impact], usize),
    ) -> Result<(), EvaluateError> {
        let at = "trajectory";
        let n = collocation.knots;
        let (nq, nb) = (task.model.quads.len(), task.model.balls.len());
        let t = self.array(self.key(value, at, "t")?, "trajectory.t", n + 1)?;
        if t.len() != n + 1 {
            return Err(self.invalid(
                "trajectory.t",
                format!("{} entries", t.len()),
                format!("planning.collocation.knots + 1 = {} knot times", n + 1),
            ));
        }
        for (key, bodies) in [("quads", nq), ("inputs", nq), ("balls", nb)] {
            let field = format!("{at}.{key}");
            let per_body = self.array(self.key(value, at, key)?, &field, bodies)?;
            if per_body.len() != bodies {
                return Err(self.invalid(
                    &field,
                    format!("{} entries", per_body.len()),
                    format!("one per body of planning.task ({bodies})"),
                ));
            }
            for (i, samples) in per_body.iter().enumerate() {
                let f = format!("{field}[{i}]");
                let s = self.array(samples, &f, n + 1)?;
                if s.len() != n + 1 {
                    return Err(self.invalid(
                        &f,
                        format!("{} entries", s.len()),
                        format!("one per knot ({})", n + 1),
                    ));
                }
            }
        }
        let impacts = self.array(
            self.key(value, at, "impacts")?,
            "trajectory.impacts",
            sequence.len(),
        )?;
        if impacts.len() != sequence.len() {
            return Err(self.invalid(
                "trajectory.impacts",
                format!("{} entries", impacts.len()),
                format!(
                    "one per impact of the chosen sequence candidates[{chosen}].sequence ({})",
                    sequence.len()
                ),
            ));
        }
        Ok(())
    }

    /// Knot times: from 0, increasing, each step within the grid's bounds,
    /// within the task's window.
    fn knot_times(
        &self,
        tr: &Trajectory,
        task: &Task,
        collocation: &CollocationSettings,
    ) -> Result<(), EvaluateError> {
        let n = collocation.knots;
        if tr.t[0] != 0.0 {
            return Err(self.invalid("trajectory.t[0]", fmt_num(tr.t[0]), "0"));
        }
        for k in 1..=n {
            if tr.t[k] <= tr.t[k - 1] {
                return Err(self.invalid(
                    format!("trajectory.t[{k}]"),
                    fmt_num(tr.t[k]),
                    format!(
                        "increasing knot times, > trajectory.t[{}] = {}",
                        k - 1,
                        fmt_num(tr.t[k - 1])
                    ),
                ));
            }
        }
        // Every step within the grid's bounds, as the NLP made it.
        let (h_min, h_max) = (
            collocation.h_min * (1.0 - SLACK),
            collocation.h_max * (1.0 + SLACK),
        );
        for k in 1..=n {
            let h = tr.t[k] - tr.t[k - 1];
            if !(h_min..=h_max).contains(&h) {
                return Err(self.invalid(
                    format!("trajectory.t[{k}]"),
                    fmt_num(tr.t[k]),
                    format!(
                        "a step from trajectory.t[{}] in [h_min, h_max] = [{}, {}] s of \
                         planning.collocation, got {}",
                        k - 1,
                        fmt_num(collocation.h_min),
                        fmt_num(collocation.h_max),
                        ranges::short(h)
                    ),
                ));
            }
        }
        let horizon = task.duration_max * (1.0 + SLACK);
        if tr.t[n] > horizon {
            return Err(self.invalid(
                format!("trajectory.t[{n}]"),
                fmt_num(tr.t[n]),
                format!(
                    "<= planning.task.duration_max = {}",
                    fmt_num(task.duration_max)
                ),
            ));
        }
        Ok(())
    }

    /// Every state in range, every input within its thrust bounds.
    fn samples(&self, tr: &Trajectory, task: &Task) -> Result<(), EvaluateError> {
        for (i, xs) in tr.quads.iter().enumerate() {
            for (k, x) in xs.iter().enumerate() {
                self.state(
                    &format!("trajectory.quads[{i}][{k}]"),
                    x.as_slice(),
                    &ranges::QUAD_STATE,
                )?;
            }
        }
        for (j, xs) in tr.balls.iter().enumerate() {
            for (k, x) in xs.iter().enumerate() {
                self.state(
                    &format!("trajectory.balls[{j}][{k}]"),
                    x.as_slice(),
                    &ranges::BALL_STATE,
                )?;
            }
        }
        for (i, us) in tr.inputs.iter().enumerate() {
            let max = task.model.quads[i].thrust_max;
            let rule = Rule::closed(-SLACK, max + SLACK, "N");
            for (k, u) in us.iter().enumerate() {
                for (r, v) in u.iter().enumerate() {
                    if !rule.holds(*v) {
                        return Err(self.invalid(
                            format!("trajectory.inputs[{i}][{k}][{r}]"),
                            fmt_num(*v),
                            format!("a thrust in [0, thrust_max = {}] N", fmt_num(max)),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// Its impacts are the chosen sequence's, in knot order, at their
    /// knots' times, on the top face, with states in range.
    fn trajectory_impacts(
        &self,
        tr: &Trajectory,
        task: &Task,
        sequence: &[Impact],
        chosen: usize,
    ) -> Result<(), EvaluateError> {
        let mut sorted = sequence.to_vec();
        sorted.sort_by_key(|m| m.knot);
        for (m, (rec, want)) in tr.impacts.iter().zip(&sorted).enumerate() {
            let here = format!("trajectory.impacts[{m}]");
            for (key, got, expected) in [
                ("quad", rec.quad, want.quad),
                ("ball", rec.ball, want.ball),
                ("knot", rec.knot, want.knot),
            ] {
                if got != expected {
                    return Err(self.invalid(
                        format!("{here}.{key}"),
                        got.to_string(),
                        format!(
                            "{expected}, the {key} of impact {m} (in knot order) of the chosen sequence candidates[{chosen}].sequence"
                        ),
                    ));
                }
            }
            let tk = tr.t[rec.knot];
            if (rec.t - tk).abs() > SLACK * tk.abs().max(1.0) {
                return Err(self.invalid(
                    format!("{here}.t"),
                    fmt_num(rec.t),
                    format!(
                        "its knot's time trajectory.t[{}] = {}",
                        rec.knot,
                        fmt_num(tk)
                    ),
                ));
            }
            let w = task.model.quads[rec.quad].half_width;
            if !(rec.offset.is_finite() && rec.offset.abs() <= w) {
                return Err(self.invalid(
                    format!("{here}.offset"),
                    fmt_num(rec.offset),
                    format!(
                        "a point on the quad's top face, |offset| <= half_width = {}",
                        fmt_num(w)
                    ),
                ));
            }
            self.state(
                &format!("{here}.quad_pre"),
                rec.quad_pre.as_slice(),
                &ranges::QUAD_STATE,
            )?;
            self.state(
                &format!("{here}.quad_post"),
                rec.quad_post.as_slice(),
                &ranges::QUAD_STATE,
            )?;
            self.state(
                &format!("{here}.ball_pre"),
                rec.ball_pre.as_slice(),
                &ranges::BALL_STATE,
            )?;
            self.state(
                &format!("{here}.ball_post"),
                rec.ball_post.as_slice(),
                &ranges::BALL_STATE,
            )?;
        }
        Ok(())
    }

    fn state(&self, field: &str, values: &[f64], rules: &[Rule]) -> Result<(), EvaluateError> {
        for (i, (v, rule)) in values.iter().zip(rules).enumerate() {
            self.number(|| format!("{field}[{i}]"), *v, *rule)?;
        }
        Ok(())
    }

    fn point(
        &self,
        raw: &RawValue,
        planning: &PlanningDoc,
        sequence: &[Impact],
    ) -> Result<WarmStart, EvaluateError> {
        let task = &planning.task;
        let (nq, nb) = (task.model.quads.len(), task.model.balls.len());
        let n = planning.collocation.knots;
        let point: RawPoint<'_> = serde_json::from_str(raw.get()).map_err(|e| {
            let message = e.to_string();
            let message = message
                .rsplit_once(" at line ")
                .map_or(message.as_str(), |(m, _)| m)
                .to_owned();
            self.invalid("point", "{...}", message)
        })?;
        self.cap("point.groups", point.groups, TRAJECTORY_SECTION)?;
        let groups_value: Value = serde_json::from_str(point.groups.get())
            .map_err(|e| self.invalid("point.groups", "?", e.to_string()))?;
        let groups_value = &groups_value;
        let most_groups = (nq * nb + nb * nb + nq * nq) * n;
        let groups: Vec<trajopt::Group> = {
            let items = self.array(groups_value, "point.groups", most_groups)?;
            let mut out = Vec::with_capacity(items.len());
            let mut seen = HashSet::new();
            for (g, item) in items.iter().enumerate() {
                let here = format!("point.groups[{g}]");
                let group: trajopt::Group = self.typed(item, &here)?;
                let fits = match group.pair {
                    Pair::QuadBall { quad, ball } => quad < nq && ball < nb,
                    Pair::BallBall { a, b } => a < b && b < nb,
                    Pair::QuadQuad { a, b } => a < b && b < nq,
                    Pair::QuadGround { .. } | Pair::BallGround { .. } => false,
                };
                if !fits {
                    return Err(self.invalid(
                        format!("{here}.pair"),
                        shown(&item["pair"]),
                        format!(
                            "two distinct bodies of planning.task (quad < {nq}, ball < {nb}, a < b), not the ground"
                        ),
                    ));
                }
                if group.interval >= n {
                    return Err(self.invalid(
                        format!("{here}.interval"),
                        group.interval.to_string(),
                        format!("a knot interval in 0..={} (knots = {n})", n - 1),
                    ));
                }
                if !seen.insert(group) {
                    return Err(self.invalid(here, shown(item), "each clearance group once"));
                }
                out.push(group);
            }
            out
        };
        let layout = trajopt::layout::Layout::new(n, nq, nb, sequence)
            .with_step_ties(planning.collocation.steps == trajopt::StepMode::PerSegment)
            .with_groups(&groups);
        let len = layout.len();
        for (key, values) in [
            ("x", &point.x),
            ("z_lower", &point.z_lower),
            ("z_upper", &point.z_upper),
        ] {
            if values.len() != len {
                return Err(self.invalid(
                    format!("point.{key}"),
                    format!("{} entries", values.len()),
                    format!("one per variable of the plan's NLP ({len})"),
                ));
            }
        }
        // One multiplier per row: the rows are fewer than twice the
        // variables besides the clearance rows (at most 24 per group);
        // the warm start itself falls back to the physics guess when the
        // count does not fit exactly.
        let most_rows = 4 * len + 24 * groups.len() + 1024;
        if point.lambda.len() > most_rows {
            return Err(self.invalid(
                "point.lambda",
                format!("{} entries", point.lambda.len()),
                format!("one per row of the plan's NLP, at most {most_rows}"),
            ));
        }
        let point = WarmStart {
            x: point.x,
            lambda: point.lambda,
            z_lower: point.z_lower,
            z_upper: point.z_upper,
            groups,
        };
        for (key, z) in [("z_lower", &point.z_lower), ("z_upper", &point.z_upper)] {
            if let Some(k) = z.iter().position(|v| *v < 0.0) {
                return Err(self.invalid(
                    format!("point.{key}[{k}]"),
                    fmt_num(z[k]),
                    "a bound multiplier >= 0",
                ));
            }
        }
        Ok(point)
    }
}

/// `at.key`, or `key` at the top level.
fn join(at: &str, key: &str) -> String {
    if at.is_empty() {
        key.to_owned()
    } else {
        format!("{at}.{key}")
    }
}

/// A [`task::validate_impacts`] field (`impacts[2].knot`) as the plan's
/// path (`candidates[0].sequence[2].knot`).
fn impact_path(at: &str, field: &str) -> String {
    match field.strip_prefix("impacts") {
        Some(rest) => format!("{at}{rest}"),
        None => join(at, field),
    }
}

/// A [`Task::validate`] field, named as a scenario names it
/// (`quads[0].start[1]`, `world.gravity`, `task.duration_max`), as the
/// plan's JSON path under `at` (`planning.task.start.quads[0][1]`,
/// `planning.task.model.world.gravity`, `planning.task.duration_max`).
fn task_path(at: &str, field: &str) -> String {
    if let Some(rest) = field.strip_prefix("task.") {
        return format!("{at}.{rest}");
    }
    if let Some(rest) = field.strip_prefix("world.") {
        return format!("{at}.model.world.{rest}");
    }
    for body in ["quads", "balls"] {
        let Some(rest) = field.strip_prefix(body) else {
            continue;
        };
        let Some(close) = rest.find(']') else {
            return format!("{at}.model.{field}");
        };
        let (index, tail) = rest.split_at(close + 1);
        let tail = tail.strip_prefix('.').unwrap_or(tail);
        let goals = if body == "quads" {
            "quad_goals"
        } else {
            "ball_goals"
        };
        return match tail.split_once('[').map_or((tail, ""), |(k, i)| (k, i)) {
            ("start", i) => format!("{at}.start.{body}{index}[{i}"),
            ("goal", i) if body == "quads" => format!("{at}.{goals}{index}[{i}"),
            ("goal", i) => format!("{at}.{goals}{index}.position[{i}"),
            ("goal_velocity", i) => format!("{at}.{goals}{index}.velocity[{i}"),
            ("tolerance" | "velocity_tolerance", _) => format!("{at}.{goals}{index}.{tail}"),
            ("", _) => format!("{at}.model.{body}{index}"),
            _ => format!("{at}.model.{body}{index}.{tail}"),
        };
    }
    // `quads`, `balls`, `start.quads`, `quad_goals`, ...: counts.
    match field {
        "quads" | "balls" => format!("{at}.model.{field}"),
        _ => join(at, field),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn task_fields_map_to_json_paths() {
        let at = "planning.task";
        for (field, path) in [
            ("world.gravity", "planning.task.model.world.gravity"),
            ("task.duration_max", "planning.task.duration_max"),
            ("quads[0].mass", "planning.task.model.quads[0].mass"),
            ("quads[1].start[2]", "planning.task.start.quads[1][2]"),
            ("balls[0].start[3]", "planning.task.start.balls[0][3]"),
            ("quads[0].goal[1]", "planning.task.quad_goals[0][1]"),
            (
                "balls[2].goal[0]",
                "planning.task.ball_goals[2].position[0]",
            ),
            (
                "balls[0].goal_velocity[1]",
                "planning.task.ball_goals[0].velocity[1]",
            ),
            (
                "balls[0].tolerance",
                "planning.task.ball_goals[0].tolerance",
            ),
            (
                "balls[0].restitution",
                "planning.task.model.balls[0].restitution",
            ),
            ("quads", "planning.task.model.quads"),
            ("start.balls", "planning.task.start.balls"),
            ("quad_goals", "planning.task.quad_goals"),
        ] {
            assert_eq!(task_path(at, field), path, "{field}");
        }
        assert_eq!(
            impact_path("candidates[0].sequence", "impacts[2].knot"),
            "candidates[0].sequence[2].knot"
        );
    }
}
