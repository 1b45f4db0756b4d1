//! A PNG of a training run read back from its JSONL log (`log.rs`): one panel per logged scalar
//! over steps, the training records' loss terms (and learning rate, gradient norm) in blue, then
//! the evaluation records' metrics in orange, each panel named and with its value range; a
//! logarithmic axis where a positive series spans more than a factor 100 (losses that fall from
//! thousands). Throughput, timing and count fields are left out.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use tiny_skia::{Color, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Rect, Stroke, Transform};

use super::pixel_font::{advance, draw_text};

/// Panel size in pixels and panels per row.
pub const PANEL_W: u32 = 320;
pub const PANEL_H: u32 = 200;
pub const COLUMNS: u32 = 4;

/// Fields of a record that are not plotted: the record's position, throughput and timing, counts.
const SKIP: [&str; 8] = [
    "kind",
    "step",
    "epoch",
    "batch",
    "scenes_per_s",
    "seconds_per_step",
    "center_agents",
    "skipped_scenes",
];

const TRAIN: (u8, u8, u8) = (31, 119, 180);
const EVAL: (u8, u8, u8) = (230, 120, 20);

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}:{line}: not a JSON log record: {source}", path.display())]
    Parse {
        path: PathBuf,
        line: usize,
        source: serde_json::Error,
    },
    #[error("{}: no scalar to plot", path.display())]
    Empty { path: PathBuf },
    #[error("{}: {msg}", path.display())]
    Render { path: PathBuf, msg: String },
}

/// What [`plot_log`] drew: the panels' titles in order (row-major) and the image size.
#[derive(Debug, Clone, PartialEq)]
pub struct Plot {
    pub panels: Vec<String>,
    pub width: u32,
    pub height: u32,
}

/// The `(step, value)` series of a log: training scalars sorted by name, then evaluation ones
/// (titled `eval NAME`). Non-finite values (logged as null) are left out.
fn read_series(jsonl: &Path) -> Result<Vec<(String, bool, Vec<(f64, f64)>)>, PlotError> {
    let text = std::fs::read_to_string(jsonl).map_err(|source| PlotError::Io {
        path: jsonl.to_path_buf(),
        source,
    })?;
    let mut train: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    let mut eval: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    for (i, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let rec: serde_json::Map<String, serde_json::Value> =
            serde_json::from_str(line).map_err(|source| PlotError::Parse {
                path: jsonl.to_path_buf(),
                line: i + 1,
                source,
            })?;
        let Some(step) = rec.get("step").and_then(|v| v.as_f64()) else {
            continue;
        };
        let target = match rec.get("kind").and_then(|v| v.as_str()) {
            Some("eval") => &mut eval,
            _ => &mut train,
        };
        for (k, v) in &rec {
            if SKIP.contains(&k.as_str()) || k.ends_with("/weight") {
                continue;
            }
            if let Some(x) = v.as_f64().filter(|x| x.is_finite()) {
                target.entry(k.clone()).or_default().push((step, x));
            }
        }
    }
    let mut out: Vec<_> = train.into_iter().map(|(k, v)| (k, false, v)).collect();
    out.extend(
        eval.into_iter()
            .map(|(k, v)| (format!("eval {k}"), true, v)),
    );
    Ok(out)
}

fn paint(c: (u8, u8, u8)) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color(Color::from_rgba8(c.0, c.1, c.2, 255));
    p.anti_alias = true;
    p
}

/// Draws one panel with its top-left corner at `(x0, y0)`.
fn panel(pm: &mut Pixmap, x0: f32, y0: f32, title: &str, eval: bool, pts: &[(f64, f64)]) {
    let (w, h) = (PANEL_W as f32, PANEL_H as f32);
    let (left, right, top, bottom) = (x0 + 10.0, x0 + w - 10.0, y0 + 22.0, y0 + h - 22.0);
    let grey = paint((150, 150, 150));
    let ink = paint((40, 40, 40));
    let lo = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let hi = pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
    let log = lo > 0.0 && hi / lo > 100.0;
    let title = if log {
        format!("{title} (log)")
    } else {
        title.to_string()
    };
    let max_chars = ((w - 20.0) / advance(2.0)) as usize;
    let shown: String = title.chars().take(max_chars).collect();
    draw_text(pm, &shown, left, y0 + 6.0, 2.0, &ink);
    let range = format!("{lo:.3e} to {hi:.3e}");
    draw_text(pm, &range, left, bottom + 6.0, 2.0, &grey);
    if let Some(frame) = Rect::from_ltrb(left, top, right, bottom) {
        let st = Stroke {
            width: 1.0,
            ..Default::default()
        };
        pm.stroke_path(
            &PathBuilder::from_rect(frame),
            &grey,
            &st,
            Transform::identity(),
            None,
        );
    }
    let f = |v: f64| if log { v.log10() } else { v };
    let (ylo, yhi) = (f(lo), f(hi));
    let s0 = pts.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let s1 = pts.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    let px = |s: f64| left + 4.0 + (right - left - 8.0) * ((s - s0) / (s1 - s0).max(1e-12)) as f32;
    let py = |v: f64| {
        let t = if yhi > ylo {
            (f(v) - ylo) / (yhi - ylo)
        } else {
            0.5
        };
        bottom - 4.0 - (bottom - top - 8.0) * t as f32
    };
    let colour = paint(if eval { EVAL } else { TRAIN });
    let mut pb = PathBuilder::new();
    for (i, &(s, v)) in pts.iter().enumerate() {
        if i == 0 {
            pb.move_to(px(s), py(v));
        } else {
            pb.line_to(px(s), py(v));
        }
    }
    let st = Stroke {
        width: 2.0,
        line_cap: LineCap::Round,
        line_join: LineJoin::Round,
        ..Default::default()
    };
    if pts.len() > 1 {
        if let Some(p) = pb.finish() {
            pm.stroke_path(&p, &colour, &st, Transform::identity(), None);
        }
    }
    // Dots where the points are few enough to tell apart (eval records, short runs).
    if pts.len() <= 40 {
        for &(s, v) in pts {
            if let Some(c) = PathBuilder::from_circle(px(s), py(v), 2.5) {
                let fill = tiny_skia::FillRule::Winding;
                pm.fill_path(&c, &colour, fill, Transform::identity(), None);
            }
        }
    }
}

/// Writes `png`: the panels of the log `jsonl` (module docs), `COLUMNS` per row (fewer when there
/// are fewer panels), each `PANEL_W` x `PANEL_H` pixels.
pub fn plot_log(jsonl: &Path, png: &Path) -> Result<Plot, PlotError> {
    let series = read_series(jsonl)?;
    if series.is_empty() {
        return Err(PlotError::Empty {
            path: jsonl.to_path_buf(),
        });
    }
    let n = series.len() as u32;
    let cols = n.min(COLUMNS);
    let rows = n.div_ceil(cols);
    let (width, height) = (cols * PANEL_W, rows * PANEL_H);
    let render = |msg: &str| PlotError::Render {
        path: png.to_path_buf(),
        msg: msg.into(),
    };
    let mut pm = Pixmap::new(width, height).ok_or_else(|| render("cannot allocate the image"))?;
    pm.fill(Color::WHITE);
    for (i, (title, eval, pts)) in series.iter().enumerate() {
        let (c, r) = (i as u32 % cols, i as u32 / cols);
        panel(
            &mut pm,
            (c * PANEL_W) as f32,
            (r * PANEL_H) as f32,
            title,
            *eval,
            pts,
        );
    }
    write_png(&pm, png)?;
    Ok(Plot {
        panels: series.into_iter().map(|s| s.0).collect(),
        width,
        height,
    })
}

/// Encodes `pm` and writes it to `png`.
pub(crate) fn write_png(pm: &Pixmap, png: &Path) -> Result<(), PlotError> {
    let bytes = pm.encode_png().map_err(|e| PlotError::Render {
        path: png.to_path_buf(),
        msg: e.to_string(),
    })?;
    std::fs::write(png, bytes).map_err(|source| PlotError::Io {
        path: png.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pixels of colour `c` inside panel `i` of an image `cols` panels wide.
    fn count(pm: &Pixmap, i: u32, cols: u32, c: (u8, u8, u8)) -> usize {
        let (x0, y0) = ((i % cols) * PANEL_W, (i / cols) * PANEL_H);
        let mut n = 0;
        for y in y0..y0 + PANEL_H {
            for x in x0..x0 + PANEL_W {
                let p = pm.pixel(x, y).unwrap();
                n += usize::from((p.red(), p.green(), p.blue()) == c);
            }
        }
        n
    }

    #[test]
    fn a_small_log_gives_one_panel_per_scalar() {
        let tmp = tempfile::tempdir().unwrap();
        let log = tmp.path().join("train.jsonl");
        let mut text = String::new();
        for s in [10, 20, 30, 40] {
            text += &format!(
                "{{\"kind\":\"train\",\"step\":{s},\"epoch\":0,\"batch\":{s},\"loss\":{},\"layer0/reg\":{},\"lr\":0.005,\"scenes_per_s\":3.0,\"skipped_scenes\":0}}\n",
                10000.0 / s as f64,
                1.0 / s as f64
            );
        }
        text += "{\"kind\":\"eval\",\"step\":20,\"epoch\":1,\"batch\":0,\"min_ade\":1.5,\"miss_rate\":null}\n";
        text += "{\"kind\":\"eval\",\"step\":40,\"epoch\":2,\"batch\":0,\"min_ade\":1.2,\"miss_rate\":null}\n";
        std::fs::write(&log, text).unwrap();
        let png = tmp.path().join("train.png");
        let plot = plot_log(&log, &png).unwrap();
        // Sorted training scalars (throughput and counts left out), then evaluation metrics; the
        // all-null `miss_rate` has no points and no panel.
        assert_eq!(plot.panels, ["layer0/reg", "loss", "lr", "eval min_ade"]);
        assert_eq!((plot.width, plot.height), (4 * PANEL_W, PANEL_H));
        let pm = Pixmap::load_png(&png).unwrap();
        assert_eq!((pm.width(), pm.height()), (plot.width, plot.height));
        // Each panel has its series drawn: the training ones in blue, the evaluation one in
        // orange (a 2 px line across ~300 px: hundreds of pixels of exactly that colour).
        for i in 0..3 {
            assert!(count(&pm, i, 4, TRAIN) > 100, "panel {i}");
            assert_eq!(count(&pm, i, 4, EVAL), 0, "panel {i}");
        }
        assert!(count(&pm, 3, 4, EVAL) > 100);
        assert_eq!(count(&pm, 3, 4, TRAIN), 0);

        // Five panels wrap to a second row.
        std::fs::write(
            &log,
            "{\"kind\":\"train\",\"step\":1,\"a\":1,\"b\":2,\"c\":3,\"d\":4,\"e\":5}\n",
        )
        .unwrap();
        let plot = plot_log(&log, &png).unwrap();
        assert_eq!((plot.width, plot.height), (4 * PANEL_W, 2 * PANEL_H));

        std::fs::write(&log, "{\"kind\":\"train\",\"step\":1}\nnot json\n").unwrap();
        let msg = plot_log(&log, &png).unwrap_err().to_string();
        assert!(msg.contains("train.jsonl:2"), "{msg}");
    }
}
