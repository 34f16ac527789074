//! The inspector opens a small run under a virtual display (Xvfb) on whatever Vulkan adapter is
//! present (lavapipe in CI), draws its panels and takes a screenshot that must not be blank.
//! Built with `--features inspector`; `.ci/run` runs it.
#![cfg(feature = "inspector")]

mod common;

use std::process::Command;

use ingrid::world::Scene;
use ingrid::world::synth::{SynthSettings, render_dataset};

/// Runs the inspector on `data` + `run` showing `tab`, returns the screenshot's pixels.
fn screenshot(
    data: &std::path::Path,
    run: &std::path::Path,
    tab: &str,
    out: &std::path::Path,
) -> image::RgbaImage {
    let exe = env!("CARGO_BIN_EXE_ingrid-inspector");
    let args = [
        data.to_str().unwrap(),
        run.to_str().unwrap(),
        "--tab",
        tab,
        "--screenshot",
        out.to_str().unwrap(),
    ];
    // a display of its own when there is none
    let status = if std::env::var_os("DISPLAY").is_some() || std::env::var_os("WAYLAND_DISPLAY").is_some() {
        Command::new(exe).args(args).status()
    } else {
        Command::new("xvfb-run")
            .args(["-a", "-s", "-screen 0 1600x1000x24", exe])
            .args(args)
            .status()
    }
    .unwrap_or_else(|e| panic!("cannot start the inspector ({e}); without a display install Xvfb: apt-get install -y xvfb"));
    assert!(status.success(), "the inspector exited with {status}");
    image::open(out)
        .unwrap_or_else(|e| panic!("no screenshot at {}: {e}", out.display()))
        .to_rgba8()
}

#[test]
fn the_inspector_shows_a_small_run() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = Scene::load(&common::scene_path("single_mug")).unwrap();
    let mut synth = SynthSettings::for_scene(&scene);
    synth.rig.size = 64;
    synth.rig.train_views = 8;
    synth.rig.eval_views = 3;
    let data = tmp.path().join("data");
    render_dataset(&scene, &synth, &data, false, &|_, _| {}).unwrap();
    let run = tmp.path().join("run");
    let (d, r) = (data.to_str().unwrap(), run.to_str().unwrap());
    common::ingrid_ok(&[
        "fit", "--data", d, "--out", r, "--iters", "300", "--voxel", "0.01", "--rays", "4096",
    ]);
    common::ingrid_ok(&["points", "--run", r]);
    for tab in ["frames", "field", "points"] {
        let shot = screenshot(&data, &run, tab, &tmp.path().join(format!("{tab}.png")));
        assert!(
            shot.width() > 400 && shot.height() > 300,
            "{tab}: {}x{}",
            shot.width(),
            shot.height()
        );
        // not blank: many colours, and some far from the dark background
        let mut colours = std::collections::HashSet::new();
        let mut bright = 0;
        for p in shot.pixels() {
            colours.insert([p[0] >> 3, p[1] >> 3, p[2] >> 3]);
            bright += (p[0] as u32 + p[1] as u32 + p[2] as u32 > 300) as usize;
        }
        assert!(colours.len() > 30, "{tab}: only {} colours", colours.len());
        assert!(bright > 1000, "{tab}: only {bright} bright pixels");
    }
}
