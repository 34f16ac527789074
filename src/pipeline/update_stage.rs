//! The update stage: the run's field, points, tree and visibility + a few new views of the
//! changed scene -> RUN/instances.json (identification) and RUN/update/ (the updated
//! field.safetensors, visibility.safetensors and update.json), by one of the four methods of
//! `finetune`. Nothing in the run changes unless the whole update succeeds.

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::{DVec3, Vec3};
use serde::{Deserialize, Serialize};

use super::fit_file::read_fit;
use super::{Maker, Remedy, StageError, run_error};
use crate::artifact;
use crate::data::{Dataset, RenderSource, Split};
use crate::field::GeometryField;
use crate::field::grid::GridParams;
use crate::field::io::{FieldFile, save_field};
use crate::field::points::{DEFAULT_ALPHA, SurfacePoints};
use crate::field::train::fit::FitSettings;
use crate::field::train::training_rays::TrainingRays;
use crate::finetune::paste::{cut_and_paste, instance_voxels};
use crate::finetune::{
    FinetuneSettings, Method, finetune, finetune_fit_settings, newly_visible, reopen_unknown_space,
    stale_space, trainable_voxels,
};
use crate::gpu::GpuContext;
use crate::identify::chamfer::ObservedView;
use crate::identify::mask_join::join_instances;
use crate::identify::mask_split::{MASK_LEVEL, PointLabels, point_labels, split_instances};
use crate::identify::{
    Executed, Grasped, Identification, IdentifySettings, Instance, InstancesFile, identify,
    load_views, write_instances,
};
use crate::robot::execution::ExecutionFile;
use crate::tree::Tree;
use crate::visibility::{VisibilityField, save_visibility, training_pixel_rays, visibility_field};

/// What an update reads from the run, loaded once (eval runs many updates on it).
pub struct RunState {
    pub run: PathBuf,
    pub field: FieldFile,
    pub points: SurfacePoints,
    pub tree: Tree,
    pub visibility: VisibilityField,
    /// The executed actions from execution.json (one per component acted on).
    pub executed: Vec<Executed>,
    pub fit: FitSettings,
    /// The points' labels in the training views' mid masks (`identify::mask_split`), read on
    /// the first update that asks and kept for the next (an eval runs many): `None` where the
    /// run names no dataset.
    mask_labels: std::cell::OnceCell<Option<PointLabels>>,
}

/// The executed moves of execution.json (displacement and, where recorded, grasp).
fn executed_actions(e: &ExecutionFile) -> Vec<Executed> {
    let vec3 = |d: [f64; 3]| DVec3::from_array(d).as_vec3();
    e.moves()
        .into_iter()
        .map(|m| Executed {
            displacement: vec3(m.displacement),
            grasp: m.grasp.as_ref().map(|g| Grasped {
                position: vec3(g.position),
                width: g.width as f32,
            }),
        })
        .collect()
}

/// The run's files an update (and an evaluation, which runs updates) is made from.
pub(super) const MADE_FROM: [&str; 5] = [
    artifact::FIELD,
    artifact::POINTS,
    artifact::TREE,
    artifact::VISIBILITY,
    artifact::EXECUTION,
];

/// RUN/update/update.json, by its name in the run folder (provenance.json's key).
pub const UPDATED_SUMMARY: &str = "update/update.json";

impl RunState {
    pub fn load(run: &Path) -> Result<Self, StageError> {
        let run = &super::Run::at(run);
        // every input at once, so that each file is hashed once (a field: about 0.2 s)
        run.check(&MADE_FROM)?;
        let field = run.field()?;
        let (points, tree) = super::tree_stage::read_points_and_tree(run)?;
        let vis_path = run.join(artifact::VISIBILITY);
        if !vis_path.exists() {
            return Err(super::refused(
                &vis_path,
                "missing",
                Remedy::RunFirst(Maker::Visibility),
            ));
        }
        let visibility = run.visibility()?;
        if visibility.grid != field.geometry.grid {
            return Err(run_error(
                &vis_path,
                "its grid differs from field.safetensors",
            ));
        }
        let execution_path = run.join(artifact::EXECUTION);
        let executed = match execution_path.exists() {
            true => Some(run.execution()?),
            false => None,
        }
        .filter(|e| e.success)
        .map(|e| executed_actions(&e))
        .unwrap_or_default();
        let fit_path = run.join(artifact::FIT);
        // an updated run's folder has update.json instead: the defaults at the field's voxel
        let fit = match fit_path.exists() {
            true => read_fit(&fit_path)?.report.settings,
            false => FitSettings {
                voxel: field.geometry.grid.voxel_size,
                ..FitSettings::default()
            },
        };
        Ok(Self {
            run: run.to_path_buf(),
            field,
            points,
            tree,
            visibility,
            executed,
            fit,
            mask_labels: std::cell::OnceCell::new(),
        })
    }

    /// The workspace of `data`, checked to give this run's grid and, where both datasets say
    /// where they came from (`ingrid.source`), to be of the run's scene and rig.
    pub fn workspace_of(&self, data: &Dataset) -> Result<(Vec3, Vec3), StageError> {
        if let Some(before) = super::eval_stage::before_dataset(&self.run, None)? {
            check_same_capture(&before, data)?;
        }
        let ws = (data.workspace_min, data.workspace_max);
        let grid = GridParams::covering(ws.0, ws.1, self.field.geometry.grid.voxel_size);
        if grid != self.field.geometry.grid {
            return Err(run_error(
                &data.root.join("transforms.json"),
                format!(
                    "ingrid.workspace_min/max {:?} .. {:?} disagree with the run's field grid ({:?} .. {:?}): the new views are of another workspace",
                    ws.0,
                    ws.1,
                    self.field.geometry.grid.min(),
                    self.field.geometry.grid.max()
                ),
            ));
        }
        Ok(ws)
    }
}

/// Refuses new views `after` of another scene or rig than the run's dataset `before`, by
/// their `ingrid.source` records (datasets without one, such as captures, pass): the scene's
/// name, and for rendered datasets the rig (image size, field of view, radius, target).
fn check_same_capture(before: &Dataset, after: &Dataset) -> Result<(), StageError> {
    let (Some(b), Some(a)) = (&before.meta.ingrid.source, &after.meta.ingrid.source) else {
        return Ok(());
    };
    let (b, a) = (RenderSource::of(b), RenderSource::of(a));
    // a key that both datasets record, with different values
    fn differs<T: PartialEq + std::fmt::Debug>(
        x: &Option<T>,
        y: &Option<T>,
    ) -> Option<(String, String)> {
        let (x, y) = (x.as_ref()?, y.as_ref()?);
        (x != y).then(|| (format!("{x:?}"), format!("{y:?}")))
    }
    let mut keys = vec![("scene", differs(&b.scene, &a.scene))];
    if a.rendered() && b.rendered() {
        keys.extend([
            ("size", differs(&b.size, &a.size)),
            ("fov_deg", differs(&b.fov_deg, &a.fov_deg)),
            ("radius_m", differs(&b.radius_m, &a.radius_m)),
            ("target", differs(&b.target, &a.target)),
        ]);
    }
    for (key, values) in keys {
        let Some((x, y)) = values else { continue };
        return Err(run_error(
            &after.root.join("transforms.json"),
            format!(
                "ingrid.source.{key} is {y}, but the run's dataset {} has {x}: the new views are of another {}",
                before.root.display(),
                if key == "scene" { "scene" } else { "rig" }
            ),
        ));
    }
    Ok(())
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct UpdateSettings {
    pub method: Method,
    pub identify: IdentifySettings,
    pub finetune: FinetuneSettings,
}

impl UpdateSettings {
    /// The defaults of `method`'s identification and finetuning with `key=value` overrides
    /// applied (keys as in update.json's `settings`), as `update --set` takes them.
    pub fn for_method(
        method: Method,
        overrides: &[String],
    ) -> Result<Self, crate::settings::OverrideError> {
        let base = UpdateSettings {
            method,
            identify: IdentifySettings::default(),
            finetune: FinetuneSettings::default(),
        };
        crate::settings::with_overrides(&base, overrides)
    }
}

/// Refuses an update from no new view (the CLI checks before it says what it will do).
pub fn check_views(views: usize) -> Result<(), StageError> {
    match views {
        0 => Err(StageError::Settings("--views must be at least 1".into())),
        _ => Ok(()),
    }
}

/// Seconds per stage of one update.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct UpdateTimes {
    pub load_views_s: f64,
    pub identify_s: f64,
    pub paste_s: f64,
    pub new_visibility_s: f64,
    pub finetune_s: f64,
    pub total_s: f64,
}

/// `RUN/update/update.json`: what one update did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UpdateFile {
    /// `update`, `update+finetune`, `update+finetune+visibility` or `scratch`.
    pub method: String,
    /// The after-dataset's frames used as new views.
    pub views: Vec<usize>,
    /// The after-dataset.
    pub data: String,
    /// Tree nodes of the finetuned instances.
    pub finetuned_nodes: Vec<usize>,
    pub trainable_voxels: usize,
    pub times: UpdateTimes,
    pub settings: UpdateSettings,
    pub device: String,
}

pub struct UpdateResult {
    pub method: Method,
    pub views: Vec<usize>,
    pub identification: Option<Identification>,
    pub geometry: GeometryField,
    pub features: Option<crate::field::FeatureField>,
    pub visibility: Option<VisibilityField>,
    /// Tree nodes of the finetuned instances.
    pub finetuned: Vec<usize>,
    pub trainable_voxels: usize,
    pub times: UpdateTimes,
}

/// `data` restricted to the training frames `views` (and its eval frames).
fn with_views(data: &Dataset, views: &[usize]) -> Dataset {
    let mut sub = data.clone();
    sub.frames
        .retain(|f| f.split == Split::Eval || views.contains(&f.index));
    sub
}

/// Splits the instances of `id` that the run's training views' mid masks show as several
/// objects (`identify::mask_split`) and joins those they show as one (`identify::mask_join`,
/// each moved as best explains `views`), when the run names its dataset (visibility.json) and
/// `mask_split_min_points` is not 0; `id.mask_splits` and `mask_joins` stay `None` otherwise.
fn check_with_training_masks(
    state: &RunState,
    id: &mut Identification,
    views: &[ObservedView],
) -> Result<(), StageError> {
    let min_points = id.settings.mask_split_min_points;
    if min_points == 0 {
        return Ok(());
    }
    let labels = match state.mask_labels.get() {
        Some(labels) => labels,
        None => {
            let labels = super::eval_stage::before_dataset(&state.run, None)?
                .map(|before| point_labels(&before, &state.points, MASK_LEVEL))
                .transpose()?;
            state.mask_labels.get_or_init(|| labels)
        }
    };
    if let Some(labels) = labels {
        id.mask_splits = Some(split_instances(
            id,
            &state.tree,
            &state.points,
            labels,
            min_points,
        ));
        id.mask_joins = Some(join_instances(
            id,
            &state.tree,
            &state.points,
            labels,
            views,
        ));
    }
    Ok(())
}

/// The bodies the geometry update moves: `id`'s instances with the parts of a mask split that
/// kept its motion put back together, so that the paste, the visibility and the choice of what
/// to finetune are those of whole bodies, as the new views fitted them (a joined instance
/// counts as a part of the instance its largest member came from). Returns the extended tree
/// with a node per put-together body, the bodies as instances of it, and each instance's body.
fn bodies(
    tree: &Tree,
    surface: &SurfacePoints,
    id: &Identification,
) -> (Tree, Vec<Instance>, Vec<usize>) {
    let mut extended = id.extended_tree(tree);
    let mut keys: Vec<(usize, glam::Mat4)> = Vec::new();
    let mut members: Vec<Vec<usize>> = Vec::new();
    let mut body_of = Vec::with_capacity(id.instances.len());
    for (k, i) in id.instances.iter().enumerate() {
        // a join's parent is its largest member, itself maybe a mask split's part
        let mut origin = i.node;
        for _ in 0..2 {
            origin = id.identified_node(tree, origin);
        }
        let key = (origin, i.new_from_old);
        let b = match keys.iter().position(|&x| x == key) {
            Some(b) => b,
            None => {
                keys.push(key);
                members.push(Vec::new());
                keys.len() - 1
            }
        };
        members[b].push(k);
        body_of.push(b);
    }
    let bodies = members
        .iter()
        .zip(&keys)
        .map(|(m, &(key, _))| {
            let first = id.instances[m[0]].clone();
            if m.len() == 1 {
                return first;
            }
            let points = extended.points_of(m.iter().map(|&k| id.instances[k].node));
            let node = extended.nodes.len();
            let n = crate::tree::build::node(surface, node, Some(key), "body", points);
            extended.nodes.push(n);
            Instance { node, ..first }
        })
        .collect();
    (extended, bodies, body_of)
}

/// One update of the run from the new training frames `views` of `after`.
pub fn update(
    ctx: &GpuContext,
    state: &RunState,
    after: &Dataset,
    views: &[usize],
    s: &UpdateSettings,
) -> Result<UpdateResult, StageError> {
    let start = Instant::now();
    let mut times = UpdateTimes::default();
    let workspace = state.workspace_of(after)?;
    if views.is_empty() {
        return Err(run_error(
            &after.root.join("transforms.json"),
            "no new views: the dataset has no training frames to update from",
        ));
    }
    let sub = with_views(after, views);
    let rays = TrainingRays::from_dataset(&sub)?;
    times.load_views_s = start.elapsed().as_secs_f64();
    if s.method == Method::Scratch {
        let mut fit = state.fit;
        fit.iters = s.finetune.scratch_iters;
        fit.features.dim = 0;
        let t = Instant::now();
        // the run's own fit (coarse to fine where it was), with no progress to show
        let (geometry, _, _) =
            crate::field::train::fit::fit(ctx, &sub, &rays, fit, u32::MAX, &mut |_, _, _| {})?;
        times.finetune_s = t.elapsed().as_secs_f64();
        times.total_s = start.elapsed().as_secs_f64();
        return Ok(UpdateResult {
            method: s.method,
            views: views.to_vec(),
            identification: None,
            geometry,
            features: None,
            visibility: None,
            finetuned: Vec::new(),
            trainable_voxels: 0,
            times,
        });
    }
    let t = Instant::now();
    let observed = load_views(after, views, s.identify.image_size, workspace)?;
    let id = identify(
        &state.points,
        &state.tree,
        &observed,
        &state.executed,
        &s.identify,
    )
    .map_err(|error| StageError::Identify {
        after: after.root.clone(),
        error,
    })?;
    // before the geometry: a join changes what moves
    let mut id = id;
    check_with_training_masks(state, &mut id, &observed)?;
    times.identify_s = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let field = &state.field;
    let solid = field.geometry.solid(field.shift, DEFAULT_ALPHA);
    let (body_tree, bodies, body_of) = bodies(&state.tree, &state.points, &id);
    let owner = instance_voxels(
        &field.geometry.grid,
        &solid,
        &state.points,
        &body_tree,
        &bodies,
    );
    let pasted = cut_and_paste(
        &field.geometry,
        field.features.as_ref(),
        &state.visibility,
        &owner,
        &bodies,
    );
    times.paste_s = t.elapsed().as_secs_f64();

    // what the new views see of the pasted field: with the old views' visibility moved with
    // the instances, the visibility of the updated run (the next plan's); never from cameras
    // that did not capture
    let t = Instant::now();
    let new_rays = training_pixel_rays(&sub);
    let seen_now = visibility_field(
        ctx,
        &pasted.geometry,
        field.shift,
        DEFAULT_ALPHA,
        &new_rays,
        &mut |_, _| {},
    )?;
    times.new_visibility_s = t.elapsed().as_secs_f64();
    let visibility = pasted.visibility.max_with(&seen_now);
    let (mut geometry, mut features) = (pasted.geometry.clone(), pasted.features.clone());
    let (mut finetuned, mut trainable_count) = (vec![], 0);
    match s.method {
        Method::UpdateFinetune => {
            let t = Instant::now();
            (geometry, features) = finetune(
                ctx,
                workspace,
                &pasted.geometry,
                pasted.features.as_ref(),
                &rays,
                finetune_fit_settings(&state.fit, &s.finetune, views.len()),
                None,
            )?;
            times.finetune_s = t.elapsed().as_secs_f64();
            finetuned = id.instances.iter().map(|i| i.node).collect();
            trainable_count = geometry.grid.voxel_count();
        }
        Method::UpdateFinetuneVisibility => {
            let counts = newly_visible(&pasted, &seen_now, bodies.len(), &s.finetune);
            let targets: Vec<bool> = counts
                .iter()
                .map(|&c| c >= s.finetune.min_newly_visible)
                .collect();
            if targets.iter().any(|&x| x) {
                let t = Instant::now();
                let trainable = trainable_voxels(&pasted, &targets, &s.finetune);
                trainable_count = trainable.iter().filter(|&&x| x != 0).count();
                // carving as the run's fit carved (none when it did not)
                let grid = pasted.geometry.grid;
                let hull = match state.fit.carve_fraction {
                    f if f > 0.0 => rays.hull(&grid, f),
                    _ => vec![true; grid.voxel_count()],
                };
                let stale = stale_space(&pasted, &owner, &bodies, &targets, &s.finetune);
                let reopen: Vec<bool> = hull
                    .iter()
                    .zip(&stale)
                    .map(|(&inside, &old)| inside && old)
                    .collect();
                let start = reopen_unknown_space(
                    &pasted.geometry,
                    &trainable,
                    &reopen,
                    s.finetune.unknown_density,
                );
                (geometry, features) = finetune(
                    ctx,
                    workspace,
                    &start,
                    pasted.features.as_ref(),
                    &rays,
                    finetune_fit_settings(&state.fit, &s.finetune, views.len()),
                    Some(&trainable),
                )?;
                times.finetune_s = t.elapsed().as_secs_f64();
                finetuned = id
                    .instances
                    .iter()
                    .zip(&body_of)
                    .filter(|(_, b)| targets[**b])
                    .map(|(i, _)| i.node)
                    .collect();
            }
        }
        Method::Update | Method::Scratch => {}
    }
    times.total_s = start.elapsed().as_secs_f64();
    Ok(UpdateResult {
        method: s.method,
        views: views.to_vec(),
        identification: Some(id),
        geometry,
        features,
        visibility: Some(visibility),
        finetuned,
        trainable_voxels: trainable_count,
        times,
    })
}

/// `ingrid-gpu update`: one update from `views` new training views (farthest-point sampled
/// from `first_view`), written to RUN/instances.json and RUN/update/ atomically; returns the
/// update and its update.json.
pub fn run_update_stage(
    ctx: &GpuContext,
    run: &Path,
    after_dir: &Path,
    views: usize,
    first_view: usize,
    s: &UpdateSettings,
) -> Result<(UpdateResult, UpdateFile), StageError> {
    // the flags first: a refusal should not wait for the run to load
    check_views(views)?;
    let after = Dataset::open(after_dir)?;
    if let Some(problem) = crate::identify::views_problem(&after, views, first_view) {
        return Err(StageError::Settings(format!(
            "--views / --first-view: {problem}"
        )));
    }
    let state = RunState::load(run)?;
    let frames = crate::identify::farthest_point_views(&after, views, first_view);
    let result = update(ctx, &state, &after, &frames, s)?;
    // everything is written into a staging folder first, then moved into place
    let out = run.join(artifact::UPDATE_DIR);
    let staging = run.join(".update.partial");
    if staging.exists() {
        std::fs::remove_dir_all(&staging).map_err(|e| run_error(&staging, e.to_string()))?;
    }
    std::fs::create_dir_all(&staging).map_err(|e| run_error(&staging, e.to_string()))?;
    save_field(
        &staging.join(artifact::FIELD),
        &result.geometry,
        result.features.as_ref(),
        state.field.shift,
    )?;
    if let Some(v) = &result.visibility {
        save_visibility(&staging.join(artifact::VISIBILITY), v)?;
    }
    let summary = UpdateFile {
        method: result.method.name().into(),
        views: result.views.clone(),
        data: after_dir.display().to_string(),
        finetuned_nodes: result.finetuned.clone(),
        trainable_voxels: result.trainable_voxels,
        times: result.times,
        settings: *s,
        device: ctx.summary.name.clone(),
    };
    super::write_json(&staging.join(artifact::UPDATE_SUMMARY), &summary)?;
    if let Some(id) = &result.identification {
        write_instances(
            &staging.join(artifact::INSTANCES),
            &InstancesFile::of(id, after_dir),
        )
        .map_err(|e| run_error(&e.path, e.message))?;
    }
    // what the old update's answer made goes first, so that a kill from here on leaves it
    // missing rather than beside another update's instances
    let old_answer = [
        artifact::INSTANCES,
        artifact::INSTANCES_PLY,
        artifact::MESHES,
    ];
    super::fit_stage::remove_artifacts(run, old_answer)?;
    if out.exists() {
        std::fs::remove_dir_all(&out).map_err(|e| run_error(&out, e.to_string()))?;
    }
    std::fs::rename(&staging, &out).map_err(|e| run_error(&out, e.to_string()))?;
    let mut made = vec![UPDATED_SUMMARY];
    if let Some(id) = &result.identification {
        write_instances(
            &run.join(artifact::INSTANCES),
            &InstancesFile::of(id, after_dir),
        )
        .map_err(|e| run_error(&e.path, e.message))?;
        super::answer_files::write_answer_files(run, &state, id)?;
        made.extend([
            artifact::INSTANCES,
            artifact::INSTANCES_PLY,
            artifact::MESHES,
        ]);
    }
    // one hash of each input for all of them (a field is about 0.2 s a hash)
    super::record_inputs_of_all(run, &made, &MADE_FROM)?;
    Ok((result, summary))
}
