//! Pictures: the display list has what it should, PNG pixels land where the world says, SVG is well formed.
//! Set `PTR_VIZ_OUT=dir` to keep the pictures for looking at them.

use ptr_models::features::commands::{Command, CommandConfig};
use ptr_models::features::lane_graph::LaneGraph;
use ptr_models::features::reachable_lanes::{reachable_lanes, ReachableLaneConfig};
use ptr_models::features::toy::t_junction;
use ptr_models::viz::png::render_png;
use ptr_models::viz::scene::{build_scene, PredictedModes, SceneOptions, Shape};
use ptr_models::viz::style;
use ptr_models::viz::svg::render_svg;

fn scene_with_everything() -> ptr_models::viz::Scene {
    let s = t_junction();
    let g = LaneGraph::new(&s);
    let r = reachable_lanes(
        &s,
        &g,
        0,
        Some(Command::LeftTurn),
        &ReachableLaneConfig::default(),
        &CommandConfig::default(),
    );
    // three made-up modes for the SDC: left turn (best), straight on, right turn
    let left: Vec<(f64, f64)> = (1..=40)
        .map(|k| {
            let a = k as f64 / 40.0 * std::f64::consts::FRAC_PI_2;
            (1.75 - 20.0 * (1.0 - a.cos()), -30.0 + 30.0 * a.sin())
        })
        .collect();
    let straight: Vec<(f64, f64)> = (1..=40).map(|k| (1.75, -30.0 + k as f64)).collect();
    let right: Vec<(f64, f64)> = left.iter().map(|&(x, y)| (3.5 - x, y)).collect();
    let opts = SceneOptions {
        focus_track: Some(0),
        reachable: r.world,
        predictions: vec![PredictedModes {
            track_index: 0,
            trajectories: vec![left, straight, right],
            scores: vec![0.7, 0.2, 0.1],
        }],
        radius_m: 50.0,
        size_px: 800,
        ..Default::default()
    };
    build_scene(&s, &opts)
}

#[test]
fn png_pixels_and_svg_text() {
    let scene = scene_with_everything();
    assert!(scene.shapes.iter().any(
        |s| matches!(s, Shape::Polygon { fill: Some(c), .. } if *c == style::SDC.with_alpha(0.85))
    ));
    let n_pred = scene.shapes.iter().filter(|s| matches!(s, Shape::Line { color, .. } if (color.0, color.1, color.2) == (30, 90, 230))).count();
    assert_eq!(n_pred, 3);
    let png = render_png(&scene).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // decode our own PNG with tiny-skia and check the SDC's box centre is red
    let pm = tiny_skia::Pixmap::decode_png(&png).unwrap();
    let (x, y) = scene.to_px((1.75, -31.0)); // 1 m behind the centre (the heading tick is white)
    let px = pm.pixel(x as u32, y as u32).unwrap().demultiply();
    assert!(
        px.red() > 180 && px.green() < 120 && px.blue() < 120,
        "{px:?}"
    );
    // far from everything: background
    let (x, y) = scene.to_px((-40.0, -40.0));
    let bg = pm.pixel(x as u32, y as u32).unwrap().demultiply();
    assert_eq!((bg.red(), bg.green(), bg.blue()), (255, 255, 255));
    let svg = render_svg(&scene);
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    assert!(svg.matches("<polyline").count() + svg.matches("<polygon").count() > 20);
    assert!(svg.contains(">0</text>")); // SDC label
                                        // `PTR_VIZ_OUT` keeps the pictures; otherwise they go to this test's own directory.
    let tmp = tempfile::tempdir().expect("temporary directory");
    let dir: std::path::PathBuf = std::env::var("PTR_VIZ_OUT")
        .map(Into::into)
        .unwrap_or_else(|_| tmp.path().to_path_buf());
    std::fs::create_dir_all(&dir).unwrap();
    ptr_models::viz::save(&scene, &dir.join("t_junction.png")).unwrap();
    ptr_models::viz::save(&scene, &dir.join("t_junction.svg")).unwrap();
    assert!(ptr_models::viz::save(&scene, &dir.join("t_junction.jpg")).is_err());
}
