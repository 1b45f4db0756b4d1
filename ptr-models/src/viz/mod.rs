//! Pictures of a scenario at its current step (DESIGN.md 8, like the paper's figures): map (lane centre
//! lines dotted, road lines dashed/solid by type, road edges solid black, crosswalks, stop signs, speed
//! bumps), agents as oriented boxes coloured by type (SDC red, agents to predict pink outline), history as
//! lines, ground-truth futures dashed, one agent's reachable lanes highlighted, and predicted modes drawn
//! with opacity by score (an API for models).
//!
//! `scene` builds a display list of shapes in world coordinates; `png` (tiny-skia) and `svg` (text) render it.

pub mod png;
pub mod scene;
pub mod style;
pub mod svg;

pub use scene::{build_scene, PredictedModes, Scene, SceneOptions, Shape};

use std::path::Path;

/// Errors writing a picture.
#[derive(Debug, thiserror::Error)]
pub enum VizError {
    #[error("{path}: {message}")]
    Render { path: String, message: String },
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: unknown picture format (use .png or .svg)")]
    Format { path: String },
}

/// Renders `scene` to `path`, PNG or SVG by the extension.
pub fn save(scene: &Scene, path: &Path) -> Result<(), VizError> {
    let p = path.display().to_string();
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .as_deref()
    {
        Some("png") => {
            let bytes = png::render_png(scene).map_err(|message| VizError::Render {
                path: p.clone(),
                message,
            })?;
            std::fs::write(path, bytes).map_err(|source| VizError::Io { path: p, source })
        }
        Some("svg") => std::fs::write(path, svg::render_svg(scene))
            .map_err(|source| VizError::Io { path: p, source }),
        _ => Err(VizError::Format { path: p }),
    }
}
