//! `RUN/provenance.json`: for each artifact a stage wrote, the content hashes (FNV-1a, 64 bits)
//! of the run's files it was made from. A stage reading an artifact checks them first, and
//! the records of those inputs in turn, so an artifact whose inputs were replaced since (by
//! hand, or by a file copied from another run), directly or further up the chain, is refused,
//! naming both files, instead of silently reused: points made from another field, a plan from
//! another tree, instances from a plan whose field was replaced. Artifacts without a record
//! (runs from before the record, files a user wrote) are taken as they are. The rewrites the
//! stages do themselves are guarded before this (`provenance.rs`: a stage refuses to rewrite
//! an artifact others were made from).

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use super::{Remedy, StageError};
use crate::artifact;

/// Artifact name -> (input name -> hash).
type Records = super::Provenance;

fn hash_of(run: &Path, name: &str) -> Option<String> {
    std::fs::read(run.join(name))
        .ok()
        .map(|bytes| crate::data::read::fingerprint(&bytes))
}

fn read_records(run: &Path) -> Result<Records, StageError> {
    let path = run.join(artifact::PROVENANCE);
    if !path.exists() {
        return Ok(Records::new());
    }
    crate::input::read_json(&path).map_err(|e| StageError::Run {
        path,
        message: e.to_string(),
    })
}

/// Records that `made` (just written) was made from the run's `inputs` as they are now.
pub fn record_inputs(run: &Path, made: &str, inputs: &[&str]) -> Result<(), StageError> {
    record_inputs_of_all(run, &[made], inputs)
}

/// `record_inputs` for several artifacts made from the same inputs, hashing each input once.
pub fn record_inputs_of_all(run: &Path, made: &[&str], inputs: &[&str]) -> Result<(), StageError> {
    let mut records = read_records(run)?;
    let hashes: BTreeMap<String, String> = inputs
        .iter()
        .filter_map(|&name| Some((name.to_string(), hash_of(run, name)?)))
        .collect();
    for name in made {
        records.insert(name.to_string(), hashes.clone());
    }
    super::write_json(&run.join(artifact::PROVENANCE), &records)
}

/// Refuses `made` when one of the inputs it was recorded with, or one of theirs, has changed
/// or gone since.
pub fn check_inputs(run: &Path, made: &str) -> Result<(), StageError> {
    check_all_inputs(run, &[made])
}

/// `check_inputs` for several artifacts at once, hashing each file of the run once (a field
/// is tens of megabytes: about 0.2 s a hash).
pub fn check_all_inputs(run: &Path, made: &[&str]) -> Result<(), StageError> {
    let mut checker = InputChecker::open(run)?;
    made.iter().try_for_each(|name| checker.check(name))
}

/// Checks artifacts of one run one by one (`check_inputs`), hashing each file once: for a
/// reader that takes what passes and reports what does not (the inspector).
pub struct InputChecker<'a> {
    run: &'a Path,
    records: Records,
    hashes: HashMap<String, Option<String>>,
}

impl<'a> InputChecker<'a> {
    pub fn open(run: &'a Path) -> Result<Self, StageError> {
        Ok(Self {
            run,
            records: read_records(run)?,
            hashes: HashMap::new(),
        })
    }

    /// `check_inputs(run, made)`, with the hashes of the checks before.
    pub fn check(&mut self, made: &str) -> Result<(), StageError> {
        let mut pending = vec![made.to_string()];
        let mut checked: Vec<String> = Vec::new();
        while let Some(name) = pending.pop() {
            if checked.contains(&name) {
                continue;
            }
            let Some(inputs) = self.records.get(&name) else {
                checked.push(name);
                continue;
            };
            for (input, recorded) in inputs {
                let run = self.run;
                let now = self
                    .hashes
                    .entry(input.clone())
                    .or_insert_with(|| hash_of(run, input));
                if now.as_ref() != Some(recorded) {
                    let message = format!(
                        "made from another {input} than the run holds now ({} records hash \
                         {recorded}; or restore that {input})",
                        artifact::PROVENANCE
                    );
                    let again = Remedy::Overwrite("make it again from this one".into());
                    return Err(super::refused(&run.join(&name), message, again));
                }
                pending.push(input.clone());
            }
            checked.push(name);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_artifact_whose_input_was_replaced_is_refused_naming_both() {
        let tmp = tempfile::tempdir().unwrap();
        let run = tmp.path();
        std::fs::write(run.join(artifact::FIELD), "field one").unwrap();
        std::fs::write(run.join(artifact::POINTS), "points").unwrap();
        assert!(
            check_inputs(run, artifact::POINTS).is_ok(),
            "no record: taken"
        );
        record_inputs(run, artifact::POINTS, &[artifact::FIELD]).unwrap();
        assert!(check_inputs(run, artifact::POINTS).is_ok());
        std::fs::write(run.join(artifact::FIELD), "field two").unwrap();
        let err = check_inputs(run, artifact::POINTS).unwrap_err().to_string();
        assert!(
            err.contains(artifact::POINTS) && err.contains(artifact::FIELD),
            "{err}"
        );
        std::fs::remove_file(run.join(artifact::FIELD)).unwrap();
        assert!(
            check_inputs(run, artifact::POINTS).is_err(),
            "a gone input too"
        );
        // a new record replaces the old
        std::fs::write(run.join(artifact::FIELD), "field three").unwrap();
        record_inputs(run, artifact::POINTS, &[artifact::FIELD]).unwrap();
        assert!(check_inputs(run, artifact::POINTS).is_ok());
    }

    #[test]
    fn an_input_replaced_further_up_the_chain_is_refused_too() {
        let tmp = tempfile::tempdir().unwrap();
        let run = tmp.path();
        for (name, text) in [
            (artifact::FIELD, "field"),
            (artifact::POINTS, "points"),
            (artifact::TREE, "tree"),
        ] {
            std::fs::write(run.join(name), text).unwrap();
        }
        record_inputs(run, artifact::POINTS, &[artifact::FIELD]).unwrap();
        record_inputs(run, artifact::TREE, &[artifact::POINTS]).unwrap();
        assert!(check_inputs(run, artifact::TREE).is_ok());
        // the tree's own input is unchanged; the field its points came from is not
        std::fs::write(run.join(artifact::FIELD), "another field").unwrap();
        let err = check_inputs(run, artifact::TREE).unwrap_err().to_string();
        assert!(
            err.contains(artifact::POINTS) && err.contains(artifact::FIELD),
            "{err}"
        );
        assert!(check_all_inputs(run, &[artifact::TREE, artifact::POINTS]).is_err());
        // an artifact without a record ends the chain
        assert!(check_inputs(run, artifact::FIELD).is_ok());
    }
}
