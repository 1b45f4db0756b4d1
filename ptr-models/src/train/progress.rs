//! The trainer's progress display on stderr: a progress bar (indicatif) with loss, learning rate and
//! scenes/s when stderr is a terminal, the plain progress lines otherwise (logs, CI), nothing when
//! `TrainerConfig::progress` is off. Other messages (evaluations, skipped scenes) go through
//! [`Progress::line`] so they print above the bar instead of through it.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// The numbers of one logged step.
pub(crate) struct StepReport {
    pub epoch: u64,
    /// 1-based batch of the epoch and the epoch's batch count.
    pub batch: usize,
    pub num_batches: usize,
    /// Steps taken (after this one).
    pub step: u64,
    pub loss: f64,
    pub lr: f64,
    pub grad_norm: f64,
    pub scenes_per_s: f64,
}

pub(crate) enum Progress {
    Off,
    Lines,
    Bar(ProgressBar),
}

impl Progress {
    /// The display for a run of `total` steps (None: unknown) that has taken `position` already.
    pub fn new(enabled: bool, total: Option<u64>, position: u64) -> Self {
        if !enabled {
            return Progress::Off;
        }
        if !std::io::stderr().is_terminal() {
            return Progress::Lines;
        }
        let (bar, template) = match total {
            Some(n) => (
                ProgressBar::new(n),
                "[{elapsed_precise}] {bar:30} {pos}/{len} steps (eta {eta}) {msg}",
            ),
            None => (
                ProgressBar::new_spinner(),
                "[{elapsed_precise}] {spinner} step {pos} {msg}",
            ),
        };
        if let Ok(style) = ProgressStyle::with_template(template) {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_draw_target(ProgressDrawTarget::stderr());
        bar.set_position(position);
        Progress::Bar(bar)
    }

    /// Every step: moves the bar.
    pub fn tick(&self, step: u64) {
        if let Progress::Bar(b) = self {
            b.set_position(step);
        }
    }

    /// A logged step: the bar's message, or one progress line.
    pub fn report(&self, r: &StepReport) {
        match self {
            Progress::Off => {}
            Progress::Lines => eprintln!(
                "epoch {} [{}/{}] step {} loss {:.4} lr {:.2e} |g| {:.1} {:.2} scenes/s",
                r.epoch, r.batch, r.num_batches, r.step, r.loss, r.lr, r.grad_norm, r.scenes_per_s
            ),
            Progress::Bar(b) => b.set_message(format!(
                "epoch {} loss {:.4} lr {:.2e} {:.2} scenes/s",
                r.epoch, r.loss, r.lr, r.scenes_per_s
            )),
        }
    }

    /// A message line (above the bar when there is one).
    pub fn line(&self, msg: &str) {
        match self {
            Progress::Off => {}
            Progress::Lines => eprintln!("{msg}"),
            Progress::Bar(b) => b.println(msg),
        }
    }

    /// Leaves the bar's last state on screen.
    pub fn finish(&self) {
        if let Progress::Bar(b) = self {
            b.finish();
        }
    }
}
