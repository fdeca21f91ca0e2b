//! `--shard I/N` and `--shard auto`: which episode ids one process runs, so that
//! N independent processes (a Slurm job array, a Kubernetes Indexed Job) cover
//! a sweep exactly once, with no coordinator.

use serde::{Deserialize, Serialize};

use crate::SweepError;

/// Shard `index` of `count`: the ids `id % count == index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 0-based.
    pub index: u64,
    /// How many shards split the sweep.
    pub count: u64,
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// The whole sweep.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Whether this shard runs episode `id`.
    pub fn contains(&self, id: u64) -> bool {
        id % self.count == self.index
    }

    /// How many of the ids `0..episodes` this shard runs.
    pub fn len_of(&self, episodes: u64) -> u64 {
        if self.index < episodes {
            (episodes - self.index - 1) / self.count + 1
        } else {
            0
        }
    }

    /// Parses `I/N`, or `auto` from the environment through `var` (see [`Shard::auto`]).
    pub fn parse(text: &str, var: impl Fn(&str) -> Option<String>) -> Result<Shard, SweepError> {
        if text.trim() == "auto" {
            return Shard::auto(var);
        }
        let fail =
            || SweepError::Shard(format!("`{text}`: expected I/N with 0 <= I < N, or `auto`"));
        let (i, n) = text.split_once('/').ok_or_else(fail)?;
        let index: u64 = i.trim().parse().map_err(|_| fail())?;
        let count: u64 = n.trim().parse().map_err(|_| fail())?;
        if count == 0 || index >= count {
            return Err(fail());
        }
        Ok(Shard { index, count })
    }

    /// The shard of a cluster task:
    ///
    /// - Slurm job array: index = (SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN) / SLURM_ARRAY_TASK_STEP
    ///   (min 0 and step 1 when unset), count = SLURM_ARRAY_TASK_COUNT;
    /// - Kubernetes Indexed Job: index = JOB_COMPLETION_INDEX, count = SERVO_SHARD_COUNT
    ///   (a Job does not tell its pods its completions: the manifest sets it to `completions`).
    pub fn auto(var: impl Fn(&str) -> Option<String>) -> Result<Shard, SweepError> {
        let number = |name: &str| -> Result<Option<u64>, SweepError> {
            match var(name) {
                None => Ok(None),
                Some(text) => text.trim().parse().map(Some).map_err(|_| {
                    SweepError::Shard(format!("--shard auto: {name}={text} is not a whole number"))
                }),
            }
        };
        let shard = if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
            let count = number("SLURM_ARRAY_TASK_COUNT")?.ok_or_else(|| {
                SweepError::Shard(
                    "--shard auto: SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not"
                        .into(),
                )
            })?;
            let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let step = number("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
            let offset = id.checked_sub(min).ok_or_else(|| {
                SweepError::Shard(format!(
                    "--shard auto: SLURM_ARRAY_TASK_ID={id} is below SLURM_ARRAY_TASK_MIN={min}"
                ))
            })?;
            Shard {
                index: offset / step,
                count,
            }
        } else if let Some(index) = number("JOB_COMPLETION_INDEX")? {
            let count = number("SERVO_SHARD_COUNT")?.ok_or_else(|| {
                SweepError::Shard(
                    "--shard auto: JOB_COMPLETION_INDEX is set but SERVO_SHARD_COUNT is not; set it to the Job's `completions`".into(),
                )
            })?;
            Shard { index, count }
        } else {
            return Err(SweepError::Shard(
                "--shard auto: neither SLURM_ARRAY_TASK_ID (a Slurm job array) nor JOB_COMPLETION_INDEX (a Kubernetes Indexed Job) is set; give --shard I/N".into(),
            ));
        };
        if shard.count == 0 || shard.index >= shard.count {
            return Err(SweepError::Shard(format!(
                "--shard auto: the environment gives shard {shard}, outside 0 <= I < N"
            )));
        }
        Ok(shard)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let pairs: Vec<(String, String)> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |name| {
            pairs
                .iter()
                .find(|(k, _)| k == name)
                .map(|(_, v)| v.clone())
        }
    }

    #[test]
    fn shards_cover_every_id_exactly_once() {
        let shards: Vec<Shard> = (0..3).map(|i| Shard { index: i, count: 3 }).collect();
        for id in 0..100 {
            assert_eq!(shards.iter().filter(|s| s.contains(id)).count(), 1);
        }
        for episodes in 0..20 {
            for shard in &shards {
                let ids = (0..episodes).filter(|&id| shard.contains(id)).count();
                assert_eq!(shard.len_of(episodes), ids as u64, "{shard} of {episodes}");
            }
        }
    }

    #[test]
    fn auto_reads_slurm_arrays_with_a_minimum_and_a_step() {
        let shard = Shard::parse(
            "auto",
            env(&[
                ("SLURM_ARRAY_TASK_ID", "14"),
                ("SLURM_ARRAY_TASK_MIN", "10"),
                ("SLURM_ARRAY_TASK_STEP", "2"),
                ("SLURM_ARRAY_TASK_COUNT", "4"),
            ]),
        )
        .unwrap();
        assert_eq!(shard, Shard { index: 2, count: 4 });
        let k8s = Shard::parse(
            "auto",
            env(&[("JOB_COMPLETION_INDEX", "1"), ("SERVO_SHARD_COUNT", "3")]),
        )
        .unwrap();
        assert_eq!(k8s, Shard { index: 1, count: 3 });
    }

    #[test]
    fn bad_shards_name_what_is_wrong() {
        for (text, vars, expect) in [
            ("3/3", vec![], "0 <= I < N"),
            ("1-3", vec![], "expected I/N"),
            ("auto", vec![], "neither SLURM_ARRAY_TASK_ID"),
            (
                "auto",
                vec![("SLURM_ARRAY_TASK_ID", "1")],
                "SLURM_ARRAY_TASK_COUNT is not",
            ),
            (
                "auto",
                vec![("JOB_COMPLETION_INDEX", "1")],
                "SERVO_SHARD_COUNT is not",
            ),
            (
                "auto",
                vec![("JOB_COMPLETION_INDEX", "3"), ("SERVO_SHARD_COUNT", "3")],
                "outside",
            ),
        ] {
            let error = Shard::parse(text, env(&vars)).unwrap_err().to_string();
            assert!(error.contains(expect), "{text} {vars:?}: {error}");
        }
    }
}
