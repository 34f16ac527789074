//! One interaction as a library function: from a fitted run folder, the stages after the fit
//! in pipeline order (visibility, tree, plan, execute in the simulated world, update, eval),
//! each the stage function that the CLI command of the same name calls, writing the same
//! files. The caller hears of each stage through `Event`s: the CLI's `demo` prints them with
//! the commands' own printers, a library user may ignore them.

use std::path::{Path, PathBuf};

use super::{
    EvalReport, EvalSettings, Execution, PlanInputs, StageError, TreeStage, TreeStageSettings,
    UpdateResult, UpdateSettings, VisibilitySummary, run_eval_and_report, run_execute_stage,
    run_plan_stage, run_tree_stage, run_update_stage, run_visibility_stage, write_tree_eval,
};
use crate::action::{ActionPlan, ActionSettings};
use crate::data::Dataset;
use crate::eval::TreeEval;
use crate::finetune::{FinetuneSettings, Method};
use crate::gpu::GpuContext;
use crate::identify::IdentifySettings;
use crate::robot::pick_place::PickPlaceSettings;

/// The stages of one interaction, in order; each is named as its CLI command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    Visibility,
    Tree,
    Plan,
    Execute,
    Update,
    Eval,
}

impl Stage {
    /// The CLI command that runs this stage alone.
    pub fn command(self) -> &'static str {
        match self {
            Stage::Visibility => "visibility",
            Stage::Tree => "tree",
            Stage::Plan => "plan",
            Stage::Execute => "execute",
            Stage::Update => "update",
            Stage::Eval => "eval",
        }
    }

    /// What the stage does, in a few words.
    pub fn what(self) -> &'static str {
        match self {
            Stage::Visibility => "visibility",
            Stage::Tree => "cluster the instance tree",
            Stage::Plan => "choose the action",
            Stage::Execute => "pick and place in the simulated world",
            Stage::Update => "identify and update",
            Stage::Eval => "evaluate",
        }
    }
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.command())
    }
}

/// What `interact` tells its caller while it works, in order.
pub enum Event<'a> {
    /// A stage begins.
    Started(Stage),
    /// Training rays of the visibility done so far, of `total`.
    VisibilityProgress {
        done: usize,
        total: usize,
    },
    Visibility(&'a VisibilitySummary),
    /// The tree and its Table II scores on the before-dataset (RUN/tree_eval.json).
    Tree(&'a TreeStage, &'a TreeEval),
    Plan(&'a ActionPlan, &'a PlanInputs),
    Executed(&'a Execution),
    Updated(&'a UpdateResult),
    /// One of the evaluation's updates is done (a line saying which).
    EvalProgress(&'a str),
    /// The evaluation and the report written to this path.
    Evaluated(&'a EvalReport, &'a Path),
}

/// Where one interaction reads and writes.
#[derive(Debug, Clone, Copy)]
pub struct InteractionPaths<'a> {
    /// The fitted run folder; every stage writes into it.
    pub run: &'a Path,
    /// The dataset the run was fitted on (the views before the interaction).
    pub before: &'a Path,
    /// The simulated world the robot acts in (a scene file).
    pub scene: &'a Path,
    /// Where the after-dataset is rendered (replaced when it is a dataset already).
    pub after: &'a Path,
}

/// The settings of every stage of one interaction; the defaults are the CLI commands'.
#[derive(Debug, Clone, PartialEq)]
pub struct InteractionSettings {
    /// Compute the visibility from the before-dataset's training views first. False where the
    /// run holds the visibility of what was captured already: a previous update's (its old
    /// views moved with the instances, plus its new views), which cameras that did not
    /// capture must not replace.
    pub visibility: bool,
    pub tree: TreeStageSettings,
    pub actions: ActionSettings,
    pub pick_place: PickPlaceSettings,
    /// Seed of the after-dataset's noise.
    pub seed: u64,
    /// New views the update identifies from (farthest-point sampled from the first).
    pub update_views: usize,
    pub update: UpdateSettings,
    pub eval: EvalSettings,
}

impl Default for InteractionSettings {
    fn default() -> Self {
        let update = UpdateSettings {
            method: Method::UpdateFinetuneVisibility,
            identify: IdentifySettings::default(),
            finetune: FinetuneSettings::default(),
        };
        Self {
            visibility: true,
            tree: TreeStageSettings::default(),
            actions: ActionSettings::default(),
            pick_place: PickPlaceSettings::default(),
            seed: 0,
            update_views: 2,
            update,
            eval: EvalSettings {
                views: vec![2, 4, 8, 16],
                trials: 3,
                methods: Method::ALL.to_vec(),
                update,
            },
        }
    }
}

/// What one interaction produced (each also in the run folder).
pub struct Interaction {
    pub plan: ActionPlan,
    pub execution: Execution,
    pub update: UpdateResult,
    pub eval: EvalReport,
    /// RUN/report.md.
    pub report: PathBuf,
}

impl Interaction {
    /// The roots of the components that this interaction did not resolve: they keep a passive
    /// guess until a later interaction acts on them.
    pub fn unresolved(&self) -> Vec<Vec<usize>> {
        let open = self.eval.components.iter().filter(|c| !c.resolved);
        open.map(|c| c.roots.clone()).collect()
    }
}

#[derive(Debug, thiserror::Error)]
pub enum InteractionError {
    #[error("the dataset before the interaction")]
    Before(#[source] crate::data::DataError),
    #[error("{stage}")]
    Stage {
        stage: Stage,
        #[source]
        source: StageError,
    },
    #[error("execute: nothing was moved: {failure} (see {})", path.display())]
    NotExecuted { failure: String, path: PathBuf },
}

/// One interaction on the fitted run at `paths.run`, with every stage's files rewritten
/// (`--overwrite`): what a robot would do next, done in the simulated world, then the update
/// and its evaluation.
pub fn interact(
    ctx: &GpuContext,
    paths: InteractionPaths<'_>,
    settings: &InteractionSettings,
    on: &mut dyn FnMut(Event<'_>),
) -> Result<Interaction, InteractionError> {
    let s = settings;
    let run = paths.run;
    let within = |stage: Stage| move |source: StageError| InteractionError::Stage { stage, source };
    let before = Dataset::open(paths.before).map_err(InteractionError::Before)?;
    if s.visibility {
        on(Event::Started(Stage::Visibility));
        let (_, summary) =
            run_visibility_stage(ctx, run, &before, &[], true, &mut |done, total| {
                on(Event::VisibilityProgress { done, total })
            })
            .map_err(within(Stage::Visibility))?;
        on(Event::Visibility(&summary));
    }
    // after the visibility: Table II's boxes use only the surface the views saw
    on(Event::Started(Stage::Tree));
    let tree = run_tree_stage(run, &s.tree, true).map_err(within(Stage::Tree))?;
    let tree_eval = write_tree_eval(ctx, run, &before, &tree).map_err(within(Stage::Tree))?;
    on(Event::Tree(&tree, &tree_eval));

    on(Event::Started(Stage::Plan));
    let (plan, inputs) =
        run_plan_stage(ctx, true, run, &before, &s.actions, true).map_err(within(Stage::Plan))?;
    on(Event::Plan(&plan, &inputs));

    on(Event::Started(Stage::Execute));
    let execution = run_execute_stage(
        run,
        Some(paths.scene),
        Some(paths.after),
        s.seed,
        &s.pick_place,
        true,
    )
    .map_err(within(Stage::Execute))?;
    if !execution.success {
        return Err(InteractionError::NotExecuted {
            failure: execution.file.failure.clone().unwrap_or_default(),
            path: run.join(crate::artifact::EXECUTION),
        });
    }
    on(Event::Executed(&execution));

    on(Event::Started(Stage::Update));
    let (update, _) = run_update_stage(ctx, run, paths.after, s.update_views, 0, &s.update)
        .map_err(within(Stage::Update))?;
    on(Event::Updated(&update));

    on(Event::Started(Stage::Eval));
    let (eval, report) = run_eval_and_report(
        ctx,
        run,
        paths.after,
        Some(paths.before),
        &s.eval,
        &mut |line| on(Event::EvalProgress(line)),
    )
    .map_err(within(Stage::Eval))?;
    on(Event::Evaluated(&eval, &report));
    Ok(Interaction {
        plan,
        execution,
        update,
        eval,
        report,
    })
}
