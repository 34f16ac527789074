//! `ingrid-gpu demo`: the whole loop on a built-in scene: render, fit, then `--steps`
//! interactions (`pipeline::interact`: visibility, tree, plan, execute, update, eval), each
//! from the previous update. Each step prints what its CLI command prints and names that
//! command, so a user can re-run any one from the files.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use ingrid::artifact;
use ingrid::field::train::fit::FitSettings;
use ingrid::gpu::GpuContext;
use ingrid::pipeline::{Event, InteractionPaths, InteractionSettings, Stage, interact};
use ingrid::world::Scene;
use ingrid::world::synth::SynthSettings;

use super::progress::{Progress, note};
use super::stages;

/// The scene the demo uses by default: two touching blocks (one node until one is moved) and
/// a mug.
pub const DEFAULT_SCENE: &str = "touching_blocks";

#[derive(Args)]
pub struct DemoArgs {
    /// A built-in scene (assets/scenes/NAME.json) or a scene file.
    #[arg(long, default_value = DEFAULT_SCENE)]
    pub scene: String,
    /// Everything goes here: data/, run/ (with eval.json and report.md), after/.
    #[arg(long, default_value = "demo_out")]
    pub out: PathBuf,
    /// At most this many interactions (plan, execute, update, eval), each from the previous
    /// update; each acts once per connected component (as the paper does), and the demo stops
    /// early once every component is resolved by interaction.
    #[arg(long, default_value_t = 2)]
    pub steps: usize,
    /// Training steps of the first fit (default: `fit`'s own, 2000 with a quarter coarse).
    #[arg(long, default_value_t = FitSettings::default().iters)]
    pub fit_iters: u32,
    /// Trials per number of views in the evaluation.
    #[arg(long, default_value_t = 1)]
    pub trials: usize,
    /// Numbers of new views evaluated (`eval` alone defaults to 2,4,8,16).
    #[arg(long, default_value = "2,16")]
    pub views: String,
}

fn scene_path(name: &str) -> Result<PathBuf> {
    let as_file = PathBuf::from(name);
    if as_file.is_file() {
        return Ok(as_file);
    }
    for root in [
        PathBuf::from("."),
        PathBuf::from(env!("CARGO_MANIFEST_DIR")),
    ] {
        let p = root.join("assets/scenes").join(format!("{name}.json"));
        if p.is_file() {
            return Ok(p);
        }
    }
    bail!("--scene {name}: neither a scene file nor a built-in scene (assets/scenes/{name}.json)")
}

/// The header of one step, with the command that runs it alone.
fn header(k: usize, total: usize, what: &str, command: &[&str]) {
    super::progress::note(&format!(
        "\n== demo {k}/{total}: {what}: ingrid-gpu {}",
        command.join(" ")
    ));
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// The command of `stage` alone, as the demo runs it (with `--overwrite`: a demo resumed in
/// its --out re-does the loop from the fit, and the run's plan and execution are its own).
fn command_of(stage: Stage, p: &InteractionPaths, views: &str, trials: usize) -> Vec<String> {
    let (run, before, after) = (s(p.run), s(p.before), s(p.after));
    let words: Vec<String> = match stage {
        Stage::Visibility | Stage::Tree | Stage::Plan => {
            vec![
                "--run".into(),
                run,
                "--data".into(),
                before,
                "--overwrite".into(),
            ]
        }
        Stage::Execute => {
            let scene = s(p.scene);
            let w = [
                "--run",
                &run,
                "--scene",
                &scene,
                "--out",
                &after,
                "--overwrite",
            ];
            w.map(String::from).to_vec()
        }
        Stage::Update => ["--run", &run, "--data", &after].map(String::from).to_vec(),
        Stage::Eval => {
            let trials = trials.to_string();
            let w = ["--run", &run, "--data", &after, "--before", &before];
            let mut w = w.map(String::from).to_vec();
            w.extend(["--views", views, "--trials", &trials].map(String::from));
            w
        }
    };
    std::iter::once(stage.command().to_string())
        .chain(words)
        .collect()
}

/// Prints each stage of an interaction as its command does.
struct Printer<'a> {
    paths: InteractionPaths<'a>,
    args: &'a DemoArgs,
    settings: &'a InteractionSettings,
    /// The demo's step number of the interaction's first stage, and of all steps.
    first: usize,
    total: usize,
    visibility: Option<Progress>,
    eval: Option<(Progress, u64)>,
}

impl Printer<'_> {
    fn event(&mut self, event: Event<'_>) {
        let run = self.paths.run;
        // with --json only the headers and the progress (stderr); the result comes at the end
        let progress = matches!(
            event,
            Event::Started(_) | Event::VisibilityProgress { .. } | Event::EvalProgress(_)
        );
        if super::output::json() && !progress {
            return;
        }
        match event {
            Event::Started(stage) => {
                let words = command_of(stage, &self.paths, &self.args.views, self.args.trials);
                let words: Vec<&str> = words.iter().map(String::as_str).collect();
                header(
                    self.first + stage as usize,
                    self.total,
                    stage.what(),
                    &words,
                );
                if stage == Stage::Update {
                    super::interaction::print_update_start(
                        self.settings.update.method,
                        self.settings.update_views,
                        self.paths.after,
                    );
                }
                if stage == Stage::Eval {
                    let bar = super::interaction::eval_bar(&self.settings.eval);
                    self.eval = Some((bar, 0));
                }
            }
            Event::VisibilityProgress { done, total } => {
                let bar = self
                    .visibility
                    .get_or_insert_with(|| stages::visibility_bar(total));
                stages::show_visibility(bar, done, total);
            }
            Event::Visibility(v) => {
                self.visibility = None;
                stages::print_visibility(run, v);
            }
            Event::Tree(tree, eval) => {
                stages::print_tree(run, tree);
                stages::print_tree_eval(run, eval);
            }
            Event::Plan(plan, inputs) => stages::print_plan_stage(run, plan, inputs),
            // an execution that moved nothing ends `interact` with an error instead
            Event::Executed(e) => stages::print_execution(run, e).unwrap_or(()),
            Event::Updated(r) => super::interaction::print_update(run, r),
            Event::EvalProgress(line) => {
                if let Some((bar, done)) = &mut self.eval {
                    *done += 1;
                    bar.done_with(*done, line);
                }
            }
            Event::Evaluated(report, md) => {
                self.eval = None;
                super::interaction::print_headline(report);
                println!("report: {}", md.display());
            }
        }
    }
}

pub fn demo(a: DemoArgs) -> Result<()> {
    // checked before anything is written: the stages would refuse them one by one, after the
    // render and the fit
    if a.steps == 0 || a.fit_iters == 0 || a.trials == 0 {
        bail!("--steps, --fit-iters and --trials must be at least 1");
    }
    let views: Option<Vec<usize>> = a
        .views
        .split(',')
        .map(|v| v.trim().parse::<usize>().ok().filter(|&v| v >= 1))
        .collect();
    let Some(views) = views else {
        bail!(
            "--views {}: expected numbers of at least 1, as 2,16",
            a.views
        );
    };
    let scene = scene_path(&a.scene)?;
    std::fs::create_dir_all(&a.out).with_context(|| s(&a.out))?;
    let data = a.out.join("data");
    let total = 2 + 6 * a.steps;
    if data.join("transforms.json").exists() {
        note(&format!(
            "== demo 1/{total}: {} exists, not rendered again",
            s(&data)
        ));
    } else {
        let words = ["render", "--scene", &s(&scene), "--out", &s(&data)];
        header(1, total, "render the scene", &words);
        let world = Scene::load(&scene)?;
        let settings = SynthSettings::for_scene(&world);
        super::render::render_scene(&world, &settings, &data, false)
            .context("demo step `render the scene`")?;
    }
    let mut run = a.out.join("run");
    if run.join(artifact::FIELD).exists() {
        note(&format!(
            "== demo 2/{total}: {} exists, not fitted again",
            s(&run)
        ));
    } else {
        let iters = a.fit_iters.to_string();
        let words = [
            "fit",
            "--data",
            &s(&data),
            "--out",
            &s(&run),
            "--iters",
            &iters,
        ];
        header(2, total, "fit the fields", &words);
        let settings = FitSettings {
            iters: a.fit_iters,
            ..FitSettings::default()
        };
        super::field::fit_command(&data, &run, settings, false)
            .context("demo step `fit the fields`")?;
    }
    let ctx = GpuContext::new_installing_driver()?;
    let mut settings = InteractionSettings::default();
    settings.eval.views = views;
    settings.eval.trials = a.trials;
    let (mut before, mut scene_file) = (data.clone(), scene.clone());
    let mut last = None;
    for interaction in 1..=a.steps {
        let after = if interaction == 1 {
            a.out.join("after")
        } else {
            a.out.join(format!("after_{interaction}"))
        };
        // the robot captured only the previous update's new views: from the second
        // interaction on, the visibility is that update's (the old views' moved with the
        // instances, plus the new views'), not one from all of the after-dataset's cameras
        settings.visibility = interaction == 1;
        let first = 3 + 6 * (interaction - 1);
        if !settings.visibility {
            note(&format!(
                "\n== demo {first}/{total}: visibility: the previous update's (old views moved with their instances + the new views)"
            ));
        }
        // the demo's own after-dataset, from an earlier run of it in this --out
        if after.exists() {
            std::fs::remove_dir_all(&after).with_context(|| s(&after))?;
        }
        let paths = InteractionPaths {
            run: &run,
            before: &before,
            scene: &scene_file,
            after: &after,
        };
        let mut printer = Printer {
            paths,
            args: &a,
            settings: &settings,
            first,
            total,
            visibility: None,
            eval: None,
        };
        let done = interact(&ctx, paths, &settings, &mut |e| printer.event(e))
            .with_context(|| format!("demo, interaction {interaction}"))?;
        let unresolved = done.unresolved();
        last = Some((interaction, done.eval, unresolved.clone()));
        if unresolved.is_empty() {
            eprintln!(
                "\n== demo: every connected component was resolved by interaction after {interaction} interaction(s)"
            );
            break;
        }
        eprintln!(
            "\n== demo: {} component(s) not resolved by interaction yet (roots {unresolved:?}): {}",
            unresolved.len(),
            if interaction < a.steps {
                "acting again"
            } else {
                "--steps reached; they keep a passive guess (the mid level)"
            }
        );
        if interaction < a.steps {
            // the next interaction starts from the updated field, seen in the after-dataset
            let next = a.out.join(format!("run_{}", interaction + 1));
            ingrid::pipeline::next_run(&run, &ingrid::data::Dataset::open(&after)?, &next)?;
            scene_file = run.join(artifact::AFTER_SCENE);
            before = after;
            run = next;
        }
    }
    let report = run.join(artifact::REPORT);
    let (interactions, eval, unresolved) = last.context("the demo ran no interaction")?;
    let result = serde_json::json!({
        "report": report,
        "interactions": interactions,
        "unresolved_components": unresolved,
        "eval": eval,
    });
    super::output::result(&result, || println!("\ndemo done: report {}", s(&report)))
}
