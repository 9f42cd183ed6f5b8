//! Reading the parsed TOML document: keys, types and spans.
//!
//! The toml crate parses the file into a [`DeTable`] whose every key and
//! value carries its span. A [`TableReader`] walks one table of it: it
//! first checks that every key is one of the table's known keys (an
//! unknown key is an error naming the key, its table and the keys
//! expected), then hands out typed values, each checked against the type
//! the format wants (a wrong type is an error naming the field path, the
//! value as written in the file and what was expected). Every error carries
//! the line and column of what it names. Nothing here reads the toml
//! crate's messages: errors are built from the document's structure.

use std::fmt::Write as _;
use std::ops::Range;
use std::path::Path;

use toml::de::{DeTable, DeValue};
use toml::Spanned;

use super::ScenarioError;

/// One step of a field path.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Segment {
    Key(String),
    Index(usize),
}

/// `quads[0].mass` from its segments.
pub(super) fn render_path(path: &[Segment]) -> String {
    let mut out = String::new();
    for seg in path {
        match seg {
            Segment::Key(k) => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(k);
            }
            Segment::Index(i) => {
                let _ = write!(out, "[{i}]");
            }
        }
    }
    out
}

/// How to name the table at `path` in a message.
pub(super) fn describe_table(path: &[Segment]) -> String {
    match path {
        [] => "at the top level".to_string(),
        [Segment::Key(k), Segment::Index(_)] if k == "quads" || k == "balls" => {
            format!("in table [[{k}]] ({})", render_path(path))
        }
        _ if path.iter().all(|s| matches!(s, Segment::Key(_))) => {
            format!("in table [{}]", render_path(path))
        }
        _ => format!("in {}", render_path(path)),
    }
}

/// 1-based (line, column in characters) of byte `offset` in `text`.
pub(super) fn line_column(text: &str, offset: usize) -> Option<(usize, usize)> {
    let before = text.get(..offset)?;
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before.get(line_start..)?.chars().count() + 1;
    Some((line, column))
}

/// The scenario's text and file name, for errors.
#[derive(Debug, Clone, Copy)]
pub(super) struct Source<'t> {
    pub text: &'t str,
    pub path: &'t Path,
}

impl Source<'_> {
    /// A schema error about `field`, located at `span`.
    pub fn error(
        &self,
        field: String,
        message: String,
        span: Option<Range<usize>>,
    ) -> ScenarioError {
        let (line, column) = match span.and_then(|s| line_column(self.text, s.start)) {
            Some((l, c)) => (Some(l), Some(c)),
            None => (None, None),
        };
        ScenarioError::Schema {
            path: self.path.to_path_buf(),
            field,
            message,
            line,
            column,
        }
    }

    /// The value's text as written in the file (shortened if long).
    fn written(&self, span: &Range<usize>) -> String {
        let text = self.text.get(span.clone()).unwrap_or("?").trim();
        let text: String = text.split_whitespace().collect::<Vec<_>>().join(" ");
        if text.chars().count() > 60 {
            let head: String = text.chars().take(57).collect();
            format!("{head}...")
        } else {
            text
        }
    }
}

/// What a value of the document is, in a message.
fn kind(value: &DeValue<'_>) -> &'static str {
    match value {
        DeValue::String(_) => "a string",
        DeValue::Integer(_) => "an integer",
        DeValue::Float(_) => "a float",
        DeValue::Boolean(_) => "a boolean",
        DeValue::Datetime(_) => "a date-time",
        DeValue::Array(items)
            if items.iter().all(|v| v.get_ref().is_table()) && !items.is_empty() =>
        {
            "an array of tables"
        }
        DeValue::Array(_) => "an array",
        DeValue::Table(_) => "a table",
    }
}

/// A number of the document: a float, or an integer read as one.
fn as_number(value: &DeValue<'_>) -> Option<f64> {
    match value {
        DeValue::Float(f) => parse_float(f.as_str()),
        DeValue::Integer(i) => i64::from_str_radix(i.as_str(), i.radix())
            .ok()
            .map(|v| v as f64),
        _ => None,
    }
}

fn parse_float(text: &str) -> Option<f64> {
    let cleaned: String = text.chars().filter(|c| *c != '_').collect();
    cleaned.parse::<f64>().ok()
}

/// One table of the document, at a field path, with its known keys checked.
pub(super) struct TableReader<'a, 'i> {
    src: Source<'a>,
    table: &'a DeTable<'i>,
    at: Vec<Segment>,
}

impl<'a, 'i> TableReader<'a, 'i> {
    /// The reader of `table` at `at`, after checking that its every key is
    /// in `known` (the first unknown key in the file is the error).
    pub fn new(
        src: Source<'a>,
        table: &'a DeTable<'i>,
        at: Vec<Segment>,
        known: &[&str],
    ) -> Result<Self, ScenarioError> {
        let mut unknown: Vec<&Spanned<std::borrow::Cow<'i, str>>> = table
            .keys()
            .filter(|k| !known.contains(&k.get_ref().as_ref()))
            .collect();
        unknown.sort_by_key(|k| k.span().start);
        if let Some(key) = unknown.first() {
            let name = key.get_ref().to_string();
            let mut field = at.clone();
            field.push(Segment::Key(name.clone()));
            let list: Vec<String> = known.iter().map(|k| format!("`{k}`")).collect();
            let expected = match list.len() {
                0 => "expected no keys".to_string(),
                1 => format!("expected {}", list[0]),
                _ => format!("expected one of {}", list.join(", ")),
            };
            return Err(src.error(
                render_path(&field),
                format!("unknown key `{name}` {}; {expected}", describe_table(&at)),
                Some(key.span()),
            ));
        }
        Ok(Self { src, table, at })
    }

    fn field(&self, key: &str) -> Vec<Segment> {
        let mut f = self.at.clone();
        f.push(Segment::Key(key.to_string()));
        f
    }

    /// Whether the table has `key`.
    pub fn has(&self, key: &str) -> bool {
        self.table.contains_key(key)
    }

    fn get(&self, key: &str) -> Option<&'a Spanned<DeValue<'i>>> {
        self.table.get(key)
    }

    fn wrong(
        &self,
        field: &[Segment],
        value: &Spanned<DeValue<'_>>,
        expected: &str,
    ) -> ScenarioError {
        self.src.error(
            render_path(field),
            format!(
                "{} = {}: expected {expected}, got {}",
                render_path(field),
                self.src.written(&value.span()),
                kind(value.get_ref())
            ),
            Some(value.span()),
        )
    }

    /// The error for a required key that is missing.
    pub fn missing(&self, key: &str) -> ScenarioError {
        let name = render_path(&self.field(key));
        let message = if self.at.is_empty() && key == "task" {
            format!("{name}: required table [task] is missing")
        } else {
            format!(
                "{name}: required key is missing {}",
                describe_table(&self.at)
            )
        };
        self.src.error(name, message, None)
    }

    /// `value`, or the missing-key error for `key`.
    pub fn require<T>(&self, key: &str, value: Option<T>) -> Result<T, ScenarioError> {
        value.ok_or_else(|| self.missing(key))
    }

    /// A number (float, or integer read as a float).
    pub fn number(&self, key: &str) -> Result<Option<f64>, ScenarioError> {
        let Some(v) = self.get(key) else {
            return Ok(None);
        };
        match as_number(v.get_ref()) {
            Some(x) => Ok(Some(x)),
            None => Err(self.wrong(&self.field(key), v, "a number")),
        }
    }

    /// An integer, as written (a float is an error; an integer beyond
    /// `i64` is returned as its text for the range check to report).
    pub fn integer(&self, key: &str) -> Result<Option<Integer>, ScenarioError> {
        let Some(v) = self.get(key) else {
            return Ok(None);
        };
        match v.get_ref() {
            DeValue::Integer(i) => Ok(Some(match i64::from_str_radix(i.as_str(), i.radix()) {
                Ok(n) => Integer::Value(n),
                Err(_) => Integer::Huge(self.src.written(&v.span())),
            })),
            _ => Err(self.wrong(&self.field(key), v, "an integer")),
        }
    }

    /// A string.
    pub fn string(&self, key: &str) -> Result<Option<String>, ScenarioError> {
        let Some(v) = self.get(key) else {
            return Ok(None);
        };
        match v.get_ref() {
            DeValue::String(s) => Ok(Some(s.to_string())),
            _ => Err(self.wrong(&self.field(key), v, "a string")),
        }
    }

    /// An array of numbers (each element checked, named `key[i]`).
    pub fn numbers(&self, key: &str) -> Result<Option<Vec<f64>>, ScenarioError> {
        let Some(v) = self.get(key) else {
            return Ok(None);
        };
        let DeValue::Array(items) = v.get_ref() else {
            return Err(self.wrong(&self.field(key), v, "an array of numbers"));
        };
        let mut out = Vec::with_capacity(items.len());
        for (i, item) in items.iter().enumerate() {
            match as_number(item.get_ref()) {
                Some(x) => out.push(x),
                None => {
                    let mut f = self.field(key);
                    f.push(Segment::Index(i));
                    return Err(self.wrong(&f, item, "a number"));
                }
            }
        }
        Ok(Some(out))
    }

    /// A sub-table (`[key]` or an inline table), with its known keys.
    pub fn table(
        &self,
        key: &str,
        known: &[&str],
    ) -> Result<Option<TableReader<'a, 'i>>, ScenarioError> {
        let Some(v) = self.get(key) else {
            return Ok(None);
        };
        match v.get_ref() {
            DeValue::Table(t) => Ok(Some(TableReader::new(self.src, t, self.field(key), known)?)),
            _ => Err(self.wrong(&self.field(key), v, &format!("a table [{key}]"))),
        }
    }

    /// An array of tables (`[[key]]` or an array of inline tables), each with its known keys.
    pub fn tables(
        &self,
        key: &str,
        known: &[&str],
    ) -> Result<Vec<TableReader<'a, 'i>>, ScenarioError> {
        let Some(v) = self.get(key) else {
            return Ok(Vec::new());
        };
        let DeValue::Array(items) = v.get_ref() else {
            return Err(self.wrong(
                &self.field(key),
                v,
                &format!("an array of tables [[{key}]]"),
            ));
        };
        let mut out = Vec::with_capacity(items.len());
        for (i, item) in items.iter().enumerate() {
            let mut f = self.field(key);
            f.push(Segment::Index(i));
            match item.get_ref() {
                DeValue::Table(t) => out.push(TableReader::new(self.src, t, f, known)?),
                _ => return Err(self.wrong(&f, item, "a table")),
            }
        }
        Ok(out)
    }
}

/// An integer of the document.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Integer {
    /// Within `i64`.
    Value(i64),
    /// Beyond `i64`, as written.
    Huge(String),
}

/// A duplicate key or table (a parse error of the toml crate, located by
/// its span): the key as written there and the table it is in.
pub(super) fn duplicate(text: &str, span: &Range<usize>) -> Option<(String, String)> {
    let key = text.get(span.clone())?.trim().trim_matches('"').to_string();
    if key.is_empty() || key.contains('\n') {
        return None;
    }
    // The table the key is in: the last table header before it (a header
    // itself when the span is inside one, i.e. a table defined twice).
    let line_start = text.get(..span.start)?.rfind('\n').map_or(0, |i| i + 1);
    let line = text.get(line_start..)?.lines().next().unwrap_or("");
    if line.trim_start().starts_with('[') {
        let header = line.trim();
        return Some((key, format!("table {header} is defined twice")));
    }
    let header = text
        .get(..line_start)?
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map_or_else(
            || "at the top level".to_string(),
            |h| {
                let h = h.split('#').next().unwrap_or(h).trim();
                format!("in table {h}")
            },
        );
    Some((key.clone(), format!("key `{key}` is given twice {header}")))
}
