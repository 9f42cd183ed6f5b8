//! The sweep manifest (`shared/spec/sweep-format.md`): its keys, its
//! scenarios (paths or globs relative to the manifest), its grid, and the
//! tasks they make.
//!
//! Every task's scenario is the scenario file's own TOML with the task's
//! overrides set in its tables, validated by the scenario loader
//! ([`crate::scenario::parse`]) exactly like the file's own keys. The
//! whole manifest is checked (every scenario, every override, every task)
//! before anything is written, so that every shard of a sweep fails alike.

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use toml::de::{DeTable, DeValue};
use toml::Spanned;

use crate::scenario::{self, Scenario, ScenarioError};

/// Largest manifest file read, bytes (1 MiB).
pub const MAX_MANIFEST_BYTES: u64 = 1 << 20;
/// Most tasks a manifest may make.
pub const MAX_TASKS: usize = 100_000;
/// Longest task key (a folder name; most file systems allow 255 bytes).
pub const MAX_KEY_BYTES: usize = 200;

/// The manifest's top-level keys, in the format's order.
const TOP_KEYS: &[&str] = &["name", "command", "scenarios", "plans", "grid"];

/// Why a manifest is bad. Every variant renders as one line that starts
/// with the manifest's file name.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ManifestError {
    /// The manifest cannot be read.
    #[error("{}: cannot read: {error}", .path.display())]
    Read {
        /// The manifest.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// The manifest is not TOML.
    #[error("{}: TOML syntax error at line {line}, column {column}: {message}", .path.display())]
    Syntax {
        /// The manifest.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What is wrong.
        message: String,
    },
    /// A key is unknown, missing, of the wrong type or out of its range.
    #[error("{}: {message}", .path.display())]
    Invalid {
        /// The manifest.
        path: PathBuf,
        /// The manifest's field, e.g. `scenarios[1]` or `grid."plan.knots"`.
        field: String,
        /// What is wrong and what was expected (naming the field).
        message: String,
    },
    /// A scenario the manifest names does not load (the scenario's own
    /// error, which names its file).
    #[error("{}: scenarios: {error}", .path.display())]
    Scenario {
        /// The manifest.
        path: PathBuf,
        /// The scenario's error.
        error: Box<ScenarioError>,
    },
}

/// What each task runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SweepCommand {
    /// `volley plan` on the task's scenario.
    Plan,
    /// `volley evaluate` of the scenario's plan (from `plans`) in the
    /// task's scenario.
    Evaluate,
}

impl SweepCommand {
    /// The manifest's (and the command line's) name of it.
    pub fn as_str(self) -> &'static str {
        match self {
            SweepCommand::Plan => "plan",
            SweepCommand::Evaluate => "evaluate",
        }
    }
}

/// One value of a grid key.
#[derive(Debug, Clone, PartialEq)]
pub struct GridValue {
    /// The value as TOML.
    pub value: toml::Value,
    /// The value as it is written in task keys: integers in decimal,
    /// floats in their shortest form (`1.0` is `1`), strings as they are.
    pub text: String,
}

/// One key of the grid with its values, in the manifest's order.
#[derive(Debug, Clone, PartialEq)]
pub struct GridKey {
    /// `table.key` of a scenario key, e.g. `plan.goal_weight`.
    pub key: String,
    /// Its values (at least one, no two alike).
    pub values: Vec<GridValue>,
}

/// One task: a scenario with one value of every grid key.
#[derive(Debug, Clone)]
pub struct Task {
    /// Its number in the sweep's order (scenarios by name, then the grid
    /// in the manifest's order, the first key varying slowest).
    pub number: usize,
    /// Its key: the scenario's name and `__key=value` per grid key.
    pub key: String,
    /// The scenario's name.
    pub scenario: String,
    /// The scenario file.
    pub scenario_path: PathBuf,
    /// The grid's values for it, in the manifest's order.
    pub overrides: Vec<(String, GridValue)>,
    /// The scenario's TOML with the overrides set (what the task runs).
    pub text: String,
    /// The scenario with the overrides, validated.
    pub loaded: Scenario,
    /// For `evaluate`: the plan document it runs.
    pub plan: Option<PathBuf>,
}

/// A validated manifest and its tasks.
#[derive(Debug, Clone)]
pub struct Manifest {
    /// The manifest file, as given.
    pub path: PathBuf,
    /// The sweep's name.
    pub name: String,
    /// What each task runs.
    pub command: SweepCommand,
    /// For `evaluate`: the folder of plan outputs, one sub-folder per
    /// scenario name.
    pub plans: Option<PathBuf>,
    /// The grid, in the manifest's order.
    pub grid: Vec<GridKey>,
    /// Every task, in the sweep's order.
    pub tasks: Vec<Task>,
}

/// A scenario file found by `scenarios`, loaded as it is.
struct ScenarioFile {
    path: PathBuf,
    text: String,
    name: String,
}

/// Reads and validates the manifest at `path` and makes its tasks.
pub fn load(path: &Path) -> Result<Manifest, ManifestError> {
    use std::io::Read as _;
    let read_err = |error| ManifestError::Read {
        path: path.to_path_buf(),
        error,
    };
    let file = std::fs::File::open(path).map_err(read_err)?;
    let mut text = String::new();
    file.take(MAX_MANIFEST_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(read_err)?;
    if text.len() as u64 > MAX_MANIFEST_BYTES {
        return Err(ManifestError::Read {
            path: path.to_path_buf(),
            error: std::io::Error::other("larger than 1 MiB"),
        });
    }
    parse(&text, path)
}

/// 1-based (line, column) of byte `offset` in `text`.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = text.get(..offset).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before.get(start..).map_or(0, |s| s.chars().count()) + 1;
    (line, column)
}

/// The manifest's parser: the file's text and name, for errors.
struct Reader<'t> {
    text: &'t str,
    path: &'t Path,
}

type Entry<'a, 'i> = (&'a Spanned<Cow<'i, str>>, &'a Spanned<DeValue<'i>>);

impl Reader<'_> {
    fn invalid(&self, field: impl Into<String>, message: impl Into<String>) -> ManifestError {
        ManifestError::Invalid {
            path: self.path.to_path_buf(),
            field: field.into(),
            message: message.into(),
        }
    }

    /// The value's text as written (one line, shortened).
    fn written(&self, value: &Spanned<DeValue<'_>>) -> String {
        let raw = self.text.get(value.span()).unwrap_or("?");
        let one: String = raw.split_whitespace().collect::<Vec<_>>().join(" ");
        if one.chars().count() > 60 {
            format!("{}...", one.chars().take(57).collect::<String>())
        } else {
            one
        }
    }

    /// The entries of a table in the file's order.
    fn entries<'a, 'i>(table: &'a DeTable<'i>) -> Vec<Entry<'a, 'i>> {
        let mut out: Vec<Entry<'a, 'i>> = table.iter().collect();
        out.sort_by_key(|(k, _)| k.span().start);
        out
    }

    /// The value written at `value`'s span as a TOML value.
    fn toml_value(&self, value: &Spanned<DeValue<'_>>) -> Option<toml::Value> {
        let snippet = self.text.get(value.span())?;
        let mut table: toml::Table = format!("v = {snippet}").parse().ok()?;
        table.remove("v")
    }
}

/// Validates the manifest `text`; `path` names it in errors and resolves
/// its relative paths.
pub fn parse(text: &str, path: &Path) -> Result<Manifest, ManifestError> {
    let doc = DeTable::parse(text).map_err(|e| {
        let (line, column) = e.span().map_or((1, 1), |s| line_column(text, s.start));
        let message = e
            .message()
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect::<Vec<_>>()
            .join("; ");
        ManifestError::Syntax {
            path: path.to_path_buf(),
            line,
            column,
            message,
        }
    })?;
    let r = Reader { text, path };
    let top = doc.get_ref();
    if let Some((key, _)) = Reader::entries(top)
        .into_iter()
        .find(|(k, _)| !TOP_KEYS.contains(&k.get_ref().as_ref()))
    {
        let list: Vec<String> = TOP_KEYS.iter().map(|k| format!("`{k}`")).collect();
        let name = key.get_ref().to_string();
        return Err(r.invalid(
            name.clone(),
            format!(
                "unknown key `{name}` at the top level; expected one of {}",
                list.join(", ")
            ),
        ));
    }
    let string = |key: &str| -> Result<Option<String>, ManifestError> {
        match top.get(key) {
            None => Ok(None),
            Some(v) => match v.get_ref() {
                DeValue::String(s) => Ok(Some(s.to_string())),
                _ => Err(r.invalid(key, format!("{key} = {}: expected a string", r.written(v)))),
            },
        }
    };
    let name = string("name")?
        .ok_or_else(|| r.invalid("name", "name: required key is missing at the top level"))?;
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        return Err(r.invalid(
            "name",
            format!("name = {name:?}: expected a non-empty name of letters, digits, '-' and '_'"),
        ));
    }
    let command = match string("command")?.as_deref() {
        None | Some("plan") => SweepCommand::Plan,
        Some("evaluate") => SweepCommand::Evaluate,
        Some(other) => {
            return Err(r.invalid(
                "command",
                format!("command = {other:?}: expected \"plan\" or \"evaluate\""),
            ))
        }
    };
    let base = path.parent().unwrap_or(Path::new(""));
    let plans = string("plans")?.map(|p| base.join(p));
    match (command, &plans) {
        (SweepCommand::Evaluate, None) => return Err(r.invalid(
            "plans",
            "plans: required key is missing: command = \"evaluate\" needs a folder of plan outputs",
        )),
        (SweepCommand::Plan, Some(_)) => {
            return Err(r.invalid(
                "plans",
                "plans: expected no `plans` with command = \"plan\" (it is for \"evaluate\")",
            ))
        }
        _ => {}
    }
    let files = scenario_files(&r, top, base)?;
    let grid = grid(&r, top)?;
    let tasks = tasks(&r, &files, &grid, command, plans.as_deref())?;
    Ok(Manifest {
        path: path.to_path_buf(),
        name,
        command,
        plans,
        grid,
        tasks,
    })
}

/// Whether `text` holds a glob pattern's special characters.
fn is_pattern(text: &str) -> bool {
    text.contains(['*', '?', '['])
}

/// The scenario files `scenarios` names, each loaded, sorted by name.
fn scenario_files(
    r: &Reader<'_>,
    top: &DeTable<'_>,
    base: &Path,
) -> Result<Vec<ScenarioFile>, ManifestError> {
    let Some(value) = top.get("scenarios") else {
        return Err(r.invalid(
            "scenarios",
            "scenarios: required key is missing at the top level",
        ));
    };
    let DeValue::Array(items) = value.get_ref() else {
        return Err(r.invalid(
            "scenarios",
            format!(
                "scenarios = {}: expected an array of paths or globs",
                r.written(value)
            ),
        ));
    };
    if items.is_empty() {
        return Err(r.invalid(
            "scenarios",
            "scenarios = []: expected at least one path or glob",
        ));
    }
    let mut paths: Vec<PathBuf> = Vec::new();
    for (i, item) in items.iter().enumerate() {
        let field = format!("scenarios[{i}]");
        let DeValue::String(entry) = item.get_ref() else {
            return Err(r.invalid(
                &field,
                format!("{field} = {}: expected a path or glob", r.written(item)),
            ));
        };
        let joined = base.join(entry.as_ref());
        let found: Vec<PathBuf> = if is_pattern(entry) {
            let pattern = joined.to_string_lossy().into_owned();
            let matches = glob::glob(&pattern).map_err(|e| {
                r.invalid(
                    &field,
                    format!("{field} = {entry:?}: not a valid glob ({e})"),
                )
            })?;
            let mut found: Vec<PathBuf> = matches.filter_map(Result::ok).collect();
            found.retain(|p| p.is_file());
            if found.is_empty() {
                return Err(r.invalid(
                    &field,
                    format!(
                        "{field} = {entry:?}: matches no file ({} relative to the manifest)",
                        joined.display()
                    ),
                ));
            }
            found
        } else {
            if !joined.is_file() {
                return Err(r.invalid(
                    &field,
                    format!(
                        "{field} = {entry:?}: no such file ({} relative to the manifest)",
                        joined.display()
                    ),
                ));
            }
            vec![joined]
        };
        for p in found {
            let canonical = std::fs::canonicalize(&p).unwrap_or_else(|_| p.clone());
            let seen = paths
                .iter()
                .any(|q| std::fs::canonicalize(q).unwrap_or_else(|_| q.clone()) == canonical);
            if !seen {
                paths.push(p);
            }
        }
    }
    let mut files = Vec::with_capacity(paths.len());
    for p in paths {
        let loaded = scenario::load(&p).map_err(|error| ManifestError::Scenario {
            path: r.path.to_path_buf(),
            error: Box::new(error),
        })?;
        let text = std::fs::read_to_string(&p).map_err(|error| ManifestError::Scenario {
            path: r.path.to_path_buf(),
            error: Box::new(ScenarioError::Read {
                path: p.clone(),
                error,
            }),
        })?;
        files.push(ScenarioFile {
            path: p,
            text,
            name: loaded.name,
        });
    }
    files.sort_by(|a, b| a.name.cmp(&b.name));
    for pair in files.windows(2) {
        if pair[0].name == pair[1].name {
            return Err(r.invalid(
                "scenarios",
                format!(
                    "scenarios: {} and {} are both named `{}`: expected one scenario per name (the name \
                     starts each task's key)",
                    pair[0].path.display(),
                    pair[1].path.display(),
                    pair[0].name
                ),
            ));
        }
    }
    Ok(files)
}

/// How a grid value is written in task keys, or why it cannot be a value.
fn key_text(value: &toml::Value) -> Result<String, &'static str> {
    match value {
        toml::Value::Integer(i) => Ok(i.to_string()),
        toml::Value::Float(f) if f.is_finite() => Ok(format!("{f}")),
        toml::Value::Float(_) => Err("a finite number"),
        toml::Value::Boolean(b) => Ok(b.to_string()),
        toml::Value::String(s)
            if !s.is_empty()
                && s.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_.+".contains(c)) =>
        {
            Ok(s.clone())
        }
        toml::Value::String(_) => Err("a string of letters, digits, '-', '_', '.' and '+'"),
        _ => Err("a number, a string or a boolean"),
    }
}

/// The grid table: every key `table.key`, every value a list.
fn grid(r: &Reader<'_>, top: &DeTable<'_>) -> Result<Vec<GridKey>, ManifestError> {
    let Some(value) = top.get("grid") else {
        return Ok(Vec::new());
    };
    let DeValue::Table(table) = value.get_ref() else {
        return Err(r.invalid(
            "grid",
            format!("grid = {}: expected a table [grid]", r.written(value)),
        ));
    };
    let mut out = Vec::new();
    for (key, value) in Reader::entries(table) {
        let key = key.get_ref().to_string();
        let field = format!("grid.{key:?}");
        let well_formed = key
            .split_once('.')
            .is_some_and(|(t, k)| !t.is_empty() && !k.is_empty());
        if !well_formed {
            return Err(r.invalid(
                &field,
                format!(
                    "{field}: expected a scenario key \"table.key\" (e.g. \"plan.goal_weight\"), got {key:?}"
                ),
            ));
        }
        let DeValue::Array(items) = value.get_ref() else {
            return Err(r.invalid(
                &field,
                format!("{field} = {}: expected a list of values", r.written(value)),
            ));
        };
        if items.is_empty() {
            return Err(r.invalid(&field, format!("{field} = []: expected at least one value")));
        }
        let mut values: Vec<GridValue> = Vec::with_capacity(items.len());
        for (i, item) in items.iter().enumerate() {
            let shown = r.written(item);
            let bad = |why: &str| {
                r.invalid(
                    format!("{field}[{i}]"),
                    format!("{field}[{i}] = {shown}: expected {why}"),
                )
            };
            let value = r
                .toml_value(item)
                .ok_or_else(|| bad("a number, a string or a boolean"))?;
            let text = key_text(&value).map_err(bad)?;
            if let Some(other) = values.iter().position(|v| v.text == text) {
                return Err(r.invalid(
                    format!("{field}[{i}]"),
                    format!(
                        "{field}[{i}] = {shown}: expected a value not given before (it is \
                         {field}[{other}] in task keys: {text})"
                    ),
                ));
            }
            values.push(GridValue { value, text });
        }
        out.push(GridKey { key, values });
    }
    Ok(out)
}

/// The scenario's TOML `text` with `overrides` set in its tables.
fn apply(text: &str, overrides: &[(&str, &toml::Value)]) -> Result<String, String> {
    let mut doc: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| e.message().to_owned())?;
    for (key, value) in overrides {
        let (table, name) = key.split_once('.').unwrap_or(("", key));
        let entry = doc
            .entry(table.to_owned())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        match entry {
            toml::Value::Table(t) => {
                t.insert(name.to_owned(), (*value).clone());
            }
            other => {
                return Err(format!(
                    "`{table}` is {} in the scenario, not a table: expected a key of one of \
                     its tables (world, quad_defaults, ball_defaults, task, plan, robustness)",
                    match other {
                        toml::Value::Array(_) => "an array",
                        _ => "a value",
                    }
                ))
            }
        }
    }
    toml::to_string(&doc).map_err(|e| e.to_string())
}

/// A scenario error without its file name and location (they are the
/// scenario's, with the overrides set), as a clause.
fn clause(error: &ScenarioError, scenario_path: &Path) -> String {
    match error {
        ScenarioError::Schema { message, .. } => message.clone(),
        ScenarioError::Invalid {
            field,
            value,
            expected,
            ..
        } => match value {
            Some(v) => format!("{field} = {v}: expected {expected}"),
            None => format!("{field}: expected {expected}"),
        },
        other => {
            let text = other.to_string();
            let prefix = format!("{}: ", scenario_path.display());
            text.strip_prefix(&prefix).unwrap_or(&text).to_owned()
        }
    }
}

/// Every task: each scenario (by name) × the grid's product.
fn tasks(
    r: &Reader<'_>,
    files: &[ScenarioFile],
    grid: &[GridKey],
    command: SweepCommand,
    plans: Option<&Path>,
) -> Result<Vec<Task>, ManifestError> {
    let combos: usize = grid.iter().map(|g| g.values.len()).product();
    let total = combos.saturating_mul(files.len());
    if total > MAX_TASKS {
        return Err(r.invalid(
            "grid",
            format!("grid: {total} tasks: expected at most {MAX_TASKS}"),
        ));
    }
    // Each override on its own first, so that a bad value is named alone.
    for f in files {
        for g in grid {
            for (i, v) in g.values.iter().enumerate() {
                let field = format!("grid.{:?}[{i}]", g.key);
                let text = apply(&f.text, &[(g.key.as_str(), &v.value)])
                    .map_err(|why| r.invalid(&field, format!("{field} = {}: {why}", v.text)))?;
                scenario::parse(&text, &f.path).map_err(|e| {
                    r.invalid(
                        &field,
                        format!(
                            "{field} = {} in scenario {} ({}): {}",
                            v.text,
                            f.name,
                            f.path.display(),
                            clause(&e, &f.path)
                        ),
                    )
                })?;
            }
        }
    }
    let mut out = Vec::with_capacity(total);
    for f in files {
        for combo in 0..combos {
            // The first key varies slowest.
            let mut rest = combo;
            let mut picks = vec![0; grid.len()];
            for (k, g) in grid.iter().enumerate().rev() {
                picks[k] = rest % g.values.len();
                rest /= g.values.len();
            }
            let overrides: Vec<(String, GridValue)> = grid
                .iter()
                .zip(&picks)
                .map(|(g, &p)| (g.key.clone(), g.values[p].clone()))
                .collect();
            let mut key = f.name.clone();
            for (k, v) in &overrides {
                key.push_str(&format!("__{k}={}", v.text));
            }
            if key.len() > MAX_KEY_BYTES {
                return Err(r.invalid(
                    "grid",
                    format!(
                        "grid: task key {key} is {} bytes long: expected at most {MAX_KEY_BYTES} (a \
                         folder name)",
                        key.len()
                    ),
                ));
            }
            let pairs: Vec<(&str, &toml::Value)> = overrides
                .iter()
                .map(|(k, v)| (k.as_str(), &v.value))
                .collect();
            let text = apply(&f.text, &pairs)
                .map_err(|why| r.invalid("grid", format!("grid: task {key}: {why}")))?;
            let loaded = scenario::parse(&text, &f.path).map_err(|e| {
                r.invalid(
                    "grid",
                    format!(
                        "grid: task {key} (scenario {}): {}",
                        f.path.display(),
                        clause(&e, &f.path)
                    ),
                )
            })?;
            let plan = match (command, plans) {
                (SweepCommand::Evaluate, Some(dir)) => Some(plan_of(r, dir, &f.name)?),
                _ => None,
            };
            out.push(Task {
                number: out.len(),
                key,
                scenario: f.name.clone(),
                scenario_path: f.path.clone(),
                overrides,
                text,
                loaded,
                plan,
            });
        }
    }
    Ok(out)
}

/// `plans/NAME/plan.json`, checked to load.
fn plan_of(r: &Reader<'_>, dir: &Path, name: &str) -> Result<PathBuf, ManifestError> {
    let path = dir.join(name).join("plan.json");
    if !path.is_file() {
        return Err(r.invalid(
            "plans",
            format!(
                "plans: no plan for scenario `{name}`: expected {}",
                path.display()
            ),
        ));
    }
    crate::evaluate::load_plan(&path).map_err(|e| {
        r.invalid(
            "plans",
            format!("plans: the plan of scenario `{name}`: {e}"),
        )
    })?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_written_short_in_keys() {
        assert_eq!(key_text(&toml::Value::Float(1.0)).as_deref(), Ok("1"));
        assert_eq!(key_text(&toml::Value::Float(0.25)).as_deref(), Ok("0.25"));
        assert_eq!(key_text(&toml::Value::Integer(-3)).as_deref(), Ok("-3"));
        assert!(key_text(&toml::Value::String("a b".into())).is_err());
        assert!(key_text(&toml::Value::Float(f64::NAN)).is_err());
    }

    #[test]
    fn overrides_land_in_their_tables() {
        let text = "name = \"x\"\n[plan]\nknots = 3\n";
        let out = apply(
            text,
            &[
                ("plan.knots", &toml::Value::Integer(5)),
                ("robustness.seed", &toml::Value::Integer(2)),
            ],
        )
        .expect("applies");
        let doc: toml::Table = out.parse().expect("parses");
        assert_eq!(doc["plan"]["knots"].as_integer(), Some(5));
        assert_eq!(doc["robustness"]["seed"].as_integer(), Some(2));
        assert!(apply("quads = [1]\n", &[("quads.mass", &toml::Value::Integer(1))]).is_err());
    }
}
