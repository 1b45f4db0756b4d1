//! `chart.png` of an ablation: one panel per metric, the rows as bars (mean over seeds) with
//! error bars (± one standard deviation), constant velocity as a dashed grey line where it has the
//! metric, the row keys under the bars. Drawn with tiny-skia and the plots' pixel font.

use std::path::Path;

use tiny_skia::{Color, Paint, PathBuilder, Pixmap, Rect, Stroke, StrokeDash, Transform};

use super::summary::{metric_keys, AblationSummary};
use crate::train::pixel_font::{advance, draw_text};
use crate::train::plot::{Plot, PlotError, COLUMNS};

const PANEL_W: u32 = 360;
const PANEL_H: u32 = 230;

/// Bar colours, one per row in order (cycled).
const BARS: [(u8, u8, u8); 6] = [
    (120, 120, 120),
    (31, 119, 180),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (255, 127, 14),
];

fn paint(c: (u8, u8, u8)) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color(Color::from_rgba8(c.0, c.1, c.2, 255));
    p.anti_alias = true;
    p
}

fn line(pm: &mut Pixmap, a: (f32, f32), b: (f32, f32), p: &Paint<'_>, st: &Stroke) {
    let mut pb = PathBuilder::new();
    pb.move_to(a.0, a.1);
    pb.line_to(b.0, b.1);
    if let Some(path) = pb.finish() {
        pm.stroke_path(&path, p, st, Transform::identity(), None);
    }
}

/// One panel: bars of `(row, mean, std)` and an optional reference value.
fn panel(
    pm: &mut Pixmap,
    x0: f32,
    y0: f32,
    title: &str,
    bars: &[(String, f64, f64)],
    cv: Option<f64>,
) {
    let (w, h) = (PANEL_W as f32, PANEL_H as f32);
    let (left, right, top, bottom) = (x0 + 12.0, x0 + w - 12.0, y0 + 24.0, y0 + h - 40.0);
    let (ink, grey) = (paint((40, 40, 40)), paint((150, 150, 150)));
    draw_text(pm, title, left, y0 + 6.0, 2.0, &ink);
    // The axis starts at zero (bars compare lengths) unless every value is far from it.
    let hi = bars
        .iter()
        .map(|b| b.1 + b.2)
        .chain(cv)
        .fold(f64::NEG_INFINITY, f64::max);
    let lo_data = bars
        .iter()
        .map(|b| b.1 - b.2)
        .chain(cv)
        .fold(f64::INFINITY, f64::min);
    let lo = if lo_data > 0.0 && lo_data > 0.6 * hi {
        lo_data - 0.1 * (hi - lo_data).max(hi.abs() * 1e-3)
    } else {
        lo_data.min(0.0)
    };
    let span = (hi - lo).max(1e-12);
    let py = |v: f64| bottom - (bottom - top) * ((v - lo) / span) as f32;
    draw_text(
        pm,
        &format!("{lo:.3} to {hi:.3}"),
        left,
        bottom + 26.0,
        1.5,
        &grey,
    );
    let thin = Stroke {
        width: 1.0,
        ..Default::default()
    };
    line(pm, (left, bottom), (right, bottom), &grey, &thin);
    let slot = (right - left) / bars.len().max(1) as f32;
    for (i, (name, mean, std)) in bars.iter().enumerate() {
        let cx = left + slot * (i as f32 + 0.5);
        let bw = slot * 0.6;
        if let Some(r) = Rect::from_ltrb(
            cx - bw / 2.0,
            py(*mean).min(bottom - 1.0),
            cx + bw / 2.0,
            bottom,
        ) {
            pm.fill_rect(r, &paint(BARS[i % BARS.len()]), Transform::identity(), None);
        }
        if *std > 0.0 {
            let (a, b) = (py(mean - std), py(mean + std));
            line(pm, (cx, a), (cx, b), &ink, &thin);
            line(pm, (cx - 5.0, a), (cx + 5.0, a), &ink, &thin);
            line(pm, (cx - 5.0, b), (cx + 5.0, b), &ink, &thin);
        }
        let label: String = name.chars().take((slot / advance(1.5)) as usize).collect();
        let lx = cx - label.chars().count() as f32 * advance(1.5) / 2.0;
        draw_text(pm, &label, lx, bottom + 6.0, 1.5, &ink);
    }
    if let Some(v) = cv {
        let dashed = Stroke {
            width: 1.5,
            dash: StrokeDash::new(vec![6.0, 4.0], 0.0),
            ..Default::default()
        };
        line(pm, (left, py(v)), (right, py(v)), &grey, &dashed);
    }
}

/// Writes `png` for `summary`: one panel per metric that some row has (`summary::metric_keys`
/// order), `COLUMNS` per row.
pub fn draw_ablation_chart(summary: &AblationSummary, png: &Path) -> Result<Plot, PlotError> {
    let panels: Vec<(String, Vec<(String, f64, f64)>)> = metric_keys()
        .into_iter()
        .filter_map(|(k, _)| {
            let bars: Vec<_> = summary
                .order
                .iter()
                .filter_map(|r| {
                    let s = summary.rows.get(r)?.metrics.get(&k)?;
                    Some((r.clone(), s.mean, s.std.unwrap_or(0.0)))
                })
                .collect();
            (!bars.is_empty()).then_some((k, bars))
        })
        .collect();
    if panels.is_empty() {
        return Err(PlotError::Empty {
            path: png.to_path_buf(),
        });
    }
    let n = panels.len() as u32;
    let cols = n.min(COLUMNS);
    let (width, height) = (cols * PANEL_W, n.div_ceil(cols) * PANEL_H);
    let render = |msg: &str| PlotError::Render {
        path: png.to_path_buf(),
        msg: msg.into(),
    };
    let mut pm = Pixmap::new(width, height).ok_or_else(|| render("cannot allocate the image"))?;
    pm.fill(Color::WHITE);
    for (i, (k, bars)) in panels.iter().enumerate() {
        let (c, r) = (i as u32 % cols, i as u32 / cols);
        let cv = summary.constant_velocity.get(k).copied();
        panel(
            &mut pm,
            (c * PANEL_W) as f32,
            (r * PANEL_H) as f32,
            k,
            bars,
            cv,
        );
    }
    crate::train::plot::write_png(&pm, png)?;
    Ok(Plot {
        panels: panels.into_iter().map(|p| p.0).collect(),
        width,
        height,
    })
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;
    use crate::models::mtr::MtrConfig;
    use crate::train::ablation::rows::{ablation_rows, AblationTable};
    use crate::train::ablation::summary::{summarise, RunResult};

    #[test]
    fn one_panel_per_metric_with_a_bar_per_row() {
        let base = MtrConfig::named("tiny").unwrap();
        let rows = ablation_rows(AblationTable::CommandIntegration, &base);
        let results: Vec<RunResult> = rows
            .iter()
            .enumerate()
            .flat_map(|(i, r)| {
                (0..2).map(move |seed| RunResult {
                    row: r.name.into(),
                    seed,
                    metrics: [
                        (
                            "min_ade".to_string(),
                            1.0 + i as f64 * 0.1 + seed as f64 * 0.05,
                        ),
                        ("planning_pe_5s".to_string(), 5.0 - i as f64),
                    ]
                    .into(),
                    train_seconds: 1.0,
                    steps: 1,
                    skipped_train_scenes: 0,
                    skipped_eval_scenes: 0,
                })
            })
            .collect();
        let cv: BTreeMap<_, _> = [("min_ade".to_string(), 1.5)].into();
        let s = summarise(
            AblationTable::CommandIntegration,
            &rows,
            &results,
            &[],
            cv,
            vec![],
        );
        let tmp = tempfile::tempdir().unwrap();
        let png = tmp.path().join("chart.png");
        let plot = draw_ablation_chart(&s, &png).unwrap();
        assert_eq!(plot.panels, ["min_ade", "planning_pe_5s"]);
        assert_eq!((plot.width, plot.height), (2 * PANEL_W, PANEL_H));
        let pm = Pixmap::load_png(&png).unwrap();
        // Every row's bar colour appears in both panels.
        for (i, _) in rows.iter().enumerate() {
            let c = BARS[i];
            for p in 0..2u32 {
                let n = (p * PANEL_W..(p + 1) * PANEL_W)
                    .flat_map(|x| (0..PANEL_H).map(move |y| (x, y)))
                    .filter(|&(x, y)| {
                        let px = pm.pixel(x, y).unwrap();
                        (px.red(), px.green(), px.blue()) == c
                    })
                    .count();
                assert!(n > 100, "row {i} panel {p}: {n} pixels");
            }
        }
        let empty = summarise(
            AblationTable::CommandIntegration,
            &rows,
            &[],
            &[],
            BTreeMap::new(),
            vec![],
        );
        assert!(matches!(
            draw_ablation_chart(&empty, &png),
            Err(PlotError::Empty { .. })
        ));
    }
}
