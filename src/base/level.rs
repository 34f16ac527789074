//! The three segmentation levels of the masks and the feature fields, coarsest first: the order
//! of the label images, the feature grids' channel blocks, the tree's levels and every table.

use serde::{Deserialize, Serialize};

/// The levels' names, in `Level` order: the spelling of dataset files and JSON keys.
pub const LEVELS: [&str; 3] = ["coarse", "mid", "fine"];

/// One segmentation level: coarse (groups of touching or stacked objects), mid (objects),
/// fine (parts).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Level {
    Coarse,
    Mid,
    Fine,
}

impl Level {
    /// Every level, coarsest first.
    pub const ALL: [Level; 3] = [Level::Coarse, Level::Mid, Level::Fine];

    /// The level's index in `ALL` (and in the masks' and features' channel order).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The level's name, as datasets and JSON spell it.
    pub fn name(self) -> &'static str {
        LEVELS[self.index()]
    }

    /// The level a name spells, if any.
    pub fn from_name(name: &str) -> Option<Level> {
        Level::ALL.into_iter().find(|l| l.name() == name)
    }
}

impl std::fmt::Display for Level {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_indices_and_serde_agree() {
        for (i, level) in Level::ALL.into_iter().enumerate() {
            assert_eq!(level.index(), i);
            assert_eq!(Level::from_name(level.name()), Some(level));
            let json = serde_json::to_string(&level).unwrap();
            assert_eq!(json, format!("\"{}\"", LEVELS[i]));
        }
        assert_eq!(Level::from_name("medium"), None);
        assert_eq!(crate::gpu::constants::LEVELS as usize, Level::ALL.len());
    }
}
