//! The documents of a sweep's output folder: `DIR/sweep-tasks.json` (the
//! task list, written by every run, read by the merge), each task's
//! `DIR/tasks/KEY/task.json`, and the merged `DIR/sweep.json`.

use serde::{Deserialize, Serialize};

use super::manifest::{Manifest, Task};

/// The `format` of `DIR/sweep-tasks.json`.
pub const TASKS_FORMAT: &str = "volley-sweep-tasks/1";
/// The `format` of a task's `task.json`.
pub const TASK_FORMAT: &str = "volley-sweep-task/1";
/// The `format` of the merged `sweep.json`.
pub const SWEEP_FORMAT: &str = "volley-sweep/1";

/// One grid key and its values, in the manifest's order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridDoc {
    /// `table.key`.
    pub key: String,
    /// Its values.
    pub values: Vec<serde_json::Value>,
}

/// One task of the list.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskEntry {
    /// Its number.
    pub number: usize,
    /// Its key (its folder's name under `tasks/`).
    pub key: String,
    /// The scenario's name.
    pub scenario: String,
    /// The grid's values for it, in the manifest's order (`[key, value]`).
    pub overrides: Vec<(String, serde_json::Value)>,
}

/// `DIR/sweep-tasks.json`: the sweep's tasks, so that the merge knows
/// what is missing without the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TasksDoc {
    /// [`TASKS_FORMAT`].
    pub format: String,
    /// The sweep's name.
    pub name: String,
    /// `plan` or `evaluate`.
    pub command: String,
    /// The grid.
    pub grid: Vec<GridDoc>,
    /// Every task, in order.
    pub tasks: Vec<TaskEntry>,
}

/// A TOML grid value as JSON.
fn json(value: &toml::Value) -> serde_json::Value {
    serde_json::to_value(value).unwrap_or(serde_json::Value::Null)
}

impl TaskEntry {
    /// The entry of a task.
    pub fn of(task: &Task) -> Self {
        Self {
            number: task.number,
            key: task.key.clone(),
            scenario: task.scenario.clone(),
            overrides: task
                .overrides
                .iter()
                .map(|(k, v)| (k.clone(), json(&v.value)))
                .collect(),
        }
    }
}

impl TasksDoc {
    /// The task list of a manifest.
    pub fn of(manifest: &Manifest) -> Self {
        Self {
            format: TASKS_FORMAT.to_owned(),
            name: manifest.name.clone(),
            command: manifest.command.as_str().to_owned(),
            grid: manifest
                .grid
                .iter()
                .map(|g| GridDoc {
                    key: g.key.clone(),
                    values: g.values.iter().map(|v| json(&v.value)).collect(),
                })
                .collect(),
            tasks: manifest.tasks.iter().map(TaskEntry::of).collect(),
        }
    }
}

/// The summary figures of a task's run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Figures {
    /// `plan`: the task was achieved in closed loop (the nominal world);
    /// `evaluate`: every trial achieved it.
    pub achieved: bool,
    /// Perturbed trials run to their end (`plan`: the chosen candidate's
    /// `[robustness]` trials; `evaluate`: its trials), `null` when none ran.
    pub trials: Option<usize>,
    /// Trials achieved.
    pub trials_achieved: Option<usize>,
    /// `trials_achieved / trials`.
    pub rate: Option<f64>,
    /// The Wilson 95 % lower bound of the rate.
    pub lower_bound: Option<f64>,
    /// Why the task was not achieved, when it was not.
    pub failure: Option<String>,
}

/// A task's `task.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskDoc {
    /// [`TASK_FORMAT`].
    pub format: String,
    /// The task.
    #[serde(flatten)]
    pub task: TaskEntry,
    /// `plan` or `evaluate`.
    pub command: String,
    /// The command's exit status (0: achieved, 1: not).
    pub exit_status: i32,
    /// Wall time of the command, s.
    pub seconds: f64,
    /// The shard that ran it (`I/N`; `null` when the run was not sharded).
    pub shard: Option<String>,
    /// The summary figures.
    #[serde(flatten)]
    pub figures: Figures,
}

/// One entry of `sweep.json`: a task and, when it ran, its results.
#[derive(Debug, Clone, Serialize)]
pub struct SweepEntry {
    /// The task.
    #[serde(flatten)]
    pub task: TaskEntry,
    /// `done` or `missing`.
    pub status: &'static str,
    /// The command's exit status (`null` when missing).
    pub exit_status: Option<i32>,
    /// Wall time of the command, s (`null` when missing).
    pub seconds: Option<f64>,
    /// The shard that ran it.
    pub shard: Option<String>,
    /// The summary figures (absent when missing).
    #[serde(flatten)]
    pub figures: Option<Figures>,
}

/// `DIR/sweep.json`.
#[derive(Debug, Clone, Serialize)]
pub struct SweepDoc {
    /// [`SWEEP_FORMAT`].
    pub format: &'static str,
    /// The sweep's name.
    pub name: String,
    /// `plan` or `evaluate`.
    pub command: String,
    /// The grid.
    pub grid: Vec<GridDoc>,
    /// One entry per task, in task order.
    pub tasks: Vec<SweepEntry>,
    /// The keys of the tasks without results.
    pub missing: Vec<String>,
    /// Their numbers as a Slurm `--array` expression (empty when none).
    pub missing_array: String,
}

/// Task numbers as a Slurm `--array` expression: `0-2,5,7-8`.
pub fn array_expression(numbers: &[usize]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut k = 0;
    while k < numbers.len() {
        let start = numbers[k];
        let mut end = start;
        while k + 1 < numbers.len() && numbers[k + 1] == end + 1 {
            k += 1;
            end = numbers[k];
        }
        parts.push(if end == start {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
        k += 1;
    }
    parts.join(",")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_expressions_join_runs() {
        assert_eq!(array_expression(&[]), "");
        assert_eq!(array_expression(&[3]), "3");
        assert_eq!(array_expression(&[0, 1, 2, 5, 7, 8]), "0-2,5,7-8");
    }
}
