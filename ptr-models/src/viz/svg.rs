//! SVG rendering of a [`Scene`] (hand-written text; agents are labelled with their track index).

use std::fmt::Write;

use super::scene::{Dash, Scene, Shape};
use super::style;

fn points(scene: &Scene, pts: &[(f64, f64)]) -> String {
    let mut s = String::with_capacity(pts.len() * 14);
    for &p in pts {
        let (x, y) = scene.to_px(p);
        let _ = write!(s, "{x:.1},{y:.1} ");
    }
    s
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

pub fn render_svg(scene: &Scene) -> String {
    let n = scene.size_px;
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{n}" height="{n}" viewBox="0 0 {n} {n}">"#
    );
    let _ = writeln!(out, "<title>{}</title>", escape(&scene.title));
    let _ = writeln!(
        out,
        r#"<rect width="100%" height="100%" fill="{}"/>"#,
        style::BACKGROUND.hex()
    );
    // only shapes that touch the view (keeps files small for large maps)
    let margin = scene.radius_m * 1.2;
    let visible = |pts: &[(f64, f64)]| {
        pts.iter()
            .any(|p| (p.0 - scene.center.0).abs() < margin && (p.1 - scene.center.1).abs() < margin)
    };
    for shape in &scene.shapes {
        match shape {
            Shape::Line {
                pts,
                color,
                width_px,
                dash,
            } => {
                if pts.len() < 2 || !visible(pts) {
                    continue;
                }
                let da = match dash {
                    Dash::Solid => String::new(),
                    Dash::Dashed => r#" stroke-dasharray="8 6""#.into(),
                    Dash::Dotted => r#" stroke-dasharray="1.5 5""#.into(),
                };
                let _ = writeln!(
                    out,
                    r#"<polyline points="{}" fill="none" stroke="{}" stroke-opacity="{:.3}" stroke-width="{width_px}" stroke-linecap="round" stroke-linejoin="round"{da}/>"#,
                    points(scene, pts),
                    color.hex(),
                    color.opacity()
                );
            }
            Shape::Polygon { pts, fill, stroke } => {
                if pts.len() < 3 || !visible(pts) {
                    continue;
                }
                let f = fill
                    .map(|c| format!(r#"fill="{}" fill-opacity="{:.3}""#, c.hex(), c.opacity()))
                    .unwrap_or_else(|| r#"fill="none""#.into());
                let s = stroke
                    .map(|(c, w)| format!(r#" stroke="{}" stroke-width="{w}""#, c.hex()))
                    .unwrap_or_default();
                let _ = writeln!(out, r#"<polygon points="{}" {f}{s}/>"#, points(scene, pts));
            }
            Shape::Circle { c, r_px, fill } => {
                if !visible(std::slice::from_ref(c)) {
                    continue;
                }
                let (x, y) = scene.to_px(*c);
                let _ = writeln!(
                    out,
                    r#"<circle cx="{x:.1}" cy="{y:.1}" r="{r_px}" fill="{}" fill-opacity="{:.3}"/>"#,
                    fill.hex(),
                    fill.opacity()
                );
            }
            Shape::Text {
                pos,
                text,
                size_px,
                color,
            } => {
                if !visible(std::slice::from_ref(pos)) {
                    continue;
                }
                let (x, y) = scene.to_px(*pos);
                let _ = writeln!(
                    out,
                    r#"<text x="{x:.1}" y="{y:.1}" font-family="sans-serif" font-size="{size_px}" fill="{}">{}</text>"#,
                    color.hex(),
                    escape(text)
                );
            }
        }
    }
    let _ = writeln!(
        out,
        r#"<text x="8" y="20" font-family="sans-serif" font-size="14" fill="black">{}</text>"#,
        escape(&scene.title)
    );
    out.push_str("</svg>\n");
    out
}
