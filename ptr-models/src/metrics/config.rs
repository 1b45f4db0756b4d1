//! `MotionMetricsConfig`: the time base, speed scaling and per-step miss thresholds of Waymo's motion
//! metrics (`shared/reference/womd_metrics.md` section 1, `GetChallengeConfig()` in motion_metrics.cc).

use super::error::MetricsError;

/// One measurement step (an index into the 2 Hz prediction) with its miss thresholds in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepConfig {
    pub measurement_step: usize,
    pub lateral_miss_threshold: f64,
    pub longitudinal_miss_threshold: f64,
}

/// The evaluator's configuration (the fields of `MotionMetricsConfig` that the metrics read).
#[derive(Debug, Clone, PartialEq)]
pub struct MotionMetricsConfig {
    pub track_steps_per_second: usize,
    pub prediction_steps_per_second: usize,
    pub track_history_samples: usize,
    pub track_future_samples: usize,
    pub speed_lower_bound: f64,
    pub speed_upper_bound: f64,
    pub speed_scale_lower: f64,
    pub speed_scale_upper: f64,
    pub step_configurations: Vec<StepConfig>,
    pub max_predictions: usize,
}

impl MotionMetricsConfig {
    /// The official challenge configuration: 10 Hz tracks, 2 Hz predictions, steps 5/9/15 (3/5/8 s).
    pub fn challenge() -> Self {
        let step = |measurement_step, lat, lon| StepConfig {
            measurement_step,
            lateral_miss_threshold: lat,
            longitudinal_miss_threshold: lon,
        };
        Self {
            track_steps_per_second: 10,
            prediction_steps_per_second: 2,
            track_history_samples: 10,
            track_future_samples: 80,
            speed_lower_bound: 1.4,
            speed_upper_bound: 11.0,
            speed_scale_lower: 0.5,
            speed_scale_upper: 1.0,
            step_configurations: vec![step(5, 1.0, 2.0), step(9, 1.8, 3.6), step(15, 3.0, 6.0)],
            max_predictions: 6,
        }
    }

    /// Checks what `ValidateConfig` checks (plus non-zero rates, which it assumes).
    pub fn validate(&self) -> Result<(), MetricsError> {
        let bad = |why: String| Err(MetricsError::InvalidConfig(why));
        if self.track_steps_per_second == 0 || self.prediction_steps_per_second == 0 {
            return bad("steps per second must be positive".into());
        }
        if self.prediction_steps_per_second > self.track_steps_per_second
            || !self
                .track_steps_per_second
                .is_multiple_of(self.prediction_steps_per_second)
        {
            return bad(format!(
                "track_steps_per_second {} must be a multiple of prediction_steps_per_second {}",
                self.track_steps_per_second, self.prediction_steps_per_second
            ));
        }
        let n = self.num_prediction_steps();
        for s in &self.step_configurations {
            // Upstream accepts measurement_step == n (an off-by-one); it would index past the
            // trajectory, so we require < n.
            if s.measurement_step >= n {
                return bad(format!(
                    "measurement_step {} out of range for {} prediction steps",
                    s.measurement_step, n
                ));
            }
        }
        if self.max_predictions == 0 {
            return bad("max_predictions must be positive".into());
        }
        Ok(())
    }

    /// Track steps per prediction step (5 in the challenge).
    pub fn ratio(&self) -> usize {
        self.track_steps_per_second / self.prediction_steps_per_second
    }

    /// The track index of the current time (10 in the challenge).
    pub fn current_track_step(&self) -> usize {
        self.track_history_samples
    }

    /// `PredictionToTrackStep`: prediction index `i` is the track state `(i+1)*ratio + history`.
    pub fn prediction_to_track_step(&self, i: usize) -> usize {
        (i + 1) * self.ratio() + self.track_history_samples
    }

    /// Points per submitted trajectory (16 in the challenge).
    pub fn num_prediction_steps(&self) -> usize {
        self.track_future_samples * self.prediction_steps_per_second / self.track_steps_per_second
    }

    /// States per ground-truth track (91 in the challenge).
    pub fn track_length(&self) -> usize {
        self.track_history_samples + self.track_future_samples + 1
    }

    /// `SpeedScaleFactor` for a speed in m/s: linear between the bounds, clamped outside.
    pub fn speed_scale(&self, speed: f64) -> f64 {
        if speed < self.speed_lower_bound {
            self.speed_scale_lower
        } else if speed > self.speed_upper_bound {
            self.speed_scale_upper
        } else {
            let frac = (speed - self.speed_lower_bound)
                / (self.speed_upper_bound - self.speed_lower_bound);
            self.speed_scale_lower + (self.speed_scale_upper - self.speed_scale_lower) * frac
        }
    }
}
