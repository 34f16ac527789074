//! The stage functions, one per command of the same name, each run without the interpreter's
//! lock (`detached`).

use std::path::{Path, PathBuf};

use ingrid::data::Dataset;
use ingrid::field::train::fit::FitSettings;
use ingrid::field::train::training_rays::TrainingRays;
use ingrid::finetune::Method;
use ingrid::pipeline;
use ingrid::robot::pick_place::PickPlaceSettings;
use pyo3::prelude::*;

use super::{IngridError, bad_argument, detached, fail, gpu, json};

pub fn add(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(check_data, m)?)?;
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add_function(wrap_pyfunction!(import_capture, m)?)?;
    m.add_function(wrap_pyfunction!(fit, m)?)?;
    m.add_function(wrap_pyfunction!(render_field, m)?)?;
    m.add_function(wrap_pyfunction!(points, m)?)?;
    m.add_function(wrap_pyfunction!(tree, m)?)?;
    m.add_function(wrap_pyfunction!(visibility, m)?)?;
    m.add_function(wrap_pyfunction!(plan, m)?)?;
    m.add_function(wrap_pyfunction!(execute, m)?)?;
    m.add_function(wrap_pyfunction!(update, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(interact, m)?)?;
    Ok(())
}

/// `check-data`: the dataset's summary and warnings.
#[pyfunction]
fn check_data(py: Python<'_>, data: PathBuf) -> PyResult<String> {
    detached(py, || json(&pipeline::check_dataset(&data).map_err(fail)?))
}

/// `render` (the simulator): a scene file rendered into a dataset folder.
#[pyfunction]
#[pyo3(signature = (scene, out, size=256, views=50, eval_views=33, mask_noise=0.5, normal_noise_deg=0.0, seed=0, overwrite=false))]
#[allow(clippy::too_many_arguments)]
fn render(
    py: Python<'_>,
    scene: PathBuf,
    out: PathBuf,
    size: u32,
    views: u32,
    eval_views: u32,
    mask_noise: f32,
    normal_noise_deg: f32,
    seed: u64,
    overwrite: bool,
) -> PyResult<()> {
    use ingrid::world::synth::{SynthSettings, render_dataset};
    detached(py, || {
        let scene = ingrid::world::Scene::load(&scene).map_err(fail)?;
        let mut s = SynthSettings::for_scene(&scene);
        s.rig.size = size;
        s.rig.train_views = views;
        s.rig.eval_views = eval_views;
        s.mask_noise.level = mask_noise;
        s.normal_noise_deg = normal_noise_deg;
        s.seed = seed;
        render_dataset(&scene, &s, Path::new(&out), overwrite, &|_, _| {}).map_err(fail)?;
        Ok(())
    })
}

/// `import`: a nerfstudio capture with SAM's masks and normal images into a dataset;
/// returns the import's summary.
#[pyfunction]
#[pyo3(signature = (capture, sam, normals, out, scale, normal_frame="opengl", table_plane=None, plane_tolerance=0.01, workspace_size=[0.5, 0.6, 0.3], table_area=0.25, eval_every=0, overwrite=false))]
#[allow(clippy::too_many_arguments)]
fn import_capture(
    py: Python<'_>,
    capture: PathBuf,
    sam: PathBuf,
    normals: PathBuf,
    out: PathBuf,
    scale: f32,
    normal_frame: &str,
    table_plane: Option<[f32; 4]>,
    plane_tolerance: f32,
    workspace_size: [f32; 3],
    table_area: f32,
    eval_every: usize,
    overwrite: bool,
) -> PyResult<String> {
    use ingrid::data::import::{ImportSettings, NormalFrame, import, table::Plane};
    let normal_frame = match normal_frame {
        "opengl" => NormalFrame::Opengl,
        "opencv" => NormalFrame::Opencv,
        other => {
            return Err(bad_argument(
                "normal_frame",
                format!("{other:?}: expected \"opengl\" or \"opencv\""),
            ));
        }
    };
    let table_plane = match table_plane {
        Some(abcd) => Some(Plane::from_coefficients(abcd).ok_or_else(|| {
            bad_argument(
                "table_plane",
                "A, B, C, D needs a non-zero normal (A, B, C)",
            )
        })?),
        None => None,
    };
    let settings = ImportSettings {
        capture,
        sam,
        normals,
        normal_frame,
        scale,
        table_plane,
        plane_tolerance_m: plane_tolerance,
        workspace_size: glam::Vec3::from_array(workspace_size),
        table_area,
        eval_every,
    };
    detached(py, || {
        json(&import(&settings, &out, overwrite, &|_, _| {}).map_err(fail)?)
    })
}

/// `fit`: trains the fields of `data` into the run folder `run`; returns fit.json.
#[pyfunction]
#[pyo3(signature = (data, run, iters=None, voxel=None, rays=None, feature_dim=None, seed=0, overrides=Vec::new(), overwrite=false))]
#[allow(clippy::too_many_arguments)]
fn fit(
    py: Python<'_>,
    data: PathBuf,
    run: PathBuf,
    iters: Option<u32>,
    voxel: Option<f32>,
    rays: Option<u32>,
    feature_dim: Option<usize>,
    seed: u64,
    overrides: Vec<String>,
    overwrite: bool,
) -> PyResult<String> {
    detached(py, || {
        let settings = FitSettings::with_choices(iters, voxel, rays, feature_dim, seed)
            .and_then(|s| s.with_overrides(&overrides))
            .map_err(fail)?;
        pipeline::check_fit_target(&run, &data, overwrite).map_err(fail)?;
        let ctx = gpu()?;
        let data = Dataset::open(&data).map_err(fail)?;
        let rays = TrainingRays::from_dataset(&data).map_err(fail)?;
        let outcome = pipeline::run_fit_stage(
            &ctx,
            &data,
            &rays,
            &run,
            settings,
            overwrite,
            0,
            &mut |_, _, _| {},
        )
        .map_err(fail)?;
        json(&outcome.file)
    })
}

/// `render-field`: the run's field rendered from the dataset's cameras (`frames`, default:
/// the first training and the first eval frame) into the folder `out`; returns the folder,
/// the frames and the depth scale.
#[pyfunction]
#[pyo3(signature = (run, data, out, frames=Vec::new(), overwrite=false))]
fn render_field(
    py: Python<'_>,
    run: PathBuf,
    data: PathBuf,
    out: PathBuf,
    frames: Vec<usize>,
    overwrite: bool,
) -> PyResult<String> {
    detached(py, || {
        let ctx = gpu()?;
        let data = Dataset::open(&data).map_err(fail)?;
        let (dir, frames, palette) =
            pipeline::run_render_field_stage(&ctx, &run, &data, &out, &frames, overwrite)
                .map_err(fail)?;
        json(&serde_json::json!({
            "out": dir,
            "frames": frames,
            "depth_near_m": palette.depth_near_m,
            "depth_far_m": palette.depth_far_m,
        }))
    })
}

/// `points`: the surface points of the run's field (where a voxel's alpha reaches `alpha`)
/// into points.safetensors and points.ply; returns their count and feature channels.
#[pyfunction]
#[pyo3(signature = (run, alpha=ingrid::field::points::POINTS_ALPHA, overwrite=false))]
fn points(py: Python<'_>, run: PathBuf, alpha: f32, overwrite: bool) -> PyResult<String> {
    detached(py, || {
        let stage = pipeline::run_points_stage(&run, alpha, overwrite).map_err(fail)?;
        json(&serde_json::json!({
            "points": stage.points.positions.len(),
            "feature_dim": stage.points.dim,
        }))
    })
}

/// `tree`: clusters the run's surface points into the instance candidate tree; returns
/// tree.json's tree.
#[pyfunction]
#[pyo3(signature = (run, overrides=Vec::new(), overwrite=false))]
fn tree(py: Python<'_>, run: PathBuf, overrides: Vec<String>, overwrite: bool) -> PyResult<String> {
    detached(py, || {
        let defaults = pipeline::TreeStageSettings::default();
        let settings = ingrid::settings::with_overrides(&defaults, &overrides).map_err(fail)?;
        let stage = pipeline::run_tree_stage(&run, &settings, overwrite).map_err(fail)?;
        json(&stage.tree)
    })
}

/// `visibility`: the visibility field from the dataset's training rays; returns
/// visibility.json.
#[pyfunction]
#[pyo3(signature = (run, data, overwrite=false))]
fn visibility(py: Python<'_>, run: PathBuf, data: PathBuf, overwrite: bool) -> PyResult<String> {
    detached(py, || {
        let ctx = gpu()?;
        let data = Dataset::open(&data).map_err(fail)?;
        let (_, summary) =
            pipeline::run_visibility_stage(&ctx, &run, &data, &[], overwrite, &mut |_, _| {})
                .map_err(fail)?;
        json(&summary)
    })
}

/// `plan`: scores every action and chooses one per connected component; returns actions.json.
#[pyfunction]
#[pyo3(signature = (run, data, overrides=Vec::new(), overwrite=false))]
fn plan(
    py: Python<'_>,
    run: PathBuf,
    data: PathBuf,
    overrides: Vec<String>,
    overwrite: bool,
) -> PyResult<String> {
    detached(py, || {
        let defaults = ingrid::action::ActionSettings::default();
        let settings = ingrid::settings::with_overrides(&defaults, &overrides).map_err(fail)?;
        let ctx = gpu()?;
        let data = Dataset::open(&data).map_err(fail)?;
        let (plan, _) = pipeline::run_plan_stage(&ctx, true, &run, &data, &settings, overwrite)
            .map_err(fail)?;
        json(&plan)
    })
}

/// The pick and place settings of `execute` and `interact`: the lift and speed of the
/// trajectory and where the arm's base stands, `(x, y, z)` or `(x, y, z, yaw_deg)`.
fn pick_place(lift_m: f64, speed: f64, robot_base: &[f64]) -> PyResult<PickPlaceSettings> {
    let base = super::robot::robot_base_of(robot_base)?;
    Ok(PickPlaceSettings {
        lift_m,
        speed,
        base,
        ..Default::default()
    })
}

/// `execute`: grasps and plans the pick and place of each component's action; with a scene,
/// moves the simulated world and renders the after-dataset into `out`. Returns execution.json.
#[pyfunction]
#[pyo3(signature = (run, scene=None, out=None, seed=0, lift_m=0.2, speed=0.5, robot_base=vec![-0.5, 0.0, 0.0], overwrite=false))]
#[allow(clippy::too_many_arguments)]
fn execute(
    py: Python<'_>,
    run: PathBuf,
    scene: Option<PathBuf>,
    out: Option<PathBuf>,
    seed: u64,
    lift_m: f64,
    speed: f64,
    robot_base: Vec<f64>,
    overwrite: bool,
) -> PyResult<String> {
    let settings = pick_place(lift_m, speed, &robot_base)?;
    detached(py, || {
        let e = pipeline::run_execute_stage(
            &run,
            scene.as_deref(),
            out.as_deref(),
            seed,
            &settings,
            overwrite,
        )
        .map_err(fail)?;
        json(&e.file)
    })
}

/// The update method named `name` (`update`, `update+finetune`, ...).
fn method(name: &str) -> PyResult<Method> {
    Method::parse(name).ok_or_else(|| {
        let names: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
        IngridError::new_err(format!(
            "method {name}: expected one of {}",
            names.join(", ")
        ))
    })
}

fn methods(names: &[String]) -> PyResult<Vec<Method>> {
    match names.is_empty() {
        true => Ok(Method::ALL.to_vec()),
        false => names.iter().map(|m| method(m)).collect(),
    }
}

fn update_settings(method: Method, overrides: &[String]) -> PyResult<pipeline::UpdateSettings> {
    pipeline::UpdateSettings::for_method(method, overrides).map_err(fail)
}

/// `update`: identifies the instances in `views` new views of the changed scene (the dataset
/// `data`) and updates the geometry; returns update.json and instances.json.
#[pyfunction]
#[pyo3(signature = (run, data, views=2, first_view=0, method="update+finetune+visibility", overrides=Vec::new()))]
fn update(
    py: Python<'_>,
    run: PathBuf,
    data: PathBuf,
    views: usize,
    first_view: usize,
    method: &str,
    overrides: Vec<String>,
) -> PyResult<String> {
    let s = update_settings(self::method(method)?, &overrides)?;
    detached(py, || {
        let ctx = gpu()?;
        let (r, file) =
            pipeline::run_update_stage(&ctx, &run, &data, views, first_view, &s).map_err(fail)?;
        let instances = r
            .identification
            .as_ref()
            .map(|id| ingrid::identify::InstancesFile::of(id, &data));
        json(&serde_json::json!({ "update": file, "instances": instances }))
    })
}

/// `eval`: Tables I and II for the run and its after-dataset `data`; writes eval.json and
/// report.md and returns eval.json.
#[pyfunction]
#[pyo3(signature = (run, data, before=None, views=vec![2, 4, 8, 16], trials=3, methods=Vec::new(), overrides=Vec::new()))]
#[allow(clippy::too_many_arguments)]
fn evaluate(
    py: Python<'_>,
    run: PathBuf,
    data: PathBuf,
    before: Option<PathBuf>,
    views: Vec<usize>,
    trials: usize,
    methods: Vec<String>,
    overrides: Vec<String>,
) -> PyResult<String> {
    let settings = pipeline::EvalSettings {
        views,
        trials,
        methods: self::methods(&methods)?,
        update: update_settings(Method::UpdateFinetuneVisibility, &overrides)?,
    };
    detached(py, || {
        let ctx = gpu()?;
        let (report, _) = pipeline::run_eval_and_report(
            &ctx,
            &run,
            &data,
            before.as_deref(),
            &settings,
            &mut |_| {},
        )
        .map_err(fail)?;
        json(&report)
    })
}

/// One interaction on the fitted run (`pipeline::interact`, what `demo` does after its fit):
/// visibility from `before`, tree, plan, execute in the simulated world `scene` (the
/// after-dataset rendered into `after`), update from `views` new views, eval. Every stage's
/// files are rewritten. Returns eval.json, execution.json, the report's path and the roots of
/// the components the interaction left unresolved. `overrides` are `update`'s `--set`
/// strings, for the update and the evaluation's.
#[pyfunction]
#[pyo3(signature = (run, before, scene, after, views=2, eval_views=vec![2, 4, 8, 16], trials=3, methods=Vec::new(), seed=0, lift_m=0.2, speed=0.5, robot_base=vec![-0.5, 0.0, 0.0], overrides=Vec::new()))]
#[allow(clippy::too_many_arguments)]
fn interact(
    py: Python<'_>,
    run: PathBuf,
    before: PathBuf,
    scene: PathBuf,
    after: PathBuf,
    views: usize,
    eval_views: Vec<usize>,
    trials: usize,
    methods: Vec<String>,
    seed: u64,
    lift_m: f64,
    speed: f64,
    robot_base: Vec<f64>,
    overrides: Vec<String>,
) -> PyResult<String> {
    let update = update_settings(Method::UpdateFinetuneVisibility, &overrides)?;
    let mut s = pipeline::InteractionSettings {
        pick_place: pick_place(lift_m, speed, &robot_base)?,
        seed,
        update_views: views,
        update,
        ..Default::default()
    };
    s.eval.update = update;
    s.eval.views = eval_views;
    s.eval.trials = trials;
    s.eval.methods = self::methods(&methods)?;
    detached(py, || {
        let ctx = gpu()?;
        let paths = pipeline::InteractionPaths {
            run: &run,
            before: &before,
            scene: &scene,
            after: &after,
        };
        let done = pipeline::interact(&ctx, paths, &s, &mut |_| {}).map_err(fail)?;
        json(&serde_json::json!({
            "eval": done.eval,
            "execution": done.execution.file,
            "report": done.report,
            "unresolved": done.unresolved(),
        }))
    })
}
