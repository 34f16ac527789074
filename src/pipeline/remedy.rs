//! What a user can do about a stage error. The library's messages say what is wrong; which
//! command (the CLI), function (the Python package) or button (the inspector) puts it right
//! is each front end's to say, so an error carries its remedy as a value.

use std::error::Error;

/// A stage that makes the artifact an error is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Maker {
    Fit,
    Visibility,
    Plan,
}

impl Maker {
    /// The name of the stage: its CLI command and its Python function.
    pub fn name(self) -> &'static str {
        match self {
            Maker::Fit => "fit",
            Maker::Visibility => "visibility",
            Maker::Plan => "plan",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Remedy {
    /// The artifact is missing: the stage that makes it has not run yet.
    RunFirst(Maker),
    /// The artifact does not belong with the others: make it again.
    Recompute(Maker),
}

impl Remedy {
    /// The remedy in a front end's words; `call` names the front end's way to run a stage
    /// (`|m| format!("`ingrid-gpu {}`", m.name())`).
    pub fn words(self, call: impl Fn(Maker) -> String) -> String {
        match self {
            Remedy::RunFirst(m) => format!("run {} first", call(m)),
            Remedy::Recompute(m) => format!("recompute it with {}", call(m)),
        }
    }
}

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
        } else {
            e.downcast_ref::<crate::action::ActionPlanFileError>()
                .and_then(action_plan_remedy)
        };
        if found.is_some() {
            return found;
        }
        next = e.source();
    }
    None
}

pub(super) fn action_plan_remedy(e: &crate::action::ActionPlanFileError) -> Option<Remedy> {
    e.unreadable.then_some(Remedy::RunFirst(Maker::Plan))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::{InteractionError, Stage, StageError, load_run_field, needs};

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
            source: needs(dir.path(), "stale", Remedy::Recompute(Maker::Visibility)),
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
        let words = Remedy::RunFirst(Maker::Plan).words(|m| format!("`ingrid-gpu {}`", m.name()));
        assert_eq!(words, "run `ingrid-gpu plan` first");
    }
}
