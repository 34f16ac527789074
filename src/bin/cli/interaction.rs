//! The commands after the interaction: `update` (identification, cut and paste, finetuning)
//! and `eval` (Tables I and II, the report).

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use clap::Args;
use ingrid::finetune::Method;
use ingrid::gpu::GpuContext;
use ingrid::pipeline::{
    EvalReport, EvalSettings, UpdateResult, UpdateSettings, run_eval_and_report, run_update_stage,
};

#[derive(Args)]
pub struct UpdateArgs {
    /// Run folder with a fitted field, its tree, visibility and (optionally) execution.json.
    #[arg(long)]
    pub run: PathBuf,
    /// The dataset of the changed scene (e.g. `execute --out`).
    #[arg(long)]
    pub data: PathBuf,
    /// New training views used, chosen by farthest-point sampling on the training circle.
    #[arg(long, default_value_t = 2)]
    pub views: usize,
    /// The training frame (0-based among training frames) the sampling starts from.
    #[arg(long, default_value_t = 0)]
    pub first_view: usize,
    /// update | update+finetune | update+finetune+visibility | scratch.
    #[arg(long, default_value = "update+finetune+visibility")]
    pub method: String,
    /// Any setting as KEY=VALUE (`identify.threshold_px=2`, `finetune.iters=100`); keys as in
    /// RUN/update/update.json's `settings`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
}

pub fn method(name: &str) -> Result<Method> {
    match Method::parse(name) {
        Some(m) => Ok(m),
        None => bail!(
            "--method {name}: expected one of {}",
            Method::ALL.map(|m| m.name()).join(", ")
        ),
    }
}

pub fn update(a: UpdateArgs) -> Result<()> {
    ingrid::pipeline::check_update_views(a.views)?;
    let s = UpdateSettings::for_method(method(&a.method)?, &a.overrides)?;
    let ctx = GpuContext::new_installing_driver()?;
    print_update_start(s.method, a.views, &a.data);
    let (r, file) = run_update_stage(&ctx, &a.run, &a.data, a.views, a.first_view, &s)?;
    // what the stage wrote: RUN/update/update.json and the identified instances
    let instances = r
        .identification
        .as_ref()
        .map(|id| ingrid::identify::InstancesFile::of(id, &a.data));
    let result = serde_json::json!({ "update": file, "instances": instances });
    super::output::result(&result, || print_update(&a.run, &r))
}

/// What the update is about to do.
pub fn print_update_start(method: Method, views: usize, data: &Path) {
    eprintln!(
        "update: {} from {views} new view(s) of {}",
        method.name(),
        data.display()
    );
}

/// The identification's splits and instances, and the update's times.
pub fn print_update(run: &Path, r: &UpdateResult) {
    if let Some(id) = &r.identification {
        for step in &id.history {
            eprintln!(
                "identify: instances {:?}, errors {:?} px{}",
                step.instances,
                step.errors_px
                    .iter()
                    .map(|e| (e * 100.0).round() / 100.0)
                    .collect::<Vec<_>>(),
                step.split
                    .map_or(String::new(), |n| format!(" -> split node {n}"))
            );
        }
        match &id.mask_splits {
            Some(splits) => {
                for m in splits {
                    eprintln!(
                        "identify: the training views' mid masks show node {} as {} objects: nodes {:?}",
                        m.node,
                        m.parts.len(),
                        m.parts
                    );
                }
            }
            None if id.settings.mask_split_min_points > 0 => eprintln!(
                "identify: instances not checked against the training masks (visibility.json names no dataset)"
            ),
            None => {}
        }
        for j in id.mask_joins.iter().flatten() {
            eprintln!(
                "identify: the training views' mid masks show nodes {:?} as one object: node {} ({})",
                j.nodes,
                j.joined,
                if j.moved { "moved" } else { "in place" }
            );
        }
        for i in &id.instances {
            let (_, rot, t) = i.new_from_old.to_scale_rotation_translation();
            println!(
                "instance node {}: moved {:.3} m, {:.1} deg, error {:.2} px",
                i.node,
                t.length(),
                rot.to_axis_angle().1.to_degrees(),
                i.error_px
            );
        }
    }
    let t = &r.times;
    println!(
        "{} in {:.2} s (views {:.2}, identify {:.2}, paste {:.2}, new visibility {:.2}, finetune {:.2}); finetuned nodes {:?}, {} trainable voxels -> {}",
        r.method.name(),
        t.total_s,
        t.load_views_s,
        t.identify_s,
        t.paste_s,
        t.new_visibility_s,
        t.finetune_s,
        r.finetuned,
        r.trainable_voxels,
        run.join("update").display()
    );
}

#[derive(Args)]
pub struct EvalArgs {
    /// Run folder with a fitted field, its tree, visibility and execution.json.
    #[arg(long)]
    pub run: PathBuf,
    /// The dataset of the changed scene; its eval views (with depth and instance images) are
    /// scored.
    #[arg(long)]
    pub data: PathBuf,
    /// The dataset before the interaction, for Table II [default: the one visibility.json names].
    #[arg(long)]
    pub before: Option<PathBuf>,
    /// Numbers of new training views (Table I's columns).
    #[arg(long, value_delimiter = ',', default_value = "2,4,8,16")]
    pub views: Vec<usize>,
    /// Trials per number of views, each from a different first view.
    #[arg(long, default_value_t = 3)]
    pub trials: usize,
    /// Methods compared [default: all four].
    #[arg(long, value_delimiter = ',')]
    pub methods: Vec<String>,
    /// Update settings as KEY=VALUE, as `update --set`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
}

pub fn eval_settings(a: &EvalArgs) -> Result<EvalSettings> {
    let methods = if a.methods.is_empty() {
        Method::ALL.to_vec()
    } else {
        a.methods.iter().map(|m| method(m)).collect::<Result<_>>()?
    };
    Ok(EvalSettings {
        views: a.views.clone(),
        trials: a.trials,
        methods,
        update: UpdateSettings::for_method(Method::UpdateFinetuneVisibility, &a.overrides)?,
    })
}

pub fn eval(a: EvalArgs) -> Result<()> {
    let s = eval_settings(&a)?;
    let ctx = GpuContext::new_installing_driver()?;
    let bar = eval_bar(&s);
    let mut done = 0;
    let (report, md) = run_eval_and_report(
        &ctx,
        &a.run,
        &a.data,
        a.before.as_deref(),
        &s,
        &mut |line| {
            done += 1;
            bar.done_with(done, line);
        },
    )?;
    drop(bar);
    super::output::result(&report, || {
        print_headline(&report);
        println!("report: {}", md.display());
    })
}

/// A progress bar over the evaluation's updates (one per number of views, trial and method).
pub fn eval_bar(s: &EvalSettings) -> super::progress::Progress {
    let total = (s.views.len() * s.trials * s.methods.len()) as u64;
    super::progress::Progress::new("eval", total, "updates", 1)
}

/// Table I's means and Table II, one line each.
pub fn print_headline(r: &EvalReport) {
    for m in &r.table1_means {
        println!(
            "table1 {:<28} {:>2} views: VSD {:.4}  depth {:.4} m  IoU {:.3}  {:.1} s",
            m.method, m.views, m.vsd_bop, m.depth_l1_m, m.mask_iou, m.seconds
        );
    }
    for m in &r.table2 {
        println!(
            "table2 {:<8} precision {}  recall {}  mask recall {}  ({} instances)",
            m.method,
            ingrid::eval::figure(m.precision),
            ingrid::eval::figure(m.recall),
            ingrid::eval::figure(m.mask_recall),
            m.instances
        );
    }
    if r.table2_trials.len() > 1 {
        for m in &r.table2_spread {
            println!(
                "table2 {:<8} over {} trials: precision {}  recall {}  mask recall {}",
                m.method,
                r.table2_trials.len(),
                m.precision.text(3),
                m.recall.text(3),
                m.mask_recall.text(3)
            );
        }
    }
    for c in &r.components {
        println!(
            "component {:?}: {} (nodes {:?})",
            c.roots,
            if c.resolved {
                "resolved by interaction"
            } else {
                "a passive guess (mid level)"
            },
            c.nodes
        );
    }
}
