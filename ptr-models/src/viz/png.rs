//! PNG rendering of a [`Scene`] with tiny-skia (anti-aliased strokes; text is not drawn in PNGs).

use tiny_skia::{
    Color, FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Stroke, StrokeDash, Transform,
};

use super::scene::{Dash, Scene, Shape};
use super::style::{self, Rgba};

fn paint(c: Rgba) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color(Color::from_rgba8(c.0, c.1, c.2, c.3));
    p.anti_alias = true;
    p
}

fn path(scene: &Scene, pts: &[(f64, f64)], close: bool) -> Option<tiny_skia::Path> {
    let mut pb = PathBuilder::new();
    let mut it = pts.iter().map(|&p| scene.to_px(p));
    let (x, y) = it.next()?;
    pb.move_to(x, y);
    for (x, y) in it {
        pb.line_to(x, y);
    }
    if close {
        pb.close();
    }
    pb.finish()
}

/// Encodes the scene as PNG bytes.
pub fn render_png(scene: &Scene) -> Result<Vec<u8>, String> {
    let n = scene.size_px.max(16);
    let mut pm = Pixmap::new(n, n).ok_or("cannot allocate the image")?;
    let bg = style::BACKGROUND;
    pm.fill(Color::from_rgba8(bg.0, bg.1, bg.2, bg.3));
    let t = Transform::identity();
    for shape in &scene.shapes {
        match shape {
            Shape::Line {
                pts,
                color,
                width_px,
                dash,
            } => {
                if pts.len() < 2 {
                    continue;
                }
                let Some(p) = path(scene, pts, false) else {
                    continue;
                };
                let mut st = Stroke {
                    width: *width_px,
                    line_cap: LineCap::Round,
                    line_join: LineJoin::Round,
                    ..Default::default()
                };
                st.dash = match dash {
                    Dash::Solid => None,
                    Dash::Dashed => StrokeDash::new(vec![8.0, 6.0], 0.0),
                    Dash::Dotted => StrokeDash::new(vec![1.5, 5.0], 0.0),
                };
                pm.stroke_path(&p, &paint(*color), &st, t, None);
            }
            Shape::Polygon { pts, fill, stroke } => {
                if pts.len() < 3 {
                    continue;
                }
                let Some(p) = path(scene, pts, true) else {
                    continue;
                };
                if let Some(f) = fill {
                    pm.fill_path(&p, &paint(*f), FillRule::Winding, t, None);
                }
                if let Some((c, w)) = stroke {
                    let st = Stroke {
                        width: *w,
                        line_join: LineJoin::Round,
                        ..Default::default()
                    };
                    pm.stroke_path(&p, &paint(*c), &st, t, None);
                }
            }
            Shape::Circle { c, r_px, fill } => {
                let (x, y) = scene.to_px(*c);
                if let Some(p) = PathBuilder::from_circle(x, y, *r_px) {
                    pm.fill_path(&p, &paint(*fill), FillRule::Winding, t, None);
                }
            }
            Shape::Text { .. } => {}
        }
    }
    pm.encode_png().map_err(|e| e.to_string())
}
