//! `--json`: a command's result as one JSON document on stdout, in place of its text (progress
//! and notes stay on stderr), so that a script or a robot reads the same figures the text
//! shows. The document is the command's artifact where it writes one (visibility.json's
//! summary, actions.json, execution.json, update.json with instances.json, eval.json, fit.json).

use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Result;
use serde::Serialize;

static JSON: AtomicBool = AtomicBool::new(false);

/// `--json` anywhere on the command line.
pub fn set_json(json: bool) {
    JSON.store(json, Ordering::Relaxed);
}

pub fn json() -> bool {
    JSON.load(Ordering::Relaxed)
}

/// Prints `value` as pretty JSON with `--json`, else runs `text`.
pub fn result<T: Serialize + ?Sized>(value: &T, text: impl FnOnce()) -> Result<()> {
    if json() {
        println!("{}", serde_json::to_string_pretty(value)?);
    } else {
        text();
    }
    Ok(())
}
