//! The study file: its TOML form ([`StudySpec`], the raw stage, documented key by key in
//! `docs/study-file.md`) and its validation into a [`StudyPlan`] with every default resolved, kept
//! apart from the runner so a file can be checked without a store or a child process.

use crate::engine::{Direction, OptimizerConfig, OptimizerSettings, OptimizerSettingsError};
use crate::objective::{Objective, ObjectiveError, ObjectiveSpec};
use crate::pruner::{Pruner, PrunerError, PrunerSpec};
use crate::space::{SearchSpace, SearchSpaceSpec, SpaceError};
use serde::{Deserialize, Serialize};

/// How EGO trials are scheduled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Schedule {
    /// Rounds of `q` proposals, started together when every slot is free (the paper).
    Batch,
    /// One proposal per free slot, with the running trials as pending points.
    Async,
}

/// The budget: total trials and the initial-design share.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BudgetSpec {
    /// Total trials (initial + EGO).
    pub total: usize,
    /// Initial-design trials; default `initial_fraction · total`.
    #[serde(default)]
    pub initial: Option<usize>,
    /// Share of the budget for the initial design when `initial` is not given (default 0.5, the paper's).
    #[serde(default)]
    pub initial_fraction: Option<f64>,
}

/// A study file (unchecked).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudySpec {
    /// Name.
    pub name: String,
    /// `minimize` or `maximize` (RL returns are maximised).
    pub direction: Direction,
    /// The study seed: design, proposals and trial seeds derive from it.
    pub seed: u64,
    /// Parallel slots in the EGO phase.
    pub workers: usize,
    /// Parallel slots in the initial phase (default `workers`; the paper: 8, then 4).
    #[serde(default)]
    pub initial_workers: Option<usize>,
    /// Batch size q of an EGO round (default `workers`).
    #[serde(default)]
    pub q: Option<usize>,
    /// `batch` (default) or `async`.
    #[serde(default = "default_schedule")]
    pub schedule: Schedule,
    /// Budget.
    pub budget: BudgetSpec,
    /// The objective.
    pub objective: ObjectiveSpec,
    /// Optimiser settings (defaults if omitted).
    #[serde(default)]
    pub optimizer: OptimizerSettings,
    /// Search space; default: the synthetic function's domain, the paper's six for the PPO trainer.
    #[serde(default)]
    pub space: Option<SearchSpaceSpec>,
    /// Stopping hopeless trials on their intermediate results (default `none`; issue #51). Left
    /// out of the re-serialised file when `none`, so such a study's stored file is as before.
    #[serde(default, skip_serializing_if = "PrunerSpec::is_none")]
    pub pruner: PrunerSpec,
}

fn default_schedule() -> Schedule {
    Schedule::Batch
}

/// Why a study file was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StudySpecError {
    /// The TOML does not parse or has unknown keys.
    #[error("study file: {message}")]
    Toml {
        /// The parser's message (with line and column).
        message: String,
    },
    /// The search space is invalid.
    #[error("invalid search space")]
    Space(#[from] SpaceError),
    /// The objective is invalid.
    #[error("invalid objective")]
    Objective(#[from] ObjectiveError),
    /// The optimiser settings are invalid.
    #[error("invalid optimizer settings")]
    Optimizer(#[from] OptimizerSettingsError),
    /// The pruner settings are invalid.
    #[error("invalid pruner settings")]
    Pruner(#[from] PrunerError),
    /// A command objective needs an explicit space.
    #[error("a command objective needs a [space] with [[space.parameter]] tables")]
    MissingSpace,
    /// workers, q or the budget is zero.
    #[error("{which} must be at least {min}, got {got}")]
    TooSmall {
        /// Field.
        which: &'static str,
        /// Minimum.
        min: usize,
        /// Value.
        got: usize,
    },
    /// The initial design does not fit the budget.
    #[error("budget.initial ({initial}) must be between 2 and budget.total ({total})")]
    BadInitial {
        /// Initial.
        initial: usize,
        /// Total.
        total: usize,
    },
    /// The fraction is outside (0, 1].
    #[error("budget.initial_fraction must be in (0, 1], got {value}")]
    BadFraction {
        /// Value.
        value: f64,
    },
}

/// A checked study.
#[derive(Debug, Clone)]
pub struct StudyPlan {
    /// Name.
    pub name: String,
    /// Direction.
    pub direction: Direction,
    /// Seed.
    pub seed: u64,
    /// EGO slots.
    pub workers: usize,
    /// Initial slots.
    pub initial_workers: usize,
    /// EGO batch size.
    pub q: usize,
    /// Scheduling.
    pub schedule: Schedule,
    /// Total trials.
    pub total: usize,
    /// Initial-design trials.
    pub initial: usize,
    /// Objective.
    pub objective: Objective,
    /// Optimiser.
    pub optimizer: OptimizerConfig,
    /// Space.
    pub space: SearchSpace,
    /// Pruner.
    pub pruner: Pruner,
    /// The checked study spec re-serialised as TOML (defaults filled in), stored with the study.
    pub source: String,
}

impl StudySpec {
    /// Parses a study file.
    pub fn from_toml(text: &str) -> Result<Self, StudySpecError> {
        toml::from_str(text).map_err(|e| StudySpecError::Toml { message: e.to_string() })
    }

    /// Validates everything and resolves the defaults.
    pub fn check(&self) -> Result<StudyPlan, StudySpecError> {
        let objective = self.objective.check()?;
        let space = match (&self.space, &self.objective) {
            (Some(s), _) => s.check()?,
            (None, ObjectiveSpec::Synthetic { function, .. }) => function.space().check()?,
            (None, ObjectiveSpec::PpoTrainer { .. }) => SearchSpaceSpec::paper().check()?,
            (None, ObjectiveSpec::Command { .. }) => return Err(StudySpecError::MissingSpace),
        };
        let optimizer = self.optimizer.check()?;
        let pruner = self.pruner.check()?;
        let initial_workers = self.initial_workers.unwrap_or(self.workers);
        let q = self.q.unwrap_or(self.workers);
        for (which, got) in [
            ("workers", self.workers),
            ("initial_workers", initial_workers),
            ("q", q),
            ("budget.total", self.budget.total),
        ] {
            if got < 1 {
                return Err(StudySpecError::TooSmall { which, min: 1, got });
            }
        }
        let fraction = self.budget.initial_fraction.unwrap_or(0.5);
        if !(fraction > 0.0 && fraction <= 1.0) {
            return Err(StudySpecError::BadFraction { value: fraction });
        }
        let initial = self.budget.initial.unwrap_or(((self.budget.total as f64) * fraction).round() as usize);
        if initial < 2 || initial > self.budget.total {
            return Err(StudySpecError::BadInitial { initial, total: self.budget.total });
        }
        Ok(StudyPlan {
            name: self.name.clone(),
            direction: self.direction,
            seed: self.seed,
            workers: self.workers,
            initial_workers,
            q,
            schedule: self.schedule,
            total: self.budget.total,
            initial,
            objective,
            optimizer,
            space,
            pruner,
            source: toml::to_string(self).map_err(|e| StudySpecError::Toml { message: e.to_string() })?,
        })
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// A minimal study file (the runner's tests use it too).
    pub(in crate::study) const FILE: &str = r#"
name = "t"
direction = "minimize"
seed = 3
workers = 2
[budget]
total = 10
[objective]
kind = "synthetic"
function = "branin"
"#;

    #[test]
    fn a_minimal_file_resolves_its_defaults() {
        let plan = StudySpec::from_toml(FILE).expect("parses").check().expect("valid");
        assert_eq!((plan.initial, plan.q, plan.initial_workers, plan.space.dim()), (5, 2, 2, 2));
    }

    #[test]
    fn bad_files_get_clear_errors() {
        let unknown = format!("{FILE}\nbogus = 1\n");
        assert!(matches!(StudySpec::from_toml(&unknown), Err(StudySpecError::Toml { .. })));
        let mut spec = StudySpec::from_toml(FILE).expect("parses");
        spec.budget.initial = Some(11);
        assert!(matches!(spec.check(), Err(StudySpecError::BadInitial { initial: 11, total: 10 })));
        spec.budget.initial = None;
        spec.workers = 0;
        assert!(matches!(spec.check(), Err(StudySpecError::TooSmall { which: "workers", .. })));
        let cmd = FILE.replace("kind = \"synthetic\"\nfunction = \"branin\"", "kind = \"command\"\nprogram = \"x\"");
        assert!(matches!(StudySpec::from_toml(&cmd).expect("parses").check(), Err(StudySpecError::MissingSpace)));
    }

    /// Dotted paths of the leaf keys of `v` (array-of-table entries share their array's path;
    /// `objective.env` holds user names, so it is a leaf).
    fn leaf_keys(prefix: &str, v: &toml::Value, out: &mut std::collections::BTreeSet<String>) {
        match v {
            toml::Value::Table(t) if prefix != "objective.env" => {
                for (k, v) in t {
                    let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                    leaf_keys(&path, v, out);
                }
            }
            toml::Value::Array(a) if a.iter().all(|x| x.is_table()) && !a.is_empty() => {
                for x in a {
                    leaf_keys(prefix, x, out);
                }
            }
            _ => {
                out.insert(prefix.to_string());
            }
        }
    }

    #[test]
    fn the_study_file_reference_lists_every_key() {
        use crate::proposal::{BatchStrategy, Lie};
        let mut spec = StudySpec::from_toml(FILE).expect("parses");
        spec.initial_workers = Some(1);
        spec.q = Some(1);
        spec.budget.initial = Some(4);
        spec.budget.initial_fraction = Some(0.5);
        spec.space = Some(SearchSpaceSpec::paper());
        let objectives = [
            ObjectiveSpec::Synthetic {
                function: crate::synthetic::SyntheticFunction::Branin,
                noise_sd: 0.0,
                delay_ms: 0,
            },
            ObjectiveSpec::Command {
                program: "p".into(),
                args: vec!["a".into()],
                env: [("K".to_string(), "v".to_string())].into(),
                timeout_s: Some(1.0),
            },
            ObjectiveSpec::PpoTrainer { preset: Some("p".into()), config: Some("c".into()), timeout_s: Some(1.0) },
        ];
        let strategies = [
            BatchStrategy::KrigingBeliever,
            BatchStrategy::ConstantLiar { lie: Lie::Min },
            BatchStrategy::MonteCarloQei { samples: 8 },
        ];
        use crate::pruner::PrunedSurrogate;
        let pruners = [
            PrunerSpec::Median { startup_trials: 5, warmup_steps: 1, surrogate: PrunedSurrogate::Ignore },
            PrunerSpec::Asha {
                eta: 3,
                min_resource: 1,
                max_resource: Some(9),
                surrogate: PrunedSurrogate::Extrapolate,
            },
            PrunerSpec::None,
        ];
        let mut schema = std::collections::BTreeSet::new();
        for ((objective, strategy), pruner) in objectives.into_iter().zip(strategies).zip(pruners) {
            spec.objective = objective;
            spec.optimizer.strategy = strategy;
            spec.pruner = pruner;
            let value = toml::Value::try_from(&spec).expect("serialises");
            leaf_keys("", &value, &mut schema);
        }
        let doc = include_str!("../../../../docs/study-file.md");
        let documented: std::collections::BTreeSet<String> = doc
            .lines()
            .filter_map(|l| l.strip_prefix("| `"))
            .filter_map(|l| l.split('`').next())
            .map(str::to_string)
            .collect();
        assert_eq!(documented, schema, "docs/study-file.md and the study file's keys differ");
    }

    /// One misspelt key in each table a user writes: the error names it. (Not covered: a key next
    /// to `kind = "kriging-believer"`, a unit variant, which serde's internally tagged enums
    /// accept with extra keys.)
    #[test]
    fn every_table_rejects_an_unknown_key_by_name() {
        let base = r#"
name = "t"
direction = "minimize"
seed = 3
workers = 2
[budget]
total = 10
[objective]
OBJECTIVE
[optimizer]
[optimizer.strategy]
kind = "STRATEGY"
[optimizer.gp]
[optimizer.maximizer]
[space]
[[space.parameter]]
name = "x"
type = "float"
low = 0.0
high = 1.0
"#;
        let command = "kind = \"command\"\nprogram = \"x\"\n[objective.env]\nA = \"1\"";
        let file = |objective: &str, strategy: &str| base.replace("OBJECTIVE", objective).replace("STRATEGY", strategy);
        let kb = file(command, "kriging-believer");
        let cases: Vec<(String, &str)> = vec![
            (kb.replace("workers = 2", "workers = 2\nwrokers = 2"), "wrokers"),
            (kb.replace("total = 10", "total = 10\ntotla = 10"), "totla"),
            (kb.replace("program = \"x\"", "program = \"x\"\nprogramm = \"y\""), "programm"),
            (file("kind = \"synthetic\"\nfunction = \"branin\"\nnoise = 1.0", "kriging-believer"), "noise"),
            (file("kind = \"ppo-trainer\"\npreset = \"p\"\npresets = \"q\"", "kriging-believer"), "presets"),
            (kb.replace("[optimizer]\n", "[optimizer]\nstrategyy = 1\n"), "strategyy"),
            (kb.replace("[optimizer.gp]\n", "[optimizer.gp]\nstart = 3\n"), "start"),
            (kb.replace("[optimizer.maximizer]\n", "[optimizer.maximizer]\nincumbent = 3\n"), "incumbent"),
            (file(command, "monte-carlo-qei\"\nsample = \"8"), "sample"),
            (file(command, "constant-liar\"\nlie = \"min\"\nlies = \"max"), "lies"),
            (kb.replace("[[space.parameter]]\n", "[[space.parameter]]\nscael = \"log10\"\n"), "scael"),
            (kb.replace("[space]\n", "[space]\nparameters = []\n"), "parameters"),
        ];
        for (text, key) in cases {
            match StudySpec::from_toml(&text) {
                Err(StudySpecError::Toml { message }) => {
                    assert!(message.contains(&format!("`{key}`")), "{key}: {message}")
                }
                other => panic!("{key}: accepted or wrong error: {other:?}"),
            }
        }
        StudySpec::from_toml(&kb).expect("the base file parses");
    }

    #[test]
    fn the_example_study_files_check() {
        for text in [
            include_str!("../../../studies/branin.toml"),
            include_str!("../../../studies/command.toml"),
            include_str!("../../../studies/pruning.toml"),
        ] {
            let plan = StudySpec::from_toml(text).expect("parses").check().expect("valid");
            assert!(plan.total > plan.initial);
        }
    }
}
