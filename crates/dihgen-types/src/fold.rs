//! The identity-disjoint dataset folds: train, validation and test.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// A dataset fold. Written `train`, `val` and `test` in every file and on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Fold {
    Train,
    Val,
    Test,
}

impl Fold {
    /// The three folds, in order.
    pub const ALL: [Fold; 3] = [Fold::Train, Fold::Val, Fold::Test];

    /// The fold's name: `train`, `val` or `test`.
    pub fn as_str(self) -> &'static str {
        match self {
            Fold::Train => "train",
            Fold::Val => "val",
            Fold::Test => "test",
        }
    }

    /// Position in [`Fold::ALL`] (0, 1, 2).
    pub fn index(self) -> usize {
        self as usize
    }
}

impl fmt::Display for Fold {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Fold {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Fold::ALL
            .into_iter()
            .find(|f| f.as_str() == s)
            .ok_or_else(|| format!("unknown fold {s:?} (expected train, val or test)"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_through_text_and_json() {
        for f in Fold::ALL {
            assert_eq!(f.as_str().parse::<Fold>(), Ok(f));
            assert_eq!(serde_json::to_string(&f).unwrap(), format!("\"{f}\""));
            assert_eq!(Fold::ALL[f.index()], f);
        }
        assert!("training"
            .parse::<Fold>()
            .unwrap_err()
            .contains("train, val or test"));
    }
}
