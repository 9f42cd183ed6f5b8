//! `volley sweep --merge DIR`: the finished tasks' `task.json` files, in
//! task order, into `sweep.json`, `sweep.csv` and `sweep.svg`; the
//! missing tasks listed by number and key, and as a Slurm `--array`
//! expression.

use std::path::Path;

use super::doc::{array_expression, SweepDoc, SweepEntry, TaskDoc, TasksDoc, SWEEP_FORMAT};
use super::run::{TASKS_DIR, TASKS_FILE, TASK_FILE};
use super::SweepError;
use crate::output;
use crate::plots::sweep::{sweep_svg, SweepPanel, SweepPoint};

/// The merged files, in `DIR`.
pub const MERGED_FILES: [&str; 3] = ["sweep.json", "sweep.csv", "sweep.svg"];

/// What a merge found.
#[derive(Debug, Clone)]
pub struct Merged {
    /// The merged document.
    pub doc: SweepDoc,
    /// The finished tasks' documents, in task order (`None`: missing).
    pub tasks: Vec<Option<TaskDoc>>,
}

/// Reads `DIR/sweep-tasks.json` and every finished task's `task.json`.
pub fn collect(dir: &Path) -> Result<Merged, SweepError> {
    let list_path = dir.join(TASKS_FILE);
    let text = std::fs::read_to_string(&list_path).map_err(|e| SweepError::Usage {
        flag: "--merge".to_owned(),
        value: dir.display().to_string(),
        expected: format!(
            "the --out folder of a sweep (cannot read {}: {e})",
            list_path.display()
        ),
    })?;
    let list: TasksDoc = serde_json::from_str(&text).map_err(|e| SweepError::Usage {
        flag: "--merge".to_owned(),
        value: dir.display().to_string(),
        expected: format!(
            "the --out folder of a sweep ({} is not a task list: {e})",
            list_path.display()
        ),
    })?;
    let mut tasks = Vec::with_capacity(list.tasks.len());
    let mut entries = Vec::with_capacity(list.tasks.len());
    let mut missing = Vec::new();
    let mut missing_numbers = Vec::new();
    for t in &list.tasks {
        let path = dir.join(TASKS_DIR).join(&t.key).join(TASK_FILE);
        let doc = std::fs::read_to_string(&path)
            .ok()
            .and_then(|text| serde_json::from_str::<TaskDoc>(&text).ok())
            .filter(|d| d.task.key == t.key);
        match &doc {
            Some(d) => entries.push(SweepEntry {
                task: t.clone(),
                status: "done",
                exit_status: Some(d.exit_status),
                seconds: Some(d.seconds),
                shard: d.shard.clone(),
                figures: Some(d.figures.clone()),
            }),
            None => {
                missing.push(t.key.clone());
                missing_numbers.push(t.number);
                entries.push(SweepEntry {
                    task: t.clone(),
                    status: "missing",
                    exit_status: None,
                    seconds: None,
                    shard: None,
                    figures: None,
                });
            }
        }
        tasks.push(doc);
    }
    Ok(Merged {
        doc: SweepDoc {
            format: SWEEP_FORMAT,
            name: list.name,
            command: list.command,
            grid: list.grid,
            tasks: entries,
            missing,
            missing_array: array_expression(&missing_numbers),
        },
        tasks,
    })
}

/// A grid value as a CSV cell (a string without its quotes).
fn cell(value: &serde_json::Value) -> String {
    match value {
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// A number as a CSV cell (shortest form; empty when absent).
fn number(v: Option<f64>) -> String {
    v.filter(|x| x.is_finite())
        .map_or(String::new(), |x| format!("{x}"))
}

/// The CSV header: key, scenario, one column per grid key, exit status,
/// achieved, trials, rate, lower bound, seconds.
pub fn csv_header(doc: &SweepDoc) -> Vec<String> {
    let mut h = vec!["key".to_owned(), "scenario".to_owned()];
    h.extend(doc.grid.iter().map(|g| g.key.clone()));
    h.extend(
        [
            "exit_status",
            "achieved",
            "trials",
            "rate",
            "lower_bound",
            "seconds",
        ]
        .iter()
        .map(|s| (*s).to_owned()),
    );
    h
}

/// One CSV row per task (a missing task's result cells are empty).
pub fn csv_rows(doc: &SweepDoc) -> Vec<Vec<String>> {
    doc.tasks
        .iter()
        .map(|e| {
            let mut row = vec![e.task.key.clone(), e.task.scenario.clone()];
            row.extend(e.task.overrides.iter().map(|(_, v)| cell(v)));
            let f = e.figures.as_ref();
            row.push(e.exit_status.map_or(String::new(), |c| c.to_string()));
            row.push(f.map_or(String::new(), |f| f.achieved.to_string()));
            row.push(
                f.and_then(|f| f.trials)
                    .map_or(String::new(), |n| n.to_string()),
            );
            row.push(number(f.and_then(|f| f.rate)));
            row.push(number(f.and_then(|f| f.lower_bound)));
            row.push(number(e.seconds));
            row
        })
        .collect()
}

/// `sweep.csv`'s text.
fn csv_text(doc: &SweepDoc) -> Result<String, SweepError> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let err = |e: csv::Error| SweepError::Csv(e.to_string());
    w.write_record(csv_header(doc)).map_err(err)?;
    for row in csv_rows(doc) {
        w.write_record(row).map_err(err)?;
    }
    let bytes = w.into_inner().map_err(|e| SweepError::Csv(e.to_string()))?;
    String::from_utf8(bytes).map_err(|e| SweepError::Csv(e.to_string()))
}

/// The median of some values.
fn median(mut v: Vec<f64>) -> Option<f64> {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// The figure's panels: per grid key (or, without a grid, per scenario),
/// per value, the finished tasks, those achieved and their median seconds.
pub fn panels(doc: &SweepDoc) -> Vec<SweepPanel> {
    let done: Vec<&SweepEntry> = doc.tasks.iter().filter(|e| e.status == "done").collect();
    let point = |label: String, x: Option<f64>, of: &dyn Fn(&SweepEntry) -> bool| {
        let these: Vec<&&SweepEntry> = done.iter().filter(|e| of(e)).collect();
        SweepPoint {
            label,
            x,
            tasks: these.len(),
            achieved: these
                .iter()
                .filter(|e| e.figures.as_ref().is_some_and(|f| f.achieved))
                .count(),
            median_seconds: median(these.iter().filter_map(|e| e.seconds).collect()),
        }
    };
    if doc.grid.is_empty() {
        let mut names: Vec<&str> = doc.tasks.iter().map(|e| e.task.scenario.as_str()).collect();
        names.dedup();
        let points = names
            .iter()
            .map(|n| point((*n).to_owned(), None, &|e| e.task.scenario == *n))
            .collect();
        return vec![SweepPanel {
            key: "scenario".to_owned(),
            points,
        }];
    }
    doc.grid
        .iter()
        .enumerate()
        .map(|(k, g)| {
            let numeric = g.values.iter().all(serde_json::Value::is_number);
            let points = g
                .values
                .iter()
                .map(|v| {
                    let x = if numeric { v.as_f64() } else { None };
                    point(cell(v), x, &|e| {
                        e.task.overrides.get(k).is_some_and(|(_, w)| w == v)
                    })
                })
                .collect();
            SweepPanel {
                key: g.key.clone(),
                points,
            }
        })
        .collect()
}

/// The merged table as Markdown: one row per task (the README's results
/// table is made from it).
pub fn markdown(doc: &SweepDoc) -> String {
    let mut out = String::new();
    let grid: Vec<&str> = doc.grid.iter().map(|g| g.key.as_str()).collect();
    let mut head = vec!["scenario"];
    head.extend(&grid);
    head.extend(["exit", "achieved", "trials achieved", "lower bound", "time"]);
    out.push_str(&format!("| {} |\n", head.join(" | ")));
    out.push_str(&format!("|{}\n", " --- |".repeat(head.len())));
    for e in &doc.tasks {
        let mut row = vec![e.task.scenario.clone()];
        row.extend(e.task.overrides.iter().map(|(_, v)| cell(v)));
        match (&e.figures, e.exit_status, e.seconds) {
            (Some(f), Some(code), Some(s)) => {
                row.push(code.to_string());
                row.push(if f.achieved { "yes" } else { "no" }.to_owned());
                row.push(match (f.trials_achieved, f.trials) {
                    (Some(k), Some(n)) => format!("{k}/{n}"),
                    _ => "-".to_owned(),
                });
                row.push(f.lower_bound.map_or("-".to_owned(), |b| format!("{b:.2}")));
                row.push(format!("{s:.1} s"));
            }
            _ => row.extend(["missing", "-", "-", "-", "-"].map(str::to_owned)),
        }
        out.push_str(&format!("| {} |\n", row.join(" | ")));
    }
    out
}

/// Writes `sweep.json`, `sweep.csv` and `sweep.svg` into `dir`.
pub fn write(dir: &Path, merged: &Merged) -> Result<(), SweepError> {
    output::write_json(&dir.join(MERGED_FILES[0]), &merged.doc)?;
    output::write_atomic(
        &dir.join(MERGED_FILES[1]),
        csv_text(&merged.doc)?.as_bytes(),
    )?;
    let svg = sweep_svg(&merged.doc.name, &panels(&merged.doc));
    output::write_atomic(&dir.join(MERGED_FILES[2]), svg.as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn medians() {
        assert_eq!(median(vec![]), None);
        assert_eq!(median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), Some(2.5));
    }
}
