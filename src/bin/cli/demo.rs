//! `ingrid-gpu demo`: the whole loop on a built-in scene, as the CLI steps a user would run
//! (render, fit, tree, visibility, plan, execute, update, eval), each resumable from its
//! files; `--steps K` acts K times, each time from the previous update.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, Parser};
use ingrid::artifact;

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
    /// Training steps of the first fit (the full default is `fit`'s 6000).
    #[arg(long, default_value_t = 1000)]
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

/// Runs one CLI command given as its words.
fn step(k: usize, total: usize, what: &str, words: &[&str]) -> Result<()> {
    super::progress::note(&format!(
        "\n== demo {k}/{total}: {what}: ingrid-gpu {}",
        words.join(" ")
    ));
    let cli =
        super::Cli::try_parse_from(std::iter::once("ingrid-gpu").chain(words.iter().copied()))
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    super::run(cli).with_context(|| format!("demo step `{what}`"))
}

/// The roots of the components that the run's last interaction did not resolve (eval.json's
/// `components`).
fn unresolved_components(run: &Path) -> Result<Vec<Vec<usize>>> {
    let eval = ingrid::pipeline::read_eval(&run.join(artifact::EVAL))?;
    Ok(eval
        .components
        .into_iter()
        .filter(|c| !c.resolved)
        .map(|c| c.roots)
        .collect())
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

pub fn demo(a: DemoArgs) -> Result<()> {
    // checked before anything is written: the steps would refuse them one by one, after the
    // render and the fit
    if a.steps == 0 || a.fit_iters == 0 || a.trials == 0 {
        bail!("--steps, --fit-iters and --trials must be at least 1");
    }
    let views_ok = a
        .views
        .split(',')
        .all(|v| v.trim().parse::<usize>().is_ok_and(|v| v >= 1));
    if !views_ok {
        bail!(
            "--views {}: expected numbers of at least 1, as 2,16",
            a.views
        );
    }
    let scene = scene_path(&a.scene)?;
    std::fs::create_dir_all(&a.out).with_context(|| s(&a.out))?;
    let data = a.out.join("data");
    let total = 2 + 6 * a.steps;
    let mut k = 1;
    if data.join("transforms.json").exists() {
        super::progress::note(&format!(
            "== demo {k}/{total}: {} exists, not rendered again",
            s(&data)
        ));
    } else {
        step(
            k,
            total,
            "render the scene",
            &["render", "--scene", &s(&scene), "--out", &s(&data)],
        )?;
    }
    k += 1;
    let mut run = a.out.join("run");
    if run.join(artifact::FIELD).exists() {
        super::progress::note(&format!(
            "== demo {k}/{total}: {} exists, not fitted again",
            s(&run)
        ));
    } else {
        let iters = a.fit_iters.to_string();
        step(
            k,
            total,
            "fit the fields",
            &[
                "fit",
                "--data",
                &s(&data),
                "--out",
                &s(&run),
                "--iters",
                &iters,
            ],
        )?;
    }
    k += 1;
    let (mut before, mut scene_file) = (data.clone(), scene.clone());
    for interaction in 1..=a.steps {
        let after = if interaction == 1 {
            a.out.join("after")
        } else {
            a.out.join(format!("after_{interaction}"))
        };
        let r = s(&run);
        // the stages after the fit run with --overwrite: a demo resumed in its --out re-does
        // the loop from the fit, and the run's plan and execution are the demo's own
        if interaction == 1 {
            step(
                k,
                total,
                "visibility",
                &[
                    "visibility",
                    "--run",
                    &r,
                    "--data",
                    &s(&before),
                    "--overwrite",
                ],
            )?;
        } else {
            // the robot captured only the update's new views: the visibility is the update's
            // (the old views' moved with the instances, plus the new views'), not one from all
            // of the after-dataset's cameras
            super::progress::note(&format!(
                "\n== demo {k}/{total}: visibility: the previous update's (old views moved with their instances + the new views)"
            ));
        }
        // after the visibility: Table II's boxes use only the surface the views saw
        step(
            k + 1,
            total,
            "cluster the instance tree",
            &["tree", "--run", &r, "--data", &s(&before), "--overwrite"],
        )?;
        step(
            k + 2,
            total,
            "choose the action",
            &["plan", "--run", &r, "--data", &s(&before), "--overwrite"],
        )?;
        if after.exists() {
            std::fs::remove_dir_all(&after).with_context(|| s(&after))?;
        }
        step(
            k + 3,
            total,
            "pick and place in the simulated world",
            &[
                "execute",
                "--run",
                &r,
                "--scene",
                &s(&scene_file),
                "--out",
                &s(&after),
                "--overwrite",
            ],
        )?;
        step(
            k + 4,
            total,
            "identify and update",
            &["update", "--run", &r, "--data", &s(&after)],
        )?;
        let trials = a.trials.to_string();
        step(
            k + 5,
            total,
            "evaluate",
            &[
                "eval",
                "--run",
                &r,
                "--data",
                &s(&after),
                "--before",
                &s(&before),
                "--views",
                &a.views,
                "--trials",
                &trials,
            ],
        )?;
        k += 6;
        let unresolved = unresolved_components(&run)?;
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
    println!("\ndemo done: report {}", s(&run.join(artifact::REPORT)));
    Ok(())
}
