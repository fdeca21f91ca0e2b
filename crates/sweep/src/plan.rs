//! A sweep's plan: cases drawn from `(seed, case)` alone, each run by every
//! controller variant; episode `id = case * controllers + variant`.

use std::collections::BTreeMap;

use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::dist::{split_top_level, Dist, Expr, Vary};
use crate::SweepError;

/// A law as a sweep runs it: `--controller [LABEL:]NAME[,KEY=VALUE...]`.
///
/// `NAME` is a `controller.name` (`robust`, `classic`, `ibvs`, `pbvs`), or
/// [`CALLER_CONTROLLER`] for a controller the front end supplies under
/// `LABEL` (a Python callable given to `servo25d.sweep`);
/// `LABEL` (default `NAME`) names it in results; each `KEY=VALUE` is a TOML
/// value or a `ref(...)` tie, set for this variant only.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerVariant {
    /// The name in results.
    pub label: String,
    /// The `controller.name` it sets; `None` keeps the scenario's own.
    pub name: Option<String>,
    /// Whether the front end supplies this controller (`LABEL:python`): the
    /// episode's run is answered by the caller's controller named `label`.
    pub caller: bool,
    /// Its own settings.
    pub settings: Vec<(String, Expr)>,
    /// The argument as given.
    pub text: String,
}

/// The `NAME` of a controller variant that the front end supplies.
pub const CALLER_CONTROLLER: &str = "python";

/// The syntax of `--controller`, quoted by its parse errors.
pub const CONTROLLER_SYNTAX: &str = "expected [LABEL:]NAME[,KEY=VALUE...], e.g. `ibvs` or `certified:robust,controller.gains=\"certified\",controller.theta_0_max_deg=ref(mount.angle_deg)+1`";

impl ControllerVariant {
    /// Parses `[LABEL:]NAME[,KEY=VALUE...]`.
    pub fn parse(text: &str) -> Result<ControllerVariant, SweepError> {
        let fail = |message: String| SweepError::Controller {
            arg: text.to_owned(),
            message,
        };
        let parts = split_top_level(text, ',');
        let head = parts[0].trim();
        let (label, name) = match head.split_once(':') {
            Some((label, name)) => (label.trim(), name.trim()),
            None => (head, head),
        };
        let word = |s: &str| {
            !s.is_empty()
                && s.chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        };
        if !word(label) || !word(name) {
            return Err(fail(CONTROLLER_SYNTAX.to_owned()));
        }
        let settings = parts[1..]
            .iter()
            .map(|setting| {
                let (key, value) = setting
                    .split_once('=')
                    .ok_or_else(|| fail(format!("`{}`: {CONTROLLER_SYNTAX}", setting.trim())))?;
                crate::dist::check_key(key.trim()).map_err(fail)?;
                Ok((key.trim().to_owned(), Expr::parse(value).map_err(fail)?))
            })
            .collect::<Result<_, SweepError>>()?;
        let caller = name == CALLER_CONTROLLER;
        Ok(ControllerVariant {
            label: label.to_owned(),
            name: (!caller).then(|| name.to_owned()),
            caller,
            settings,
            text: text.to_owned(),
        })
    }

    /// The scenario's own controller, labelled with its name.
    pub fn scenario_own(label: &str) -> ControllerVariant {
        ControllerVariant {
            label: label.to_owned(),
            name: None,
            caller: false,
            settings: Vec::new(),
            text: String::new(),
        }
    }
}

/// Everything that decides a sweep's episodes.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The sweep's seed.
    pub seed: u64,
    /// Sampled cases; each runs once per controller variant.
    pub runs: u64,
    /// `--set` overrides applied to every episode before its draws.
    pub base_overrides: Vec<String>,
    /// The distributions, in order.
    pub varies: Vec<Vary>,
    /// The laws each case runs with (at least one).
    pub controllers: Vec<ControllerVariant>,
}

/// One episode: a case run by one controller variant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// `case * controllers + variant`.
    pub id: u64,
    /// The sampled case.
    pub case: u64,
    /// The controller variant's label.
    pub controller: String,
    /// Each key the sweep set (the draws, then the variant's settings), with its value.
    pub params: BTreeMap<String, serde_json::Value>,
    /// The `--set` overrides that make this episode's scenario, in order.
    pub overrides: Vec<String>,
}

impl Plan {
    /// Checks the ties: each `ref` names a key an earlier `--vary` writes
    /// (for a variant's settings: any `--vary`), and no key is varied twice.
    pub fn new(
        seed: u64,
        runs: u64,
        base_overrides: Vec<String>,
        varies: Vec<Vary>,
        controllers: Vec<ControllerVariant>,
    ) -> Result<Plan, SweepError> {
        let mut written: Vec<String> = vec!["seed".to_owned()];
        for vary in &varies {
            if let Dist::Tie(Expr::Ref { key, .. }) = &vary.dist {
                if !written.contains(key) {
                    return Err(SweepError::Vary {
                        arg: vary.text.clone(),
                        message: format!(
                            "ref({key}): `{key}` is not written by an earlier --vary (known: {})",
                            written.join(", ")
                        ),
                    });
                }
            }
            for key in vary.written_keys() {
                if written.contains(&key) && key != "seed" {
                    return Err(SweepError::Vary {
                        arg: vary.text.clone(),
                        message: format!("`{key}` is already varied by an earlier --vary"),
                    });
                }
                written.push(key);
            }
        }
        for variant in &controllers {
            for (_, expr) in &variant.settings {
                if let Expr::Ref { key, .. } = expr {
                    if !written.contains(key) {
                        return Err(SweepError::Controller {
                            arg: variant.text.clone(),
                            message: format!(
                                "ref({key}): `{key}` is not written by a --vary (known: {})",
                                written.join(", ")
                            ),
                        });
                    }
                }
            }
        }
        let mut labels: Vec<&str> = controllers.iter().map(|c| c.label.as_str()).collect();
        labels.sort();
        if let Some(pair) = labels.windows(2).find(|w| w[0] == w[1]) {
            return Err(SweepError::Controller {
                arg: pair[0].to_owned(),
                message: "two --controller variants share this label; give each its own `LABEL:`"
                    .into(),
            });
        }
        if controllers.is_empty() {
            return Err(SweepError::Controller {
                arg: String::new(),
                message: "a sweep needs at least one controller".into(),
            });
        }
        Ok(Plan {
            seed,
            runs,
            base_overrides,
            varies,
            controllers,
        })
    }

    /// How many episodes the sweep has: `runs * controllers`.
    pub fn episodes(&self) -> u64 {
        self.runs * self.per_case()
    }

    /// The sampled cases (`--runs`).
    pub fn cases(&self) -> u64 {
        self.runs
    }

    /// The episodes of one case, one per controller variant: case `c` is ids
    /// `c * per_case .. (c + 1) * per_case`.
    pub fn per_case(&self) -> u64 {
        self.controllers.len() as u64
    }

    /// The controller variant episode `id` runs (`id` within the plan).
    pub fn variant_of(&self, id: u64) -> &ControllerVariant {
        &self.controllers[(id % self.per_case()) as usize]
    }

    /// Episode `id`'s scenario, from `(seed, id)` alone: the case's draws come from
    /// ChaCha8 seeded with the sweep's seed, on stream `case`.
    pub fn episode(&self, id: u64) -> Result<Episode, SweepError> {
        if id >= self.episodes() {
            return Err(SweepError::NoSuchEpisode {
                id,
                count: self.episodes(),
            });
        }
        let per_case = self.per_case();
        let (case, variant) = (id / per_case, self.variant_of(id));
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(case);
        let mut values: BTreeMap<String, toml::Value> = BTreeMap::new();
        let mut order: Vec<String> = Vec::new();
        let mut set = |values: &mut BTreeMap<String, toml::Value>, key: String, value| {
            if !order.contains(&key) {
                order.push(key.clone());
            }
            values.insert(key, value);
        };
        // The episode's own noise seed, first, so that every case differs in its noise too;
        // 53 bits keep it exact in JSON readers that parse numbers as doubles.
        set(
            &mut values,
            "seed".to_owned(),
            toml::Value::Integer((rng.next_u64() >> 11) as i64),
        );
        for vary in &self.varies {
            let drawn = match &vary.dist {
                Dist::Tie(expr) => vec![(
                    vary.key.clone(),
                    expr.eval(&values).map_err(|message| SweepError::Vary {
                        arg: vary.text.clone(),
                        message,
                    })?,
                )],
                _ => vary.draw(&mut rng),
            };
            for (key, value) in drawn {
                set(&mut values, key, value);
            }
        }
        if let Some(name) = &variant.name {
            set(
                &mut values,
                "controller.name".to_owned(),
                toml::Value::String(name.clone()),
            );
        }
        for (key, expr) in &variant.settings {
            let value = expr
                .eval(&values)
                .map_err(|message| SweepError::Controller {
                    arg: variant.text.clone(),
                    message,
                })?;
            set(&mut values, key.clone(), value);
        }
        let overrides = self
            .base_overrides
            .iter()
            .cloned()
            .chain(order.iter().map(|key| format!("{key}={}", values[key])))
            .collect();
        Ok(Episode {
            id,
            case,
            controller: variant.label.clone(),
            params: order
                .iter()
                .map(|key| {
                    (
                        key.clone(),
                        serde_json::to_value(&values[key]).unwrap_or(serde_json::Value::Null),
                    )
                })
                .collect(),
            overrides,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(varies: &[&str], controllers: &[&str]) -> Plan {
        Plan::new(
            7,
            10,
            vec!["duration_s=2.0".into()],
            varies.iter().map(|v| Vary::parse(v).unwrap()).collect(),
            controllers
                .iter()
                .map(|c| ControllerVariant::parse(c).unwrap())
                .collect(),
        )
        .unwrap()
    }

    #[test]
    fn an_episode_depends_on_seed_and_id_alone() {
        let a = plan(
            &["mount=rotation(0,89)", "camera.noise_px=uniform(0,1)"],
            &["robust", "ibvs"],
        );
        let b = a.clone();
        // Derived in any order, any number of times: the same episode.
        let forwards: Vec<Episode> = (0..20).map(|id| a.episode(id).unwrap()).collect();
        let backwards: Vec<Episode> = (0..20).rev().map(|id| b.episode(id).unwrap()).collect();
        assert_eq!(forwards, backwards.into_iter().rev().collect::<Vec<_>>());
        // The two controllers of a case share its draws, and cases differ.
        let (r, i) = (&forwards[4], &forwards[5]);
        assert_eq!((r.case, i.case), (2, 2));
        assert_eq!(r.params["mount.angle_deg"], i.params["mount.angle_deg"]);
        assert_eq!(r.params["seed"], i.params["seed"]);
        assert_ne!(
            forwards[0].params["mount.angle_deg"],
            r.params["mount.angle_deg"]
        );
        assert_eq!(
            (r.controller.as_str(), i.controller.as_str()),
            ("robust", "ibvs")
        );
        // Another seed, other draws.
        let other = Plan {
            seed: 8,
            ..a.clone()
        };
        assert_ne!(other.episode(4).unwrap().params, r.params);
    }

    #[test]
    fn overrides_set_the_base_then_the_draws_then_the_variant() {
        let p = plan(
            &["mount=rotation(0,89)"],
            &["certified:robust,controller.gains=\"certified\",controller.theta_0_max_deg=ref(mount.angle_deg)+1"],
        );
        let e = p.episode(3).unwrap();
        assert_eq!(e.overrides[0], "duration_s=2.0");
        assert!(e.overrides[1].starts_with("seed="));
        assert!(e.overrides[2].starts_with("mount.axis=["));
        assert!(e.overrides[3].starts_with("mount.angle_deg="));
        assert_eq!(e.overrides[4], "controller.name=\"robust\"");
        assert_eq!(e.overrides[5], "controller.gains=\"certified\"");
        let angle = e.params["mount.angle_deg"].as_f64().unwrap();
        let bound = e.params["controller.theta_0_max_deg"].as_f64().unwrap();
        assert!((bound - angle - 1.0).abs() < 1e-12, "{bound} vs {angle}");
        assert_eq!(e.controller, "certified");
    }

    #[test]
    fn a_python_variant_is_the_callers_and_sets_no_law() {
        let variant = ControllerVariant::parse("mine:python,camera.noise_px=0.5").unwrap();
        assert!(variant.caller);
        assert_eq!((variant.label.as_str(), variant.name), ("mine", None));
        let plan = plan(&[], &["robust", "mine:python,camera.noise_px=0.5"]);
        let episode = plan.episode(1).unwrap();
        assert_eq!(episode.controller, "mine");
        assert!(!episode
            .overrides
            .iter()
            .any(|o| o.starts_with("controller.name")));
        assert!(episode
            .overrides
            .contains(&"camera.noise_px=0.5".to_owned()));
        assert!(!ControllerVariant::parse("ibvs").unwrap().caller);
    }

    #[test]
    fn ties_to_unknown_keys_and_duplicate_labels_are_refused() {
        let error = Plan::new(
            1,
            1,
            vec![],
            vec![Vary::parse("controller.theta_0_max_deg=ref(mount.angle_deg)+3").unwrap()],
            vec![ControllerVariant::scenario_own("robust")],
        )
        .unwrap_err()
        .to_string();
        assert!(
            error.contains("not written by an earlier --vary"),
            "{error}"
        );
        let error = Plan::new(
            1,
            1,
            vec![],
            vec![],
            vec![
                ControllerVariant::parse("robust").unwrap(),
                ControllerVariant::parse("robust,controller.k_v=0.1").unwrap(),
            ],
        )
        .unwrap_err()
        .to_string();
        assert!(error.contains("share this label"), "{error}");
        assert!(plan(&[], &["robust"]).episode(10).is_err());
    }
}
