//! Output documents (shared/spec/plan-format.md): a run's samples, events
//! and re-plans with the verdict that `control::verdict` gave it, and the
//! finite-only atomic JSON writer.
//!
//! * [`SimulationDoc`]: the plan format's `simulation` object, built from a
//!   [`SimLog`] and its [`Verdict`]; [`SimulationFile`] wraps it as the
//!   document `volley simulate` writes.
//! * [`write_json`]: writes any document after [`check_finite`] has made sure
//!   it holds no NaN or infinity (serde_json would silently write `null`).

use std::fmt::{self, Display};
use std::path::{Path, PathBuf};

use control::{LoopRun, ReplanRecord, Verdict};
use serde::ser::{self, Serialize};
use sim::hybrid::{Event, SimLog};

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

/// The plan format's `simulation` object: samples at the control rate, the
/// events, the re-plans and the verdict.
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
    /// Every re-plan, in time order (none for open-loop runs).
    pub replans: Vec<ReplanRecord>,
    /// Per ball, its distance from its goal position at the final time, m.
    pub ball_errors: Vec<f64>,
    /// Whether the task was achieved (see [`control::verdict`]).
    pub achieved: bool,
    /// Why not, as a sentence; `None` when achieved.
    pub failure: Option<String>,
}

impl SimulationDoc {
    /// The document of a run: the log's samples and events, its verdict.
    pub fn new(log: &SimLog, verdict: &Verdict) -> Self {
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
            ball_errors: verdict.ball_errors.clone(),
            achieved: verdict.achieved,
            failure: verdict.failure.clone(),
        }
    }

    /// The document of a closed-loop run, with its re-plans.
    pub fn of_loop(run: &LoopRun) -> Self {
        let mut doc = Self::new(&run.log, &run.verdict);
        doc.replans = run.replans.clone();
        doc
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
    pub fn new(scenario: &str, controller: &str, duration: f64, doc: SimulationDoc) -> Self {
        Self {
            format: SIMULATION_FORMAT,
            scenario: scenario.to_owned(),
            controller: controller.to_owned(),
            duration,
            achieved: doc.achieved,
            failure: doc.failure.clone(),
            simulation: doc,
        }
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
/// [`check_finite`], atomically ([`write_atomic`]).
pub fn write_json<T: Serialize + ?Sized>(path: &Path, value: &T) -> Result<(), OutputError> {
    check_finite(value)?;
    let mut text =
        serde_json::to_string(value).map_err(|e| OutputError::Serialize(e.to_string()))?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

/// Writes `bytes` to `path` through a temporary sibling (`.NAME.tmp`)
/// renamed over it, so that a reader never sees a partial file; on any
/// error the temporary file is removed and `path` is left as it was.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    use std::io::Write as _;
    let write_err = |error| OutputError::Write {
        path: path.to_path_buf(),
        error,
    };
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(path.file_name().unwrap_or_default());
    tmp_name.push(".tmp");
    let tmp = path.with_file_name(tmp_name);
    let written = std::fs::File::create(&tmp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_data()
    });
    let result = written.and_then(|()| std::fs::rename(&tmp, path));
    if let Err(error) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(write_err(error));
    }
    Ok(())
}

/// Checks that files can be created in `dir`: creates and removes a probe.
pub fn probe_writable(dir: &Path) -> std::io::Result<()> {
    let probe = dir.join(format!(".volley-probe-{}", std::process::id()));
    std::fs::write(&probe, b"")?;
    std::fs::remove_file(&probe)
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

    #[test]
    fn replan_serialises_as_the_spec_says() {
        let r = ReplanRecord::new(0.7, 0.03, trajopt::SolveStatus::IterationLimit, 12);
        let v = serde_json::to_value(r).expect("serialise");
        assert_eq!(
            v,
            serde_json::json!({ "t": 0.7, "seconds": 0.03, "status": "iteration_limit", "iterations": 12, "path": "warm" })
        );
    }
}
