//! `ingrid._ingrid`: the library's stages and the run folder's typed artifacts for Python.
//! Each function calls the same stage function as the command of the same name
//! (`ingrid::pipeline`), and returns the artifact it wrote as JSON text, which
//! `ingrid/__init__.py` turns into Python objects. Errors are `ingrid.IngridError`, with the
//! message the command line prints (the file and the field named).

use std::path::{Path, PathBuf};

use ingrid::data::Dataset;
use ingrid::field::train::fit::FitSettings;
use ingrid::field::train::training_rays::TrainingRays;
use ingrid::gpu::GpuContext;
use ingrid::pipeline::{self, Run};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(_ingrid, IngridError, PyException);

/// Any error of the library as an `IngridError`, its causes joined as the CLI prints them.
/// A remedy the library knows is said in Python's words (`run ingrid.fit() first`,
/// `replace it with overwrite=True`).
fn fail(e: impl std::error::Error + 'static) -> PyErr {
    let mut message = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        message.push_str(&format!(": {s}"));
        source = s.source();
    }
    let python = pipeline::Spelling {
        call: |m| format!("ingrid.{}()", m.name()),
        overwrite: "overwrite=True",
        list_adapters: None,
    };
    if let Some(r) = pipeline::remedy_of(&e) {
        message.push_str(&r.suffix(&python));
    }
    IngridError::new_err(message)
}

fn json(value: &impl serde::Serialize) -> PyResult<String> {
    serde_json::to_string(value).map_err(fail)
}

fn gpu() -> PyResult<GpuContext> {
    GpuContext::new_installing_driver().map_err(fail)
}

/// `check-data`: the dataset's summary and warnings.
#[pyfunction]
fn check_data(data: PathBuf) -> PyResult<String> {
    json(&pipeline::check_dataset(&data).map_err(fail)?)
}

/// `fit`: trains the fields of `data` into the run folder `run`; returns fit.json.
#[pyfunction]
#[pyo3(signature = (data, run, iters=None, voxel=None, rays=None, feature_dim=None, seed=0, overrides=Vec::new(), overwrite=false))]
#[allow(clippy::too_many_arguments)]
fn fit(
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
}

/// `tree`: clusters the run's surface points into the instance candidate tree; returns
/// tree.json's tree.
#[pyfunction]
#[pyo3(signature = (run, overrides=Vec::new(), overwrite=false))]
fn tree(run: PathBuf, overrides: Vec<String>, overwrite: bool) -> PyResult<String> {
    let settings =
        ingrid::settings::with_overrides(&pipeline::TreeStageSettings::default(), &overrides)
            .map_err(fail)?;
    let stage = pipeline::run_tree_stage(&run, &settings, overwrite).map_err(fail)?;
    json(&stage.tree)
}

/// `visibility`: the visibility field from the dataset's training rays; returns
/// visibility.json.
#[pyfunction]
#[pyo3(signature = (run, data, overwrite=false))]
fn visibility(run: PathBuf, data: PathBuf, overwrite: bool) -> PyResult<String> {
    let ctx = gpu()?;
    let data = Dataset::open(&data).map_err(fail)?;
    let (_, summary) =
        pipeline::run_visibility_stage(&ctx, &run, &data, &[], overwrite, &mut |_, _| {})
            .map_err(fail)?;
    json(&summary)
}

/// `plan`: scores every action and chooses one per connected component; returns actions.json.
#[pyfunction]
#[pyo3(signature = (run, data, overrides=Vec::new(), overwrite=false))]
fn plan(run: PathBuf, data: PathBuf, overrides: Vec<String>, overwrite: bool) -> PyResult<String> {
    let settings =
        ingrid::settings::with_overrides(&ingrid::action::ActionSettings::default(), &overrides)
            .map_err(fail)?;
    let ctx = gpu()?;
    let data = Dataset::open(&data).map_err(fail)?;
    let (plan, _) =
        pipeline::run_plan_stage(&ctx, true, &run, &data, &settings, overwrite).map_err(fail)?;
    json(&plan)
}

/// `execute`: grasps and plans the pick and place of each component's action; with a scene,
/// moves the simulated world and renders the after-dataset into `out`. Returns execution.json.
#[pyfunction]
#[pyo3(signature = (run, scene=None, out=None, seed=0, overwrite=false))]
fn execute(
    run: PathBuf,
    scene: Option<PathBuf>,
    out: Option<PathBuf>,
    seed: u64,
    overwrite: bool,
) -> PyResult<String> {
    let settings = ingrid::robot::pick_place::PickPlaceSettings::default();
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
}

/// The update method named `name` (`update`, `update+finetune`, ...).
fn method(name: &str) -> PyResult<ingrid::finetune::Method> {
    use ingrid::finetune::Method;
    Method::parse(name).ok_or_else(|| {
        let names: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
        IngridError::new_err(format!(
            "method {name}: expected one of {}",
            names.join(", ")
        ))
    })
}

fn update_settings(
    method: ingrid::finetune::Method,
    overrides: &[String],
) -> PyResult<pipeline::UpdateSettings> {
    pipeline::UpdateSettings::for_method(method, overrides).map_err(fail)
}

/// `update`: identifies the instances in `views` new views of the changed scene (the dataset
/// `data`) and updates the geometry; returns update.json and instances.json.
#[pyfunction]
#[pyo3(signature = (run, data, views=2, first_view=0, method="update+finetune+visibility", overrides=Vec::new()))]
fn update(
    run: PathBuf,
    data: PathBuf,
    views: usize,
    first_view: usize,
    method: &str,
    overrides: Vec<String>,
) -> PyResult<String> {
    let s = update_settings(self::method(method)?, &overrides)?;
    let ctx = gpu()?;
    let (r, file) =
        pipeline::run_update_stage(&ctx, &run, &data, views, first_view, &s).map_err(fail)?;
    let instances = r
        .identification
        .as_ref()
        .map(|id| ingrid::identify::InstancesFile::of(id, &data));
    json(&serde_json::json!({ "update": file, "instances": instances }))
}

/// `eval`: Tables I and II for the run and its after-dataset `data`; writes eval.json and
/// report.md and returns eval.json.
#[pyfunction]
#[pyo3(signature = (run, data, before=None, views=vec![2, 4, 8, 16], trials=3, methods=Vec::new(), overrides=Vec::new()))]
fn evaluate(
    run: PathBuf,
    data: PathBuf,
    before: Option<PathBuf>,
    views: Vec<usize>,
    trials: usize,
    methods: Vec<String>,
    overrides: Vec<String>,
) -> PyResult<String> {
    let methods = match methods.is_empty() {
        true => ingrid::finetune::Method::ALL.to_vec(),
        false => methods.iter().map(|m| method(m)).collect::<PyResult<_>>()?,
    };
    let settings = pipeline::EvalSettings {
        views,
        trials,
        methods,
        update: update_settings(
            ingrid::finetune::Method::UpdateFinetuneVisibility,
            &overrides,
        )?,
    };
    let ctx = gpu()?;
    let (report, _) =
        pipeline::run_eval_and_report(&ctx, &run, &data, before.as_deref(), &settings, &mut |_| {})
            .map_err(fail)?;
    json(&report)
}

/// Points as Python lists of [x, y, z].
type Triples = Vec<[f32; 3]>;

/// The run folder's artifacts, typed on the Rust side, as JSON text (`Run` in Python).
#[pyclass(name = "RunFiles")]
struct RunFiles(Run);

#[pymethods]
impl RunFiles {
    #[new]
    fn new(dir: PathBuf) -> Self {
        Self(Run::at(dir))
    }

    /// The run folder's path.
    fn dir(&self) -> PathBuf {
        self.0.dir().to_path_buf()
    }

    /// Refuses the artifacts `made` when what they were made from changed since.
    fn check(&self, made: Vec<String>) -> PyResult<()> {
        let made: Vec<&str> = made.iter().map(String::as_str).collect();
        self.0.check(&made).map_err(fail)
    }

    fn fit(&self) -> PyResult<String> {
        json(&self.0.fit().map_err(fail)?)
    }

    fn tree(&self) -> PyResult<String> {
        json(&self.tree_of_run()?)
    }

    fn visibility(&self) -> PyResult<String> {
        json(&self.0.visibility_summary().map_err(fail)?)
    }

    fn actions(&self) -> PyResult<String> {
        let tree = self.tree_of_run()?;
        json(&self.0.actions(&tree).map_err(fail)?)
    }

    fn execution(&self) -> PyResult<String> {
        json(&self.0.execution().map_err(fail)?)
    }

    fn instances(&self) -> PyResult<String> {
        let tree = self.tree_of_run()?;
        json(&self.0.instances(&tree).map_err(fail)?)
    }

    fn update(&self) -> PyResult<String> {
        json(&self.0.update_summary().map_err(fail)?)
    }

    fn eval(&self) -> PyResult<String> {
        json(&self.0.eval().map_err(fail)?)
    }

    fn provenance(&self) -> PyResult<String> {
        json(&self.0.provenance().map_err(fail)?)
    }

    /// The surface points: positions and normals (metres, world frame) as lists of triples.
    fn points(&self) -> PyResult<(Triples, Triples)> {
        let p = self.0.points().map_err(fail)?;
        let positions = p.positions.iter().map(|x| x.to_array()).collect();
        Ok((positions, p.normals.iter().map(|x| x.to_array()).collect()))
    }
}

impl RunFiles {
    fn tree_of_run(&self) -> PyResult<ingrid::tree::Tree> {
        let points = self.0.points().map_err(fail)?;
        self.0.tree(points.positions.len()).map_err(fail)
    }
}

/// `render` (the simulator): a scene file rendered into a dataset folder.
#[pyfunction]
#[pyo3(signature = (scene, out, size=256, views=50, eval_views=33, mask_noise=0.5, normal_noise_deg=0.0, seed=0, overwrite=false))]
#[allow(clippy::too_many_arguments)]
fn render(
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
}

#[pymodule]
fn _ingrid(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("IngridError", m.py().get_type::<IngridError>())?;
    m.add_function(wrap_pyfunction!(check_data, m)?)?;
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add_function(wrap_pyfunction!(fit, m)?)?;
    m.add_function(wrap_pyfunction!(tree, m)?)?;
    m.add_function(wrap_pyfunction!(visibility, m)?)?;
    m.add_function(wrap_pyfunction!(plan, m)?)?;
    m.add_function(wrap_pyfunction!(execute, m)?)?;
    m.add_function(wrap_pyfunction!(update, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_class::<RunFiles>()?;
    Ok(())
}
