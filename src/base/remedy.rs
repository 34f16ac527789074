//! What a user can do about an error. The library's messages say what is wrong; the command
//! (the CLI), the function (the Python package) or the argument that puts it right is each
//! front end's to name, so an error carries its remedy as a value and a front end says it in
//! its own `Spelling`.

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

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Remedy {
    /// The artifact is missing: the stage that makes it has not run yet.
    RunFirst(Maker),
    /// The artifact does not belong with the others: make it again.
    Recompute(Maker),
    /// The same call again, allowed to replace what exists; says what that does
    /// ("replace it", "fit again").
    Overwrite(String),
    /// No GPU adapter (or not the one asked for): the front end's list of the adapters found.
    ListAdapters,
}

/// How a front end names its ways to act.
pub struct Spelling {
    /// The way to run a stage: "`ingrid-gpu fit`", "ingrid.fit()".
    pub call: fn(Maker) -> String,
    /// The way to allow replacing: "--overwrite", "overwrite=True".
    pub overwrite: &'static str,
    /// The way to list the adapters found, where the front end has one: "`ingrid-gpu info`".
    pub list_adapters: Option<&'static str>,
}

impl Remedy {
    /// The remedy as the end of the error's message, with its separator.
    pub fn suffix(&self, say: &Spelling) -> String {
        match self {
            Remedy::RunFirst(m) => format!(": run {} first", (say.call)(*m)),
            Remedy::Recompute(m) => format!(": recompute it with {}", (say.call)(*m)),
            Remedy::Overwrite(does) => format!("; {does} with {}", say.overwrite),
            Remedy::ListAdapters => say
                .list_adapters
                .map_or(String::new(), |list| format!("; {list} lists them")),
        }
    }
}
