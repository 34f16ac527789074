//! The evaluation stage (paper Tables I and II): RUN + the after-dataset -> RUN/eval.json and
//! RUN/report.md with pictures in RUN/report/.
//! - Table I: for every number of new views V and trial (a different first view of the
//!   farthest-point sampling), every method's updated field rendered at the after-dataset's
//!   eval views: VSD, depth error, mask IoU and the update's seconds.
//! - Table II: 3D-box precision / recall and mask recall of the identified instances (V = the
//!   first of `views`, trial 0) against the single-level passive baselines (the tree's nodes of
//!   one level) and the tree's leaves, on the dataset before the interaction.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{RunState, StageError, UpdateSettings, update};
use crate::artifact;
use crate::data::{Dataset, Split};
use crate::eval::{
    GeometryScores, InstanceSets, MaskView, MethodScores, Spread, perfect_grouping_of,
    rendered_mask_views, score_geometry, score_instances,
};
use crate::field::kernels::raymarch::RayMarcher;
use crate::finetune::Method;
use crate::gpu::GpuContext;
use crate::identify::{ComponentAnswer, answer};
use crate::identify::{Identification, farthest_point_views};

#[derive(Debug, Clone, PartialEq)]
pub struct EvalSettings {
    pub views: Vec<usize>,
    pub trials: usize,
    pub methods: Vec<Method>,
    pub update: UpdateSettings,
}

impl EvalSettings {
    /// Refuses no numbers of views, a number of 0, or no trials.
    fn check(&self) -> Result<(), StageError> {
        if self.views.is_empty() || self.views.contains(&0) || self.trials == 0 {
            return Err(StageError::Settings(
                "--views needs numbers of at least 1 and --trials at least 1".into(),
            ));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Table1Row {
    pub method: String,
    pub views: usize,
    pub trial: usize,
    pub vsd_bop: f64,
    pub depth_l1_m: f64,
    pub mask_iou: f64,
    pub seconds: f64,
    /// The new training frames used.
    pub frames: Vec<usize>,
    pub finetuned_nodes: Vec<usize>,
    pub times: super::UpdateTimes,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Table2Row {
    pub method: String,
    /// `null` where it cannot be computed (no instance, no ground-truth object).
    pub precision: Option<f32>,
    pub recall: Option<f32>,
    pub mask_recall: Option<f32>,
    pub instances: usize,
    pub precision_one_to_one: Option<f32>,
    pub recall_one_to_one: Option<f32>,
}

impl Table2Row {
    fn of(m: MethodScores) -> Self {
        Self {
            method: m.method,
            precision: m.precision,
            recall: m.recall,
            mask_recall: m.mask_recall,
            instances: m.instances,
            precision_one_to_one: m.precision_one_to_one,
            recall_one_to_one: m.recall_one_to_one,
        }
    }
}

/// Table II's identified rows of one trial.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Table2Trial {
    pub trial: usize,
    /// The new training frames identified from.
    pub frames: Vec<usize>,
    pub rows: Vec<Table2Row>,
    pub components: Vec<ComponentAnswer>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Table2Spread {
    pub method: String,
    pub precision: Spread,
    pub recall: Spread,
    pub mask_recall: Spread,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Table1Spread {
    pub method: String,
    pub views: usize,
    pub vsd_bop: Spread,
    pub depth_l1_m: Spread,
    pub mask_iou: Spread,
}

/// `RUN/eval.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvalReport {
    pub table1: Vec<Table1Row>,
    pub table2: Vec<Table2Row>,
    /// Table II's `ingrid` per connected component: resolved by interaction or a passive guess.
    pub components: Vec<ComponentAnswer>,
    /// Means of table1 per (method, views) over trials.
    pub table1_means: Vec<Table1Row>,
    /// Mean, lowest and highest of each figure of table1 per (method, views) over trials.
    pub table1_spread: Vec<Table1Spread>,
    /// Table II's identified rows (ingrid, identified) of every trial at the first number of
    /// views: each trial identifies from other new views.
    pub table2_trials: Vec<Table2Trial>,
    /// Their mean, lowest and highest over the trials.
    pub table2_spread: Vec<Table2Spread>,
    /// The run's field before any update, on the after-dataset's eval views.
    pub stale: GeometryScores,
    pub vsd_tau_m: f32,
    pub vsd_delta_m: f32,
    /// What each figure means, by its key.
    pub definitions: std::collections::BTreeMap<String, String>,
    pub data: String,
    pub before_data: Option<String>,
    pub device: String,
    pub seconds: f64,
    /// INGRID's updated field (the first number of views, trial 0), for the report.
    #[serde(skip)]
    pub ingrid_field: Option<crate::field::GeometryField>,
}

/// The first view of trial `trial`: trials start evenly spread over one sampling gap.
fn first_view(train_frames: usize, views: usize, trial: usize, trials: usize) -> usize {
    let gap = (train_frames / views.max(1)).max(1);
    trial * gap / trials.max(1)
}

/// Reads RUN/eval.json.
pub fn read_eval(path: &Path) -> Result<EvalReport, StageError> {
    crate::input::read_json(path).map_err(|e| StageError::Run {
        path: path.into(),
        message: e.to_string(),
    })
}

/// The before-interaction dataset: `before` when given, else the one visibility.json names.
pub(super) fn before_dataset(
    run: &Path,
    before: Option<&Path>,
) -> Result<Option<Dataset>, StageError> {
    let dir: Option<PathBuf> = match before {
        Some(b) => Some(b.into()),
        None => super::Run::at(run)
            .visibility_summary()
            .ok()
            .map(|v| PathBuf::from(v.data()))
            .filter(|p| p.join("transforms.json").exists()),
    };
    let data = dir.map(|d| Dataset::open(&d)).transpose()?;
    if let Some(d) = &data {
        super::fit_stage::check_fitted_on(run, d, "--before")?;
    }
    Ok(data)
}

/// Table II's instance sets that one identification gives: INGRID's (the identified
/// instances where an interaction resolved the component, a passive guess elsewhere:
/// `identify::answer`) and the identified instances alone; and the answer per component.
fn identified_sets(
    tree: &crate::tree::Tree,
    id: &Identification,
) -> (InstanceSets, Vec<ComponentAnswer>) {
    let extended = id.extended_tree(tree);
    let components = answer(tree, id);
    let points = |nodes: &mut dyn Iterator<Item = usize>| -> Vec<Vec<u32>> {
        nodes.map(|n| extended.nodes[n].points.clone()).collect()
    };
    let sets = vec![
        (
            "ingrid".into(),
            points(&mut components.iter().flat_map(|c| c.nodes.iter().copied())),
        ),
        (
            "identified".into(),
            points(&mut id.instances.iter().map(|i| i.node)),
        ),
    ];
    (sets, components)
}

/// Table II's instance sets that need no interaction: each level's nodes, the leaves and the
/// two perfect groupings of the points.
fn passive_sets(state: &RunState, before: &Dataset) -> Result<InstanceSets, StageError> {
    let tree = &state.tree;
    let members = |pick: &dyn Fn(&crate::tree::Node) -> bool| -> Vec<Vec<u32>> {
        tree.nodes
            .iter()
            .filter(|n| pick(n))
            .map(|n| n.points.clone())
            .collect()
    };
    let mut sets: InstanceSets = Vec::new();
    for level in crate::base::LEVELS {
        sets.push((
            level.into(),
            members(&|n| n.level == level || n.also_levels.iter().any(|l| l == level)),
        ));
    }
    sets.push(("leaves".into(), members(&|n| n.is_leaf())));
    sets.extend(perfect_grouping_of(before, &state.points)?);
    Ok(sets)
}

/// Table II: the rows of trial 0 (INGRID's and the identified instances, then the passive
/// sets) with its answer per component, every trial's identified rows, and their spread.
struct Table2 {
    rows: Vec<Table2Row>,
    components: Vec<ComponentAnswer>,
    trials: Vec<Table2Trial>,
    spread: Vec<Table2Spread>,
}

/// One trial's identification from `trials` (trial, its new frames, the identification);
/// masks over `views` of the dataset before (`rendered_mask_views`).
fn table2(
    state: &RunState,
    before: &Dataset,
    views: &[MaskView],
    trials: &[(usize, Vec<usize>, Identification)],
) -> Result<Table2, StageError> {
    let seen = state
        .visibility
        .seen_points(&state.points, super::LOW_VISIBILITY);
    let score = |sets: InstanceSets| -> Result<Vec<Table2Row>, StageError> {
        sets.into_iter()
            .map(|(name, instances)| {
                let (scores, _) =
                    score_instances(before, &state.points, Some(&seen), views, &name, &instances);
                Ok(Table2Row::of(scores))
            })
            .collect()
    };
    let mut scored = Vec::new();
    for (trial, frames, id) in trials {
        let (sets, components) = identified_sets(&state.tree, id);
        scored.push(Table2Trial {
            trial: *trial,
            frames: frames.clone(),
            rows: score(sets)?,
            components,
        });
    }
    let (first_rows, components) = scored.first().map_or((Vec::new(), Vec::new()), |t| {
        (t.rows.clone(), t.components.clone())
    });
    let spread = first_rows
        .iter()
        .map(|r| {
            let of = |pick: fn(&Table2Row) -> Option<f32>| {
                Spread::of(scored.iter().map(|t| {
                    t.rows
                        .iter()
                        .find(|x| x.method == r.method)
                        .and_then(pick)
                        .map(f64::from)
                }))
            };
            Table2Spread {
                method: r.method.clone(),
                precision: of(|x| x.precision),
                recall: of(|x| x.recall),
                mask_recall: of(|x| x.mask_recall),
            }
        })
        .collect();
    let mut rows = first_rows;
    rows.extend(score(passive_sets(state, before)?)?);
    Ok(Table2 {
        rows,
        components,
        trials: scored,
        spread,
    })
}

/// Why `after` cannot be evaluated with `s` (no ground truth, too few training frames),
/// checked before the run is loaded.
fn after_problem(after: &Dataset, s: &EvalSettings) -> Result<(), StageError> {
    let after_dir = after.root.as_path();
    if !after
        .frames_in(Split::Eval)
        .any(|f| f.depth.is_some() && f.instance.is_some())
    {
        return Err(StageError::Run {
            path: after_dir.join("transforms.json"),
            message: "no eval frame has depth and instance images: Table I needs ground truth"
                .into(),
        });
    }
    let train = after.frames_in(Split::Train).count();
    if let Some(&v) = s.views.iter().find(|&&v| v > train) {
        return Err(StageError::Settings(format!(
            "--views {v}: the after-dataset {} has {train} training frames",
            after_dir.display()
        )));
    }
    Ok(())
}

/// Runs every (views, trial, method) update of `s` and scores it; `progress` gets one line
/// per update.
pub fn run_eval_stage(
    ctx: &GpuContext,
    run: &Path,
    after_dir: &Path,
    before: Option<&Path>,
    s: &EvalSettings,
    progress: &mut dyn FnMut(&str),
) -> Result<EvalReport, StageError> {
    s.check()?;
    let after = Dataset::open(after_dir)?;
    after_problem(&after, s)?;
    let state = RunState::load(run)?;
    let before = before_dataset(run, before)?;
    evaluate_run(ctx, &state, &after, before.as_ref(), s, progress)
}

/// The evaluation of a loaded run against a loaded after-dataset (and before-dataset).
fn evaluate_run(
    ctx: &GpuContext,
    state: &RunState,
    after: &Dataset,
    before: Option<&Dataset>,
    s: &EvalSettings,
    progress: &mut dyn FnMut(&str),
) -> Result<EvalReport, StageError> {
    let start = std::time::Instant::now();
    let marcher = RayMarcher::new(ctx)?;
    let march = state.field.march();
    let stale = score_geometry(ctx, &marcher, after, &state.field.geometry, &march)?;
    let train = after.frames_in(Split::Train).count();
    let mut table1 = Vec::new();
    let (mut table2_ids, mut ingrid_field) = (Vec::new(), None);
    let total = s.views.len() * s.trials * s.methods.len();
    for &v in &s.views {
        for trial in 0..s.trials {
            let frames = farthest_point_views(after, v, first_view(train, v, trial, s.trials));
            for &method in &s.methods {
                let settings = UpdateSettings { method, ..s.update };
                let r = update(ctx, state, after, &frames, &settings)?;
                let g = score_geometry(ctx, &marcher, after, &r.geometry, &march)?;
                progress(&format!(
                    "eval {}/{total}: {} from {v} view(s), trial {trial}: VSD {:.4}, depth {:.4} m, IoU {:.3}, {:.1} s",
                    table1.len() + 1,
                    method.name(),
                    g.vsd_bop,
                    g.depth_l1_m,
                    g.mask_iou,
                    r.times.total_s
                ));
                if v == s.views[0] && method.uses_identification() {
                    if !table2_ids.iter().any(|(t, _, _)| *t == trial)
                        && let Some(id) = &r.identification
                    {
                        table2_ids.push((trial, frames.clone(), id.clone()));
                    }
                    if trial == 0 && method == Method::UpdateFinetuneVisibility {
                        ingrid_field = Some(r.geometry.clone());
                    }
                }
                table1.push(Table1Row {
                    method: method.name().into(),
                    views: v,
                    trial,
                    vsd_bop: g.vsd_bop,
                    depth_l1_m: g.depth_l1_m,
                    mask_iou: g.mask_iou,
                    seconds: r.times.total_s,
                    frames: frames.clone(),
                    finetuned_nodes: r.finetuned,
                    times: r.times,
                });
            }
        }
    }
    let t2 = match before {
        Some(b) => {
            let views = rendered_mask_views(
                ctx,
                &marcher,
                b,
                &state.field.geometry,
                &march,
                &state.points,
            )?;
            table2(state, b, &views, &table2_ids)?
        }
        None => Table2 {
            rows: Vec::new(),
            components: Vec::new(),
            trials: Vec::new(),
            spread: Vec::new(),
        },
    };
    Ok(EvalReport {
        table1_means: means(&table1),
        table1_spread: spreads(&table1),
        table1,
        table2: t2.rows,
        components: t2.components,
        table2_trials: t2.trials,
        table2_spread: t2.spread,
        stale,
        vsd_tau_m: crate::eval::VSD_TAU_M,
        vsd_delta_m: crate::eval::VSD_DELTA_M,
        definitions: [
            ("vsd_bop", "scene-level BOP VSD: per eval view, the fraction of (estimated visible ∪ true object) pixels not covered by both with |depth difference| < tau; the estimate is visible where opacity > 0.5 and its depth is at most delta behind the true depth; mean over views, lower is better"),
            ("depth_l1_m", "mean |rendered - true planar depth| over ground-truth object pixels"),
            ("mask_iou", "IoU of rendered opacity > 0.5 with the ground-truth object pixels, over all eval views"),
            ("seconds", "the whole update: loading the new views, identification, cut and paste, new-view visibility and finetuning (scratch: its training)"),
            ("table2", "on the dataset before the interaction; precision / recall: mean best 3D-box IoU per predicted / ground-truth box; *_one_to_one: Hungarian; mask_recall: fraction of (eval view, object) pairs with an instance mask IoU > 0.75, an instance's mask being the pixels of the run's rendered field that show its points (the first point along each ray, within 1 voxel, from 2 voxels in front of where the ray reaches opacity 0.5 to 8 behind); ingrid = per connected component, the instances identified from the first number of views (trial 0; every trial in table2_trials, their mean, lowest and highest in table2_spread) where the interaction resolved it (`components[].resolved`), else the topmost mid-level nodes of its subtree (a passive guess, no ground truth); identified = the identified instances alone; coarse / mid / fine = the tree's nodes of that level; leaves = the tree's leaves; perfect_grouping = the run's points grouped by the ground-truth object the training views see at them (the bound of any grouping); perfect_grouping_all = every point, an unverified one with the object of the nearest verified point within 3 cm (a right grouping that drops nothing: a reference, not a bound, since leaving fog out as noise can score above it); boxes span an instance's seen points (visibility >= 0.5) and reach down to its support"),
        ]
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .into(),
        data: after.root.display().to_string(),
        before_data: before.map(|b| b.root.display().to_string()),
        device: ctx.summary.name.clone(),
        seconds: start.elapsed().as_secs_f64(),
        ingrid_field,
    })
}

/// `ingrid-gpu eval`: the evaluation, then RUN/eval.json and RUN/report.md (+ RUN/report/).
pub fn run_eval_and_report(
    ctx: &GpuContext,
    run: &Path,
    after_dir: &Path,
    before: Option<&Path>,
    s: &EvalSettings,
    progress: &mut dyn FnMut(&str),
) -> Result<(EvalReport, PathBuf), StageError> {
    s.check()?;
    let after = Dataset::open(after_dir)?;
    after_problem(&after, s)?;
    let state = RunState::load(run)?;
    let before = before_dataset(run, before)?;
    let report = evaluate_run(ctx, &state, &after, before.as_ref(), s, progress)?;
    super::write_json(&run.join(artifact::EVAL), &report)?;
    super::record_inputs(run, artifact::EVAL, &super::update_stage::MADE_FROM)?;
    let md = super::report::write_report(
        ctx,
        &state,
        &after,
        before.as_ref(),
        &report,
        report.ingrid_field.as_ref(),
    )?;
    Ok((report, md))
}

/// Means over trials per (method, views), in first-seen order; `trial` holds the number of
/// trials averaged.
/// The spread of table1's figures per (method, views), in the order of `means`.
fn spreads(rows: &[Table1Row]) -> Vec<Table1Spread> {
    means(rows)
        .iter()
        .map(|m| {
            let mine: Vec<&Table1Row> = rows
                .iter()
                .filter(|r| r.method == m.method && r.views == m.views)
                .collect();
            let of = |pick: fn(&Table1Row) -> f64| Spread::of(mine.iter().map(|r| Some(pick(r))));
            Table1Spread {
                method: m.method.clone(),
                views: m.views,
                vsd_bop: of(|r| r.vsd_bop),
                depth_l1_m: of(|r| r.depth_l1_m),
                mask_iou: of(|r| r.mask_iou),
            }
        })
        .collect()
}

fn means(rows: &[Table1Row]) -> Vec<Table1Row> {
    let mut out: Vec<(Table1Row, usize)> = Vec::new();
    for r in rows {
        match out
            .iter_mut()
            .find(|(m, _)| m.method == r.method && m.views == r.views)
        {
            Some((m, n)) => {
                m.vsd_bop += r.vsd_bop;
                m.depth_l1_m += r.depth_l1_m;
                m.mask_iou += r.mask_iou;
                m.seconds += r.seconds;
                *n += 1;
            }
            None => out.push((r.clone(), 1)),
        }
    }
    out.into_iter()
        .map(|(mut m, n)| {
            let k = n as f64;
            m.vsd_bop /= k;
            m.depth_l1_m /= k;
            m.mask_iou /= k;
            m.seconds /= k;
            m.trial = n;
            m.frames.clear();
            m
        })
        .collect()
}
