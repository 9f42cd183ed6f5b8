//! Which tasks a run takes: `--shard I/N`, or a cluster's array index
//! (Slurm's `SLURM_ARRAY_TASK_ID` / `SLURM_ARRAY_TASK_COUNT`, a Kubernetes
//! indexed Job's `JOB_COMPLETION_INDEX` with `--shard-count N`), or all.

use super::SweepError;

/// Shard `index` of `count`: the tasks whose number is `index` modulo `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// I, in `0..count`.
    pub index: usize,
    /// N, at least 1.
    pub count: usize,
}

impl Shard {
    /// Whether task `number` is in this shard.
    pub fn holds(&self, number: usize) -> bool {
        number % self.count == self.index
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

fn usage(flag: &str, value: impl Into<String>, expected: impl Into<String>) -> SweepError {
    SweepError::Usage {
        flag: flag.to_owned(),
        value: value.into(),
        expected: expected.into(),
    }
}

/// A shard count of `--shard-count` or an environment variable.
fn count(flag: &str, text: &str) -> Result<usize, SweepError> {
    match text.trim().parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err(usage(flag, text, "an integer >= 1")),
    }
}

/// An index of `--shard` or an environment variable.
fn index(flag: &str, text: &str) -> Result<usize, SweepError> {
    text.trim()
        .parse::<usize>()
        .map_err(|_| usage(flag, text, "an integer >= 0"))
}

/// `I/N` with `0 <= I < N`.
pub fn parse(text: &str) -> Result<Shard, SweepError> {
    let expected = "I/N with integers 0 <= I < N (e.g. 0/4)";
    let (i, n) = text
        .split_once('/')
        .ok_or_else(|| usage("--shard", text, expected))?;
    match (i.trim().parse::<usize>(), n.trim().parse::<usize>()) {
        (Ok(index), Ok(count)) if index < count => Ok(Shard { index, count }),
        _ => Err(usage("--shard", text, expected)),
    }
}

/// The shard of this run: `--shard` first, else `SLURM_ARRAY_TASK_ID`
/// (with `--shard-count`, else `SLURM_ARRAY_TASK_COUNT`), else
/// `JOB_COMPLETION_INDEX` with `--shard-count`; `None` (every task) when
/// none is given. `env` reads an environment variable.
pub fn select(
    flag: Option<&str>,
    shard_count: Option<usize>,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<Option<Shard>, SweepError> {
    if let Some(text) = flag {
        if shard_count.is_some() {
            return Err(usage(
                "--shard-count",
                shard_count.map_or(String::new(), |n| n.to_string()),
                "no --shard-count with --shard (I/N gives the count)",
            ));
        }
        return parse(text).map(Some);
    }
    if shard_count == Some(0) {
        return Err(usage("--shard-count", "0", "an integer >= 1"));
    }
    let check = |index: usize, count: usize, what: &str| -> Result<Shard, SweepError> {
        if index < count {
            Ok(Shard { index, count })
        } else {
            Err(usage(
                what,
                format!("{index} of {count}"),
                "an index below the shard count (a partial array, e.g. a resubmitted shard, \
                 needs --shard-count N)",
            ))
        }
    };
    if let Some(id) = env("SLURM_ARRAY_TASK_ID") {
        let i = index("SLURM_ARRAY_TASK_ID", &id)?;
        let n = match (shard_count, env("SLURM_ARRAY_TASK_COUNT")) {
            (Some(n), _) => n,
            (None, Some(text)) => count("SLURM_ARRAY_TASK_COUNT", &text)?,
            (None, None) => {
                return Err(usage(
                    "SLURM_ARRAY_TASK_ID",
                    id,
                    "SLURM_ARRAY_TASK_COUNT or --shard-count N beside it",
                ))
            }
        };
        return check(i, n, "SLURM_ARRAY_TASK_ID").map(Some);
    }
    if let Some(id) = env("JOB_COMPLETION_INDEX") {
        let i = index("JOB_COMPLETION_INDEX", &id)?;
        let Some(n) = shard_count else {
            return Err(usage(
                "JOB_COMPLETION_INDEX",
                id,
                "--shard-count N beside it (the indexed Job's completions)",
            ));
        };
        return check(i, n, "JOB_COMPLETION_INDEX").map(Some);
    }
    match shard_count {
        Some(n) => Err(usage(
            "--shard-count",
            n.to_string(),
            "SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX in the environment (or --shard I/N)",
        )),
        None => Ok(None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env_of(pairs: &'static [(&'static str, &'static str)]) -> impl Fn(&str) -> Option<String> {
        move |k| {
            pairs
                .iter()
                .find(|(name, _)| *name == k)
                .map(|(_, v)| (*v).to_owned())
        }
    }

    #[test]
    fn shards_come_from_the_flag_then_slurm_then_kubernetes() {
        let none = env_of(&[]);
        assert_eq!(select(None, None, &none).ok(), Some(None));
        assert_eq!(
            select(Some("1/3"), None, &none).ok(),
            Some(Some(Shard { index: 1, count: 3 }))
        );
        assert!(select(Some("3/3"), None, &none).is_err());
        assert!(select(Some("x"), None, &none).is_err());
        let slurm = env_of(&[
            ("SLURM_ARRAY_TASK_ID", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "2"),
        ]);
        assert_eq!(
            select(None, None, &slurm).ok(),
            Some(Some(Shard { index: 1, count: 2 }))
        );
        // A resubmitted shard (--array=1) has a count of 1: --shard-count wins.
        let resubmitted = env_of(&[
            ("SLURM_ARRAY_TASK_ID", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "1"),
        ]);
        assert!(select(None, None, &resubmitted).is_err());
        assert_eq!(
            select(None, Some(2), &resubmitted).ok(),
            Some(Some(Shard { index: 1, count: 2 }))
        );
        let k8s = env_of(&[("JOB_COMPLETION_INDEX", "2")]);
        assert!(select(None, None, &k8s).is_err());
        assert_eq!(
            select(None, Some(4), &k8s).ok(),
            Some(Some(Shard { index: 2, count: 4 }))
        );
        assert!(select(None, Some(4), &none).is_err());
    }
}
