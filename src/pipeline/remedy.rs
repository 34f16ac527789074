//! Finding the remedy an error carries (`crate::base::remedy`) among its causes.

use std::error::Error;

pub use crate::base::remedy::{Maker, Remedy, Spelling};

/// The remedy of `error` or of the first of its causes that has one.
pub fn remedy_of(error: &(dyn Error + 'static)) -> Option<Remedy> {
    let mut next = Some(error);
    while let Some(e) = next {
        let found = if let Some(s) = e.downcast_ref::<super::StageError>() {
            s.remedy()
        } else if let Some(i) = e.downcast_ref::<super::InteractionError>() {
            match i {
                super::InteractionError::Stage { source, .. } => source.remedy(),
                _ => None,
            }
        } else if let Some(d) = e.downcast_ref::<crate::data::DataError>() {
            d.remedy.clone()
        } else if let Some(crate::gpu::GpuError::NoAdapter { .. }) = e.downcast_ref() {
            Some(Remedy::ListAdapters)
        } else {
            e.downcast_ref::<crate::action::ActionPlanFileError>()
                .and_then(|a| a.remedy.clone())
        };
        if found.is_some() {
            return found;
        }
        next = e.source();
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::{InteractionError, Stage, StageError, load_run_field, refused};

    #[test]
    fn a_remedy_is_found_through_causes_and_is_not_in_the_message() {
        let dir = tempfile::tempdir().unwrap();
        let Err(missing) = load_run_field(dir.path()) else {
            panic!("an empty folder has no field")
        };
        assert_eq!(missing.remedy(), Some(Remedy::RunFirst(Maker::Fit)));
        assert!(!missing.to_string().contains("ingrid-gpu"), "{missing}");
        let wrapped = InteractionError::Stage {
            stage: Stage::Tree,
            source: refused(dir.path(), "stale", Remedy::Recompute(Maker::Visibility)),
        };
        assert_eq!(
            remedy_of(&wrapped),
            Some(Remedy::Recompute(Maker::Visibility))
        );
        let plan = crate::action::read_action_plan(
            &dir.path().join("actions.json"),
            &crate::tree::Tree {
                nodes: vec![],
                roots: vec![],
                components: vec![],
                settings: Default::default(),
            },
        )
        .unwrap_err();
        let stage = StageError::from(plan);
        assert_eq!(stage.remedy(), Some(Remedy::RunFirst(Maker::Plan)));
        let other = StageError::Settings("no".into());
        assert_eq!(remedy_of(&other), None);
        let cli = Spelling {
            call: |m| format!("`ingrid-gpu {}`", m.name()),
            overwrite: "--overwrite",
            list_adapters: Some("`ingrid-gpu info`"),
        };
        let said = Remedy::RunFirst(Maker::Plan).suffix(&cli);
        assert_eq!(said, ": run `ingrid-gpu plan` first");
        let said = Remedy::Overwrite("replace it".into()).suffix(&cli);
        assert_eq!(said, "; replace it with --overwrite");
        let no_gpu = crate::gpu::GpuError::NoAdapter {
            detail: String::new(),
        };
        let said = remedy_of(&no_gpu).unwrap().suffix(&cli);
        assert_eq!(said, "; `ingrid-gpu info` lists them");
        assert!(!no_gpu.to_string().contains("ingrid-gpu"), "{no_gpu}");
    }
}
