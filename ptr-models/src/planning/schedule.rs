//! Schedules over training progress (`TrainContext::progress` in [0, 1]), so the paper's
//! curriculum lives in config rather than code (paper, "Training": collision and dynamics losses
//! switch on after a warm-up, command visibility goes from 90 % to 10 % over the final epochs;
//! DESIGN.md section 6, "Curriculum and teacher-student").

use serde::{Deserialize, Serialize};

/// A value that is `from` until progress `start`, then moves linearly to `to` at progress `end`
/// and stays there. `start == end` is a step at `start`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ramp {
    pub from: f64,
    pub to: f64,
    pub start: f64,
    pub end: f64,
}

impl Ramp {
    /// A constant `v`.
    pub fn constant(v: f64) -> Self {
        Ramp {
            from: v,
            to: v,
            start: 0.0,
            end: 0.0,
        }
    }

    /// The value at `progress`.
    pub fn at(&self, progress: f64) -> f64 {
        if progress < self.start {
            self.from
        } else if progress >= self.end {
            self.to
        } else {
            let f = (progress - self.start) / (self.end - self.start);
            self.from + (self.to - self.from) * f
        }
    }

    /// `start <= end`, both in [0, 1], finite values; `what` names the field in the error.
    pub fn validate(&self, what: &str) -> Result<(), String> {
        let ok = self.from.is_finite()
            && self.to.is_finite()
            && (0.0..=1.0).contains(&self.start)
            && (0.0..=1.0).contains(&self.end)
            && self.start <= self.end;
        if ok {
            Ok(())
        } else {
            Err(format!(
                "{what}: needs finite from/to and 0 <= start <= end <= 1, got {self:?}"
            ))
        }
    }
}

/// The weight of an extra loss term: `weight` times a factor that is 0 before progress `on_from`
/// and ramps linearly to 1 over the next `ramp` of progress (0: a step).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossWeight {
    pub weight: f64,
    #[serde(default)]
    pub on_from: f64,
    #[serde(default)]
    pub ramp: f64,
}

impl LossWeight {
    /// `weight` from the start of training.
    pub fn constant(weight: f64) -> Self {
        LossWeight {
            weight,
            on_from: 0.0,
            ramp: 0.0,
        }
    }

    /// The weight at `progress` (0 while the term is off).
    pub fn at(&self, progress: f64) -> f64 {
        let factor = Ramp {
            from: 0.0,
            to: 1.0,
            start: self.on_from,
            end: (self.on_from + self.ramp).min(1.0),
        }
        .at(progress);
        self.weight * factor
    }

    pub fn validate(&self, what: &str) -> Result<(), String> {
        if self.weight.is_finite()
            && (0.0..=1.0).contains(&self.on_from)
            && self.ramp >= 0.0
            && self.ramp.is_finite()
        {
            Ok(())
        } else {
            Err(format!(
                "{what}: needs a finite weight, 0 <= on_from <= 1 and ramp >= 0, got {self:?}"
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_is_flat_then_linear_then_flat() {
        // The paper's visibility: 0.9 until 30 of 35 epochs, 0.1 at the end.
        let r = Ramp {
            from: 0.9,
            to: 0.1,
            start: 30.0 / 35.0,
            end: 1.0,
        };
        assert_eq!(r.at(0.0), 0.9);
        assert_eq!(r.at(0.5), 0.9);
        let mid = (30.0 / 35.0 + 1.0) / 2.0;
        assert!((r.at(mid) - 0.5).abs() < 1e-12, "{}", r.at(mid));
        assert_eq!(r.at(1.0), 0.1);
        assert!(r.validate("v").is_ok());
        let bad = Ramp {
            start: 0.8,
            end: 0.2,
            ..r
        };
        assert!(bad
            .validate("visibility")
            .unwrap_err()
            .contains("visibility"));
    }

    #[test]
    fn loss_weight_switches_on_at_its_progress() {
        let step = LossWeight {
            weight: 0.5,
            on_from: 10.0 / 35.0,
            ramp: 0.0,
        };
        assert_eq!(step.at(0.0), 0.0);
        assert_eq!(step.at(9.9 / 35.0), 0.0);
        assert_eq!(step.at(10.0 / 35.0), 0.5);
        let ramped = LossWeight {
            weight: 2.0,
            on_from: 0.2,
            ramp: 0.2,
        };
        assert!((ramped.at(0.3) - 1.0).abs() < 1e-12);
        assert_eq!(ramped.at(0.9), 2.0);
        assert_eq!(LossWeight::constant(3.0).at(0.0), 3.0);
        assert!(LossWeight {
            weight: f64::NAN,
            ..step
        }
        .validate("w")
        .is_err());
    }
}
