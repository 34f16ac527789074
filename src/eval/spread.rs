//! A figure over the trials of an evaluation: its mean with its spread (the lowest and highest
//! trial), over the trials where it could be computed.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// `null` where no trial could compute the figure.
    pub mean: Option<f64>,
    pub min: Option<f64>,
    pub max: Option<f64>,
    /// Trials that computed it.
    pub trials: usize,
}

impl Spread {
    pub fn of(values: impl IntoIterator<Item = Option<f64>>) -> Self {
        let v: Vec<f64> = values.into_iter().flatten().collect();
        let fold = |f: fn(f64, f64) -> f64| v.iter().copied().reduce(f);
        Self {
            mean: (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64),
            min: fold(f64::min),
            max: fold(f64::max),
            trials: v.len(),
        }
    }

    /// "mean (min-max)" at `decimals`, the mean alone for one trial, "n/a" for none.
    pub fn text(&self, decimals: usize) -> String {
        match (self.mean, self.min, self.max) {
            (Some(m), Some(lo), Some(hi)) if self.trials > 1 => {
                format!("{m:.decimals$} ({lo:.decimals$}-{hi:.decimals$})")
            }
            (Some(m), _, _) => format!("{m:.decimals$}"),
            _ => "n/a".into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_over_the_trials_that_computed_the_figure() {
        let s = Spread::of([Some(0.5), None, Some(0.7), Some(0.9)]);
        assert_eq!((s.min, s.max, s.trials), (Some(0.5), Some(0.9), 3));
        assert!((s.mean.unwrap() - 0.7).abs() < 1e-12);
        assert_eq!(s.text(2), "0.70 (0.50-0.90)");
        assert_eq!(Spread::of([Some(0.25)]).text(3), "0.250");
        let none = Spread::of([None, None]);
        assert_eq!(
            (none.mean, none.min, none.max, none.trials),
            (None, None, None, 0)
        );
        assert_eq!(none.text(3), "n/a");
    }
}
