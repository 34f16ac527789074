//! A tiny WGSL preprocessor: `#import NAME` pulls in `shaders/shared/NAME.wgsl` (once per kernel),
//! `#ifdef FLAG` / `#ifndef FLAG` / `#else` / `#endif` select lines by the defines of a pipeline.
//!
//! Directives must stand alone on their line. This file is also compiled into `build.rs`, which
//! validates every kernel under every define set with naga: keep it dependency-free.

use std::collections::HashSet;
use std::fmt;

/// A preprocessing failure, naming the shader and the line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PreprocessError {
    pub shader: String,
    pub line: usize,
    pub message: String,
}

impl fmt::Display for PreprocessError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}: {}", self.shader, self.line, self.message)
    }
}

impl std::error::Error for PreprocessError {}

/// Expands `source` (the kernel `name`), resolving imports through `shared(name)`.
pub fn preprocess<'s>(
    name: &str,
    source: &str,
    shared: &dyn Fn(&str) -> Option<&'s str>,
    defines: &[&str],
) -> Result<String, PreprocessError> {
    let mut out = String::new();
    let mut imported = HashSet::new();
    expand(name, source, shared, defines, &mut imported, &mut out)?;
    Ok(out)
}

fn expand<'s>(
    name: &str,
    source: &str,
    shared: &dyn Fn(&str) -> Option<&'s str>,
    defines: &[&str],
    imported: &mut HashSet<String>,
    out: &mut String,
) -> Result<(), PreprocessError> {
    let err = |line: usize, message: String| PreprocessError {
        shader: name.to_string(),
        line: line + 1,
        message,
    };
    // One entry per open #ifdef: (this branch is on, #else seen). A line is kept when all are on.
    let mut stack: Vec<(bool, bool)> = Vec::new();
    let active = |stack: &[(bool, bool)]| stack.iter().all(|&(on, _)| on);
    for (i, line) in source.lines().enumerate() {
        let trimmed = line.trim();
        let mut words = trimmed.split_whitespace();
        match words.next() {
            Some("#ifdef") | Some("#ifndef") => {
                let flag = words
                    .next()
                    .ok_or_else(|| err(i, "#ifdef without a flag".into()))?;
                let defined = defines.contains(&flag);
                let on = if trimmed.starts_with("#ifdef") {
                    defined
                } else {
                    !defined
                };
                stack.push((on, false));
            }
            Some("#else") => {
                let top = stack
                    .last_mut()
                    .ok_or_else(|| err(i, "#else without #ifdef".into()))?;
                if top.1 {
                    return Err(err(i, "second #else".into()));
                }
                *top = (!top.0, true);
            }
            Some("#endif") => {
                stack
                    .pop()
                    .ok_or_else(|| err(i, "#endif without #ifdef".into()))?;
            }
            Some("#import") if active(&stack) => {
                let module = words
                    .next()
                    .ok_or_else(|| err(i, "#import without a module name".into()))?;
                if imported.insert(module.to_string()) {
                    let text = shared(module)
                        .ok_or_else(|| err(i, format!("unknown import `{module}`")))?;
                    expand(module, text, shared, defines, imported, out)?;
                }
            }
            Some(word) if word.starts_with('#') && active(&stack) && word != "#import" => {
                return Err(err(i, format!("unknown directive `{word}`")));
            }
            _ if active(&stack) => {
                out.push_str(line);
                out.push('\n');
            }
            _ => {}
        }
    }
    if !stack.is_empty() {
        return Err(err(source.lines().count(), "unterminated #ifdef".into()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shared(name: &str) -> Option<&'static str> {
        match name {
            "a" => Some("fn a() {}\n#import b\n"),
            "b" => Some("fn b() {}\n"),
            _ => None,
        }
    }

    #[test]
    fn imports_expand_once_and_ifdefs_select() {
        let src = "#import a\n#import b\n#ifdef X\nx\n#else\nnot_x\n#endif\n#ifndef X\nno_x\n#endif\nend\n";
        let plain = preprocess("k", src, &shared, &[]).unwrap();
        assert_eq!(plain, "fn a() {}\nfn b() {}\nnot_x\nno_x\nend\n");
        let with_x = preprocess("k", src, &shared, &["X"]).unwrap();
        assert_eq!(with_x, "fn a() {}\nfn b() {}\nx\nend\n");
    }

    #[test]
    fn nested_inactive_branches_stay_inactive() {
        let src = "#ifdef X\n#ifdef Y\nxy\n#else\nx_not_y\n#endif\n#endif\n";
        assert_eq!(preprocess("k", src, &shared, &["Y"]).unwrap(), "");
        assert_eq!(preprocess("k", src, &shared, &["X"]).unwrap(), "x_not_y\n");
    }

    #[test]
    fn errors_name_the_shader_and_line() {
        let err = preprocess("k", "ok\n#import nope\n", &shared, &[]).unwrap_err();
        assert_eq!((err.shader.as_str(), err.line), ("k", 2));
        assert!(preprocess("k", "#ifdef X\n", &shared, &[]).is_err());
        assert!(preprocess("k", "#endif\n", &shared, &[]).is_err());
        assert!(
            preprocess("k", "#define X 1\n", &shared, &[])
                .unwrap_err()
                .message
                .contains("unknown directive")
        );
    }
}
