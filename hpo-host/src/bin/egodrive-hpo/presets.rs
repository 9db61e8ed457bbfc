//! The study presets (PPO on the built-in simulator) and the check of a study's trainer
//! objective against the trainer's own presets: the training presets' one typed source is
//! `egodrive_ppo::Preset`, which the study engine does not know.

use anyhow::{Result, anyhow};
use egodrive_ppo::Preset;
use egodrive_study::engine::{Direction, OptimizerSettings};
use egodrive_study::objective::ObjectiveSpec;
use egodrive_study::pruner::{PrunedSurrogate, PrunerSpec};

use crate::cli::PrunerArg;
use egodrive_study::space::SearchSpaceSpec;
use egodrive_study::study::{BudgetSpec, Schedule, StudySpec};

/// Named, complete studies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StudyPreset {
    /// A complete study on the built-in simulator (README's main command): 2 min 46 s on 2 cores, measured.
    Quick,
    /// The paper: 200 LHS + 200 EGO trials, q = 4, 8 workers initially, then 4.
    Paper,
}

impl StudyPreset {
    /// The preset's study file; both train the PPO policy on the built-in simulator.
    pub fn spec(self) -> StudySpec {
        match self {
            StudyPreset::Quick => StudySpec {
                name: "quick".into(),
                direction: Direction::Maximize,
                seed: 1,
                workers: 2,
                initial_workers: Some(2),
                q: Some(2),
                schedule: Schedule::Batch,
                // 6 LHS + 4 EGO trials of 15 PPO updates each, two at a time: 2 min 46 s on 2 cores.
                budget: BudgetSpec { total: 10, initial: Some(6), initial_fraction: None },
                objective: ObjectiveSpec::PpoTrainer {
                    preset: Some(Preset::QuickTrial.name().into()),
                    config: None,
                    timeout_s: Some(1200.0),
                },
                optimizer: OptimizerSettings::default(),
                space: Some(SearchSpaceSpec::paper()),
                pruner: PrunerSpec::None,
            },
            StudyPreset::Paper => StudySpec {
                name: "paper".into(),
                direction: Direction::Maximize,
                seed: 1,
                workers: 4,
                initial_workers: Some(8),
                q: Some(4),
                schedule: Schedule::Batch,
                budget: BudgetSpec { total: 400, initial: Some(200), initial_fraction: None },
                objective: ObjectiveSpec::PpoTrainer {
                    preset: Some(Preset::Paper.name().into()),
                    config: None,
                    timeout_s: None,
                },
                optimizer: OptimizerSettings::default(),
                space: Some(SearchSpaceSpec::paper()),
                pruner: PrunerSpec::None,
            },
        }
    }
}

/// The `[pruner]` that `study --pruner KIND` sets: for a preset's ASHA, rungs from a fifth of
/// its trials' updates on, η = 3, no rung at their budget (quick: 3 and 9 of 15 updates); else
/// the defaults; `eta`, `min_resource` and `max_resource` replace what they name.
pub fn pruner(
    kind: PrunerArg,
    preset: Option<StudyPreset>,
    eta: Option<u64>,
    min_resource: Option<u64>,
    max_resource: Option<u64>,
) -> PrunerSpec {
    match kind {
        PrunerArg::None => PrunerSpec::None,
        PrunerArg::Median => {
            PrunerSpec::Median { startup_trials: 5, warmup_steps: 1, surrogate: PrunedSurrogate::Extrapolate }
        }
        PrunerArg::Asha => {
            let budget = preset.map(|p| {
                let training = match p {
                    StudyPreset::Quick => Preset::QuickTrial,
                    StudyPreset::Paper => Preset::Paper,
                };
                egodrive_ppo::TrainConfig::preset(training).ppo.max_updates as u64
            });
            PrunerSpec::Asha {
                eta: eta.unwrap_or(3),
                min_resource: min_resource.or(budget.map(|b| (b / 5).max(1))).unwrap_or(1),
                max_resource: max_resource.or(budget),
                surrogate: PrunedSurrogate::Extrapolate,
            }
        }
    }
}

/// Refuses a study whose trainer objective names a training preset the trainer does not have,
/// before any trial starts (every trial would fail on it).
pub fn check_trainer_objective(spec: &StudySpec) -> Result<()> {
    if let ObjectiveSpec::PpoTrainer { preset: Some(name), .. } = &spec.objective {
        name.parse::<Preset>().map_err(|e| anyhow!("study {:?}, [objective] preset: {e}", spec.name))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_train_the_ppo_policy() {
        for p in [StudyPreset::Quick, StudyPreset::Paper] {
            let plan = p.spec().check().expect("preset checks");
            let child = plan.objective.child_command(std::path::Path::new("egodrive-hpo"));
            assert_eq!(&child.args[..2], ["train", "--trial"]);
        }
        let paper = StudyPreset::Paper.spec();
        assert_eq!(
            (paper.budget.total, paper.budget.initial, paper.q, paper.initial_workers, paper.workers),
            (400, Some(200), Some(4), Some(8), 4)
        );
    }

    #[test]
    fn an_unknown_training_preset_is_refused_by_name() {
        let mut spec = StudyPreset::Quick.spec();
        check_trainer_objective(&spec).expect("the preset's own objective");
        spec.objective =
            ObjectiveSpec::PpoTrainer { preset: Some("quick-trail".into()), config: None, timeout_s: None };
        let e = check_trainer_objective(&spec).unwrap_err().to_string();
        assert!(e.contains("quick-trail") && e.contains("quick-trial"), "{e}");
    }
}
