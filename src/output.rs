//! Output documents (shared/spec/plan-format.md) and the task verdict.
//!
//! * [`SimulationDoc`]: the plan format's `simulation` object, built from a
//!   [`SimLog`] and the scenario; [`SimulationFile`] wraps it as the
//!   document `volley simulate` writes.
//! * [`judge`]: the verdict of scenario-format.md ("achieved"): at the final
//!   time every ball is inside its goal box (and its velocity box, where
//!   given), and the run reached its end (no ground contact, no quad–quad
//!   contact, no other termination).
//! * [`write_json`]: writes any document after [`check_finite`] has made sure
//!   it holds no NaN or infinity (serde_json would silently write `null`).

use std::fmt::{self, Display};
use std::path::{Path, PathBuf};

use serde::ser::{self, Serialize};
use sim::hybrid::{Event, EventKind, SimLog, SimStatus, Termination};
use trajopt::SolveStatus;

use crate::scenario::Scenario;

/// The `format` key of the document `volley simulate` writes.
pub const SIMULATION_FORMAT: &str = "volley-simulation/1";

/// Why a document could not be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OutputError {
    /// A number of the document is NaN or infinite.
    #[error("{field} = {value}: expected every number of the document to be finite")]
    NonFinite {
        /// Where in the document, e.g. `simulation.balls[0][12][3]`.
        field: String,
        /// The offending value.
        value: f64,
    },
    /// The document could not be serialised.
    #[error("cannot serialise the document: {0}")]
    Serialize(String),
    /// The file could not be written.
    #[error("{}: cannot write: {error}", .path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
}

/// One replanning of the closed loop (plan-format.md, `simulation.replans`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Replan {
    /// Time at which the replan started, s.
    pub t: f64,
    /// Wall-clock time of the whole re-plan, s: warm start, NLP set-up,
    /// IPOPT and the new TVLQR gains (0 when it could not be set up).
    pub seconds: f64,
    /// How the solve ended (`"solved"`, `"infeasible"`, `"iteration_limit"`, `"error"`).
    pub status: SolveStatus,
    /// IPOPT iterations of the re-plan (extra key).
    pub iterations: usize,
}

/// The plan format's `simulation` object: samples at the control rate, the
/// events, the replans and the verdict.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SimulationDoc {
    /// Sample times, s.
    pub t: Vec<f64>,
    /// Per quad, its state `[x, y, θ, ẋ, ẏ, θ̇]` at each sample.
    pub quads: Vec<Vec<[f64; 6]>>,
    /// Per quad, the input `[u1, u2]` held from each sample on, N.
    pub inputs: Vec<Vec<[f64; 2]>>,
    /// Per ball, its state `[x, y, ẋ, ẏ]` at each sample.
    pub balls: Vec<Vec<[f64; 4]>>,
    /// Every event, in time order.
    pub events: Vec<Event>,
    /// Every replan, in time order (none for open-loop runs).
    pub replans: Vec<Replan>,
    /// Per ball, its distance from its goal position at the final time, m.
    pub ball_errors: Vec<f64>,
    /// Whether the task was achieved (see [`judge`]).
    pub achieved: bool,
    /// Why not, as a sentence; `None` when achieved.
    pub failure: Option<String>,
}

impl SimulationDoc {
    /// The document of a run: the log's samples and events, judged by [`judge`].
    pub fn new(scenario: &Scenario, log: &SimLog, status: &SimStatus) -> Self {
        let verdict = judge(scenario, log, status);
        Self {
            t: log.t.clone(),
            quads: log
                .quads
                .iter()
                .map(|xs| xs.iter().map(|x| (*x).into()).collect())
                .collect(),
            inputs: log
                .inputs
                .iter()
                .map(|us| us.iter().map(|u| (*u).into()).collect())
                .collect(),
            balls: log
                .balls
                .iter()
                .map(|xs| xs.iter().map(|x| (*x).into()).collect())
                .collect(),
            events: log.events.clone(),
            replans: Vec::new(),
            ball_errors: verdict.ball_errors,
            achieved: verdict.achieved,
            failure: verdict.failure,
        }
    }

    /// The same document with its replans.
    #[must_use]
    pub fn with_replans(mut self, replans: Vec<Replan>) -> Self {
        self.replans = replans;
        self
    }
}

/// The document `volley simulate` writes (`simulation.json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SimulationFile {
    /// [`SIMULATION_FORMAT`].
    pub format: &'static str,
    /// The scenario's name.
    pub scenario: String,
    /// The controller that ran, e.g. `"hover"`.
    pub controller: String,
    /// The requested final time, s.
    pub duration: f64,
    /// Whether the task was achieved (copy of `simulation.achieved`).
    pub achieved: bool,
    /// Why not (copy of `simulation.failure`).
    pub failure: Option<String>,
    /// The run.
    pub simulation: SimulationDoc,
}

impl SimulationFile {
    /// Wraps the document of a run of `controller` for `duration` seconds.
    pub fn new(scenario: &Scenario, controller: &str, duration: f64, doc: SimulationDoc) -> Self {
        Self {
            format: SIMULATION_FORMAT,
            scenario: scenario.name.clone(),
            controller: controller.to_owned(),
            duration,
            achieved: doc.achieved,
            failure: doc.failure.clone(),
            simulation: doc,
        }
    }
}

/// The verdict on a run (scenario-format.md, "achieved").
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    /// Every ball inside its goal (and velocity) box at the final time, and
    /// the run reached its end without a ground or quad–quad contact.
    pub achieved: bool,
    /// Why not, as one sentence; `None` when achieved.
    pub failure: Option<String>,
    /// Per ball, its distance from its goal position at the final time, m.
    pub ball_errors: Vec<f64>,
}

/// Judges a run against the scenario's goals.
///
/// The final time is the log's last sample. A run that ended early (ground,
/// quad–quad contact, non-finite input, too many events) is not achieved,
/// whatever the balls' positions; nor is one with a ground or quad–quad event
/// in its log. Otherwise every ball must satisfy `|x − gx| ≤ tol` and
/// `|y − gy| ≤ tol`, and, where the goal has a velocity,
/// `|ẋ − gẋ| ≤ vtol` and `|ẏ − gẏ| ≤ vtol`. The full boxes are used
/// (`plan.goal_margin` only shrinks the boxes plans aim for).
pub fn judge(scenario: &Scenario, log: &SimLog, status: &SimStatus) -> Verdict {
    let finals: Vec<Option<[f64; 4]>> = log
        .balls
        .iter()
        .map(|xs| xs.last().map(|x| (*x).into()))
        .collect();
    let ball_errors: Vec<f64> = scenario
        .ball_goals
        .iter()
        .zip(&finals)
        .map(|(goal, x)| match x {
            Some(x) => (x[0] - goal.position[0]).hypot(x[1] - goal.position[1]),
            None => f64::NAN,
        })
        .collect();

    let mut failures: Vec<String> = Vec::new();
    if let SimStatus::Terminated { t, reason } = status {
        failures.push(termination_sentence(*t, reason, &log.events));
    } else if let Some(e) = log
        .events
        .iter()
        .find(|e| matches!(e.kind, EventKind::Ground | EventKind::QuadQuad))
    {
        failures.push(event_sentence(e));
    }
    if failures.is_empty() {
        if log.t.is_empty() || finals.len() != scenario.ball_goals.len() {
            failures.push("the simulation recorded no final state".to_owned());
        }
        for (j, (goal, x)) in scenario.ball_goals.iter().zip(&finals).enumerate() {
            let Some(x) = x else {
                failures.push(format!("ball {j} has no final state"));
                continue;
            };
            let in_box = (x[0] - goal.position[0]).abs() <= goal.tolerance
                && (x[1] - goal.position[1]).abs() <= goal.tolerance;
            if !in_box {
                failures.push(format!(
                    "ball {j} ended {:.3} m from its goal, outside its {} m box",
                    ball_errors[j], goal.tolerance
                ));
                continue;
            }
            if let Some(v) = goal.velocity {
                let in_vbox = (x[2] - v[0]).abs() <= goal.velocity_tolerance
                    && (x[3] - v[1]).abs() <= goal.velocity_tolerance;
                if !in_vbox {
                    failures.push(format!(
                        "ball {j} ended with velocity [{:.3}, {:.3}] m/s, outside its {} m/s box \
                         around [{}, {}]",
                        x[2], x[3], goal.velocity_tolerance, v[0], v[1]
                    ));
                }
            }
        }
    }
    let failure = (!failures.is_empty()).then(|| failures.join("; "));
    Verdict {
        achieved: failure.is_none(),
        failure,
        ball_errors,
    }
}

fn body_name(body: &str) -> String {
    body.replacen(':', " ", 1)
}

fn event_sentence(e: &Event) -> String {
    let names: Vec<String> = e.bodies.iter().map(|b| body_name(&b.to_string())).collect();
    match e.kind {
        EventKind::Ground => format!(
            "{} touched the ground at t = {:.3} s",
            names.join(" and "),
            e.t
        ),
        EventKind::QuadQuad => format!("{} touched at t = {:.3} s", names.join(" and "), e.t),
        _ => format!("{} collided at t = {:.3} s", names.join(" and "), e.t),
    }
}

fn termination_sentence(t: f64, reason: &Termination, events: &[Event]) -> String {
    let last_of = |kind: EventKind| events.iter().rev().find(|e| e.kind == kind);
    match reason {
        Termination::Ground => last_of(EventKind::Ground).map_or_else(
            || format!("a body touched the ground at t = {t:.3} s"),
            event_sentence,
        ),
        Termination::QuadQuad => last_of(EventKind::QuadQuad).map_or_else(
            || format!("two quads touched at t = {t:.3} s"),
            event_sentence,
        ),
        other => format!("the run stopped at t = {t:.3} s: {other}"),
    }
}

/// Checks that every number `value` serialises is finite; the error names
/// the first that is not by its path in the document.
pub fn check_finite<T: Serialize + ?Sized>(value: &T) -> Result<(), OutputError> {
    let mut walker = Walker { path: Vec::new() };
    match value.serialize(&mut walker) {
        Ok(()) => Ok(()),
        Err(WalkError::NonFinite { field, value }) => Err(OutputError::NonFinite { field, value }),
        Err(WalkError::Custom(message)) => Err(OutputError::Serialize(message)),
    }
}

/// Writes `value` as JSON (one line, then a newline) to `path`, after
/// [`check_finite`]. The file is written to a temporary sibling first and
/// renamed, so a reader never sees a partial document.
pub fn write_json<T: Serialize + ?Sized>(path: &Path, value: &T) -> Result<(), OutputError> {
    check_finite(value)?;
    let mut text =
        serde_json::to_string(value).map_err(|e| OutputError::Serialize(e.to_string()))?;
    text.push('\n');
    let write_err = |error| OutputError::Write {
        path: path.to_path_buf(),
        error,
    };
    let mut tmp_name = path.file_name().unwrap_or_default().to_os_string();
    tmp_name.push(".tmp");
    let tmp = path.with_file_name(tmp_name);
    std::fs::write(&tmp, text).map_err(write_err)?;
    std::fs::rename(&tmp, path).map_err(|error| {
        let _ = std::fs::remove_file(&tmp);
        write_err(error)
    })
}

// ---------------------------------------------------------------------------
// The finiteness check: a serde serializer that only looks at the numbers.

enum Segment {
    Key(String),
    Index(usize),
}

struct Walker {
    path: Vec<Segment>,
}

impl Walker {
    fn float(&self, value: f64) -> Result<(), WalkError> {
        if value.is_finite() {
            return Ok(());
        }
        let mut field = String::new();
        for segment in &self.path {
            match segment {
                Segment::Key(k) if field.is_empty() => field.push_str(k),
                Segment::Key(k) => {
                    field.push('.');
                    field.push_str(k);
                }
                Segment::Index(i) => field.push_str(&format!("[{i}]")),
            }
        }
        if field.is_empty() {
            field.push_str("the document");
        }
        Err(WalkError::NonFinite { field, value })
    }

    fn within<T: Serialize + ?Sized>(
        &mut self,
        segment: Segment,
        value: &T,
    ) -> Result<(), WalkError> {
        self.path.push(segment);
        let result = value.serialize(&mut *self);
        self.path.pop();
        result
    }
}

#[derive(Debug)]
enum WalkError {
    NonFinite { field: String, value: f64 },
    Custom(String),
}

impl Display for WalkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WalkError::NonFinite { field, value } => write!(f, "{field} = {value}"),
            WalkError::Custom(message) => f.write_str(message),
        }
    }
}

impl std::error::Error for WalkError {}

impl ser::Error for WalkError {
    fn custom<T: Display>(msg: T) -> Self {
        WalkError::Custom(msg.to_string())
    }
}

struct Compound<'a> {
    walker: &'a mut Walker,
    index: usize,
    key: Option<String>,
}

impl<'a> Compound<'a> {
    fn new(walker: &'a mut Walker) -> Self {
        Self {
            walker,
            index: 0,
            key: None,
        }
    }

    fn element<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), WalkError> {
        let i = self.index;
        self.index += 1;
        self.walker.within(Segment::Index(i), value)
    }
}

macro_rules! ignore {
    ($($name:ident: $ty:ty),* $(,)?) => {
        $(fn $name(self, _v: $ty) -> Result<(), WalkError> { Ok(()) })*
    };
}

impl<'a> ser::Serializer for &'a mut Walker {
    type Ok = ();
    type Error = WalkError;
    type SerializeSeq = Compound<'a>;
    type SerializeTuple = Compound<'a>;
    type SerializeTupleStruct = Compound<'a>;
    type SerializeTupleVariant = Compound<'a>;
    type SerializeMap = Compound<'a>;
    type SerializeStruct = Compound<'a>;
    type SerializeStructVariant = Compound<'a>;

    ignore!(
        serialize_bool: bool,
        serialize_i8: i8,
        serialize_i16: i16,
        serialize_i32: i32,
        serialize_i64: i64,
        serialize_i128: i128,
        serialize_u8: u8,
        serialize_u16: u16,
        serialize_u32: u32,
        serialize_u64: u64,
        serialize_u128: u128,
        serialize_char: char,
        serialize_str: &str,
        serialize_bytes: &[u8],
    );

    fn serialize_f32(self, v: f32) -> Result<(), WalkError> {
        self.float(f64::from(v))
    }

    fn serialize_f64(self, v: f64) -> Result<(), WalkError> {
        self.float(v)
    }

    fn serialize_none(self) -> Result<(), WalkError> {
        Ok(())
    }

    fn serialize_some<T: Serialize + ?Sized>(self, value: &T) -> Result<(), WalkError> {
        value.serialize(self)
    }

    fn serialize_unit(self) -> Result<(), WalkError> {
        Ok(())
    }

    fn serialize_unit_struct(self, _name: &'static str) -> Result<(), WalkError> {
        Ok(())
    }

    fn serialize_unit_variant(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
    ) -> Result<(), WalkError> {
        Ok(())
    }

    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _name: &'static str,
        value: &T,
    ) -> Result<(), WalkError> {
        value.serialize(self)
    }

    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _name: &'static str,
        _index: u32,
        variant: &'static str,
        value: &T,
    ) -> Result<(), WalkError> {
        self.within(Segment::Key(variant.to_owned()), value)
    }

    fn serialize_seq(self, _len: Option<usize>) -> Result<Compound<'a>, WalkError> {
        Ok(Compound::new(self))
    }

    fn serialize_tuple(self, _len: usize) -> Result<Compound<'a>, WalkError> {
        Ok(Compound::new(self))
    }

    fn serialize_tuple_struct(
        self,
        _name: &'static str,
        _len: usize,
    ) -> Result<Compound<'a>, WalkError> {
        Ok(Compound::new(self))
    }

    fn serialize_tuple_variant(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
        _len: usize,
    ) -> Result<Compound<'a>, WalkError> {
        Ok(Compound::new(self))
    }

    fn serialize_map(self, _len: Option<usize>) -> Result<Compound<'a>, WalkError> {
        Ok(Compound::new(self))
    }

    fn serialize_struct(self, _name: &'static str, _len: usize) -> Result<Compound<'a>, WalkError> {
        Ok(Compound::new(self))
    }

    fn serialize_struct_variant(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
        _len: usize,
    ) -> Result<Compound<'a>, WalkError> {
        Ok(Compound::new(self))
    }
}

impl ser::SerializeSeq for Compound<'_> {
    type Ok = ();
    type Error = WalkError;

    fn serialize_element<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), WalkError> {
        self.element(value)
    }

    fn end(self) -> Result<(), WalkError> {
        Ok(())
    }
}

impl ser::SerializeTuple for Compound<'_> {
    type Ok = ();
    type Error = WalkError;

    fn serialize_element<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), WalkError> {
        self.element(value)
    }

    fn end(self) -> Result<(), WalkError> {
        Ok(())
    }
}

impl ser::SerializeTupleStruct for Compound<'_> {
    type Ok = ();
    type Error = WalkError;

    fn serialize_field<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), WalkError> {
        self.element(value)
    }

    fn end(self) -> Result<(), WalkError> {
        Ok(())
    }
}

impl ser::SerializeTupleVariant for Compound<'_> {
    type Ok = ();
    type Error = WalkError;

    fn serialize_field<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), WalkError> {
        self.element(value)
    }

    fn end(self) -> Result<(), WalkError> {
        Ok(())
    }
}

impl ser::SerializeMap for Compound<'_> {
    type Ok = ();
    type Error = WalkError;

    fn serialize_key<T: Serialize + ?Sized>(&mut self, key: &T) -> Result<(), WalkError> {
        key.serialize(&mut *self.walker)?;
        self.key = Some(match serde_json::to_value(key) {
            Ok(serde_json::Value::String(s)) => s,
            Ok(other) => other.to_string(),
            Err(_) => "?".to_owned(),
        });
        Ok(())
    }

    fn serialize_value<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), WalkError> {
        let key = self.key.take().unwrap_or_else(|| "?".to_owned());
        self.walker.within(Segment::Key(key), value)
    }

    fn end(self) -> Result<(), WalkError> {
        Ok(())
    }
}

impl ser::SerializeStruct for Compound<'_> {
    type Ok = ();
    type Error = WalkError;

    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        key: &'static str,
        value: &T,
    ) -> Result<(), WalkError> {
        self.walker.within(Segment::Key(key.to_owned()), value)
    }

    fn end(self) -> Result<(), WalkError> {
        Ok(())
    }
}

impl ser::SerializeStructVariant for Compound<'_> {
    type Ok = ();
    type Error = WalkError;

    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        key: &'static str,
        value: &T,
    ) -> Result<(), WalkError> {
        self.walker.within(Segment::Key(key.to_owned()), value)
    }

    fn end(self) -> Result<(), WalkError> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    #[derive(serde::Serialize)]
    struct Doc {
        name: &'static str,
        samples: Vec<[f64; 2]>,
        extra: BTreeMap<String, Option<f64>>,
    }

    fn doc(bad: f64) -> Doc {
        let mut extra = BTreeMap::new();
        extra.insert("ok".to_owned(), None);
        extra.insert("score".to_owned(), Some(1.5));
        Doc {
            name: "d",
            samples: vec![[0.0, 1.0], [2.0, bad]],
            extra,
        }
    }

    #[test]
    fn finite_documents_pass() {
        assert!(check_finite(&doc(3.0)).is_ok());
    }

    #[test]
    fn non_finite_numbers_are_named_by_path() {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            match check_finite(&doc(bad)) {
                Err(OutputError::NonFinite { field, .. }) => assert_eq!(field, "samples[1][1]"),
                other => panic!("expected NonFinite, got {other:?}"),
            }
        }
        let mut d = doc(0.0);
        d.extra.insert("score".to_owned(), Some(f64::NAN));
        match check_finite(&d) {
            Err(OutputError::NonFinite { field, .. }) => assert_eq!(field, "extra.score"),
            other => panic!("expected NonFinite, got {other:?}"),
        }
    }

    #[test]
    fn write_json_refuses_non_finite_and_writes_nothing() {
        let dir = std::env::temp_dir().join(format!("volley-output-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("create dir");
        let path = dir.join("doc.json");
        let err = write_json(&path, &doc(f64::NAN)).expect_err("NaN must be refused");
        assert!(err.to_string().contains("samples[1][1] = NaN"), "{err}");
        assert!(!path.exists());
        write_json(&path, &doc(4.0)).expect("write");
        let text = std::fs::read_to_string(&path).expect("read back");
        let value: serde_json::Value = serde_json::from_str(&text).expect("parse");
        assert_eq!(value["samples"][1][1], 4.0);
        let _ = std::fs::remove_dir_all(&dir);
    }

    const SCENARIO: &str = r#"name = "judge"
[[quads]]
start = [-1.0, 0.4, 0.0, 0.0, 0.0, 0.0]
[[quads]]
start = [1.0, 0.4, 0.0, 0.0, 0.0, 0.0]
[[balls]]
start = [0.0, 1.0, 0.0, 0.0]
goal = [0.0, 1.0]
tolerance = 0.05
[[balls]]
start = [0.5, 1.0, 0.0, 0.0]
goal = [0.5, 1.0]
goal_velocity = [0.0, 0.0]
velocity_tolerance = 0.5
[task]
duration_max = 4.0
"#;

    fn scenario() -> Scenario {
        crate::scenario::parse(SCENARIO, Path::new("judge.toml")).expect("valid scenario")
    }

    /// A log with one sample at t = 1 and the balls' final states.
    fn log(b0: [f64; 4], b1: [f64; 4]) -> SimLog {
        let q = sim::QuadState::zeros();
        SimLog {
            t: vec![1.0],
            quads: vec![vec![q], vec![q]],
            inputs: vec![vec![sim::QuadInput::zeros()]; 2],
            balls: vec![vec![b0.into()], vec![b1.into()]],
            events: Vec::new(),
        }
    }

    #[test]
    fn judge_uses_the_full_boxes() {
        let s = scenario();
        // Near the edge of the position box (well outside the plans' 25 %
        // margin) and on the edge of the velocity box: achieved.
        let v = judge(
            &s,
            &log([0.049, 0.951, 3.0, 3.0], [0.5, 1.0, 0.5, -0.5]),
            &SimStatus::ReachedEnd,
        );
        assert!(v.achieved, "{:?}", v.failure);
        assert!((v.ball_errors[0] - 0.049_f64.hypot(0.049)).abs() < 1e-15);
        assert_eq!(v.ball_errors[1], 0.0);
        // Outside both.
        let v = judge(
            &s,
            &log([0.0, 1.132, 0.0, 0.0], [0.5, 1.0, 0.6, 0.0]),
            &SimStatus::ReachedEnd,
        );
        assert!(!v.achieved);
        assert_eq!(
            v.failure.as_deref(),
            Some(
                "ball 0 ended 0.132 m from its goal, outside its 0.05 m box; ball 1 ended with \
                 velocity [0.600, 0.000] m/s, outside its 0.5 m/s box around [0, 0]"
            )
        );
    }

    #[test]
    fn judge_fails_terminated_runs_whatever_the_balls() {
        let s = scenario();
        let mut l = log([0.0, 1.0, 0.0, 0.0], [0.5, 1.0, 0.0, 0.0]);
        let q = sim::hybrid::EventState::from_slice(&[0.0; 6]);
        l.events.push(Event {
            t: 0.75,
            kind: EventKind::QuadQuad,
            bodies: [sim::hybrid::Body::Quad(0), sim::hybrid::Body::Quad(1)].into(),
            pre: [q.clone(), q.clone()].into(),
            post: [q.clone(), q].into(),
            distance: 0.0,
        });
        let status = SimStatus::Terminated {
            t: 0.75,
            reason: Termination::QuadQuad,
        };
        let v = judge(&s, &l, &status);
        assert!(!v.achieved);
        assert_eq!(
            v.failure.as_deref(),
            Some("quad 0 and quad 1 touched at t = 0.750 s")
        );
        let status = SimStatus::Terminated {
            t: 0.5,
            reason: Termination::TooManyEvents,
        };
        let v = judge(&s, &log([0.0; 4], [0.0; 4]), &status);
        assert_eq!(
            v.failure.as_deref(),
            Some("the run stopped at t = 0.500 s: too many events (Zeno-like behaviour)")
        );
    }

    #[test]
    fn replan_serialises_as_the_spec_says() {
        let r = Replan {
            t: 0.7,
            seconds: 0.03,
            status: SolveStatus::IterationLimit,
            iterations: 12,
        };
        let v = serde_json::to_value(r).expect("serialise");
        assert_eq!(
            v,
            serde_json::json!({ "t": 0.7, "seconds": 0.03, "status": "iteration_limit", "iterations": 12 })
        );
    }
}
