//! Builds the display list of a scenario picture in world coordinates.

use crate::scenario::{MapFeatureKind, MapPoint, Scenario};

use super::style::{self, Rgba};

/// Stroke dashing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Dash {
    Solid,
    Dashed,
    Dotted,
}

/// One shape; sizes in metres unless `_px`.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    Line {
        pts: Vec<(f64, f64)>,
        color: Rgba,
        width_px: f32,
        dash: Dash,
    },
    Polygon {
        pts: Vec<(f64, f64)>,
        fill: Option<Rgba>,
        stroke: Option<(Rgba, f32)>,
    },
    Circle {
        c: (f64, f64),
        r_px: f32,
        fill: Rgba,
    },
    Text {
        pos: (f64, f64),
        text: String,
        size_px: f32,
        color: Rgba,
    },
}

/// A model's predicted modes for one agent, world frame; scores need not be normalised.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PredictedModes {
    pub track_index: usize,
    pub trajectories: Vec<Vec<(f64, f64)>>,
    pub scores: Vec<f32>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SceneOptions {
    /// View centre (world); default: the focus agent, else the SDC, else the map's centre.
    pub center: Option<(f64, f64)>,
    /// Half width of the square view (m).
    pub radius_m: f64,
    pub size_px: u32,
    /// Agent whose reachable lanes are highlighted (and the default view centre).
    pub focus_track: Option<usize>,
    /// Reachable lane polylines of the focus agent (world frame).
    pub reachable: Vec<Vec<(f64, f64)>>,
    pub predictions: Vec<PredictedModes>,
    /// Draw ground-truth futures of the agents to predict (and the SDC).
    pub show_future: bool,
    /// Label agents with their track index (SVG only; PNG has no text).
    pub labels: bool,
}

impl Default for SceneOptions {
    fn default() -> Self {
        Self {
            center: None,
            radius_m: 60.0,
            size_px: 1000,
            focus_track: None,
            reachable: vec![],
            predictions: vec![],
            show_future: true,
            labels: true,
        }
    }
}

/// A display list with its view.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub shapes: Vec<Shape>,
    pub center: (f64, f64),
    pub radius_m: f64,
    pub size_px: u32,
    pub title: String,
}

impl Scene {
    /// Pixels per metre.
    pub fn scale(&self) -> f64 {
        self.size_px as f64 / (2.0 * self.radius_m)
    }
    /// World to pixel (y up in the world, down in the image).
    pub fn to_px(&self, p: (f64, f64)) -> (f32, f32) {
        let s = self.scale();
        let h = self.size_px as f64 / 2.0;
        (
            ((p.0 - self.center.0) * s + h) as f32,
            (h - (p.1 - self.center.1) * s) as f32,
        )
    }
}

fn xy(pts: &[MapPoint]) -> Vec<(f64, f64)> {
    pts.iter().map(|p| (p.x, p.y)).collect()
}

fn closed(mut v: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    if let Some(&f) = v.first() {
        v.push(f);
    }
    v
}

/// Oriented box corners of a state.
pub fn box_corners(x: f64, y: f64, heading: f64, length: f64, width: f64) -> Vec<(f64, f64)> {
    let (c, s) = (heading.cos(), heading.sin());
    let (hl, hw) = (length / 2.0, width / 2.0);
    [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)]
        .iter()
        .map(|&(a, b)| (x + a * c - b * s, y + a * s + b * c))
        .collect()
}

/// The picture of `scenario` at its current step.
pub fn build_scene(scenario: &Scenario, opts: &SceneOptions) -> Scene {
    let cur = scenario.current_time_index.max(0) as usize;
    let state_at = |ti: usize, t: usize| {
        scenario
            .tracks
            .get(ti)
            .and_then(|tr| tr.states.get(t))
            .filter(|s| s.valid)
    };
    let center = opts
        .center
        .or_else(|| {
            opts.focus_track
                .and_then(|t| state_at(t, cur))
                .map(|s| (s.center_x, s.center_y))
        })
        .or_else(|| {
            let sdc = scenario.sdc_track_index;
            if sdc >= 0 {
                state_at(sdc as usize, cur).map(|s| (s.center_x, s.center_y))
            } else {
                None
            }
        })
        .unwrap_or_else(|| map_center(scenario));
    let mut shapes = Vec::new();

    // map: areas first, then lines
    for f in &scenario.map_features {
        match &f.kind {
            Some(MapFeatureKind::Crosswalk { polygon }) => shapes.push(Shape::Polygon {
                pts: xy(polygon),
                fill: Some(style::CROSSWALK),
                stroke: Some((style::WHITE_LINE, 1.0)),
            }),
            Some(MapFeatureKind::SpeedBump { polygon }) => shapes.push(Shape::Polygon {
                pts: xy(polygon),
                fill: Some(style::SPEED_BUMP),
                stroke: None,
            }),
            Some(MapFeatureKind::Driveway { polygon }) => shapes.push(Shape::Polygon {
                pts: xy(polygon),
                fill: Some(style::DRIVEWAY),
                stroke: None,
            }),
            _ => {}
        }
    }
    for lane in &opts.reachable {
        shapes.push(Shape::Line {
            pts: lane.clone(),
            color: style::REACHABLE,
            width_px: 9.0,
            dash: Dash::Solid,
        });
    }
    for f in &scenario.map_features {
        match &f.kind {
            Some(MapFeatureKind::Lane(l)) => shapes.push(Shape::Line {
                pts: xy(&l.polyline),
                color: style::LANE_CENTER,
                width_px: 1.2,
                dash: Dash::Dotted,
            }),
            Some(MapFeatureKind::RoadLine {
                line_type,
                polyline,
            }) => {
                let (color, dashed) = style::road_line(*line_type);
                shapes.push(Shape::Line {
                    pts: xy(polyline),
                    color,
                    width_px: 1.5,
                    dash: if dashed { Dash::Dashed } else { Dash::Solid },
                })
            }
            Some(MapFeatureKind::RoadEdge { polyline, .. }) => shapes.push(Shape::Line {
                pts: xy(polyline),
                color: style::ROAD_EDGE,
                width_px: 2.0,
                dash: Dash::Solid,
            }),
            Some(MapFeatureKind::StopSign { position, .. }) => shapes.push(Shape::Circle {
                c: (position.x, position.y),
                r_px: 4.0,
                fill: style::STOP_SIGN,
            }),
            _ => {}
        }
    }
    if let Some(states) = scenario.dynamic_map_states.get(cur) {
        // stop points of signals: small squares coloured by state
        for ls in &states.lane_states {
            let color = signal_color(ls.state as i32);
            let (x, y) = (ls.stop_point.x, ls.stop_point.y);
            shapes.push(Shape::Polygon {
                pts: box_corners(x, y, 0.0, 1.6, 1.6),
                fill: Some(color),
                stroke: None,
            });
        }
    }

    let interest: Vec<usize> = scenario
        .tracks_to_predict
        .iter()
        .filter(|r| r.track_index >= 0)
        .map(|r| r.track_index as usize)
        .collect();
    let sdc = (scenario.sdc_track_index >= 0).then_some(scenario.sdc_track_index as usize);
    // futures (under the agents)
    if opts.show_future {
        for ti in interest.iter().copied().chain(sdc) {
            let Some(tr) = scenario.tracks.get(ti) else {
                continue;
            };
            let pts: Vec<(f64, f64)> = tr
                .states
                .iter()
                .skip(cur)
                .filter(|s| s.valid)
                .map(|s| (s.center_x, s.center_y))
                .collect();
            if pts.len() > 1 {
                shapes.push(Shape::Line {
                    pts,
                    color: style::GT_FUTURE,
                    width_px: 1.8,
                    dash: Dash::Dashed,
                });
            }
        }
    }
    // predictions: opacity by score relative to the best mode of that agent
    for p in &opts.predictions {
        let best = p.scores.iter().copied().fold(0.0f32, f32::max).max(1e-12);
        for (k, traj) in p.trajectories.iter().enumerate() {
            let sc = p.scores.get(k).copied().unwrap_or(0.0) / best;
            let mut pts = traj.clone();
            if let Some(s) = state_at(p.track_index, cur) {
                pts.insert(0, (s.center_x, s.center_y));
            }
            shapes.push(Shape::Line {
                pts: pts.clone(),
                color: style::PREDICTION.with_alpha(0.15 + 0.85 * sc),
                width_px: 2.5,
                dash: Dash::Solid,
            });
            if let Some(&end) = pts.last() {
                shapes.push(Shape::Circle {
                    c: end,
                    r_px: 3.5,
                    fill: style::PREDICTION.with_alpha(0.15 + 0.85 * sc),
                });
            }
        }
    }
    // agents: history then boxes
    for (ti, tr) in scenario.tracks.iter().enumerate() {
        let Some(s) = tr.states.get(cur).filter(|s| s.valid) else {
            continue;
        };
        let fill = if Some(ti) == sdc {
            style::SDC
        } else {
            style::agent_fill(tr.object_type)
        };
        let hist: Vec<(f64, f64)> = tr.states[..=cur]
            .iter()
            .filter(|s| s.valid)
            .map(|s| (s.center_x, s.center_y))
            .collect();
        if hist.len() > 1 {
            shapes.push(Shape::Line {
                pts: hist,
                color: fill.with_alpha(0.6),
                width_px: 2.5,
                dash: Dash::Solid,
            });
        }
        // pedestrians are drawn at least 1.2 m wide so they stay visible at street scale
        let min = if tr.object_type == crate::scenario::ObjectType::Pedestrian {
            1.2
        } else {
            0.5
        };
        let (l, w) = ((s.length as f64).max(min), (s.width as f64).max(min));
        let corners = box_corners(s.center_x, s.center_y, s.heading as f64, l, w);
        let outline = if interest.contains(&ti) || Some(ti) == opts.focus_track {
            (style::INTEREST_OUTLINE, 2.5)
        } else {
            (Rgba(30, 30, 30, 255), 0.8)
        };
        shapes.push(Shape::Polygon {
            pts: closed(corners),
            fill: Some(fill.with_alpha(0.85)),
            stroke: Some(outline),
        });
        // heading tick: from the centre to the front edge
        let (c, sn) = ((s.heading as f64).cos(), (s.heading as f64).sin());
        shapes.push(Shape::Line {
            pts: vec![
                (s.center_x, s.center_y),
                (s.center_x + c * l / 2.0, s.center_y + sn * l / 2.0),
            ],
            color: Rgba(255, 255, 255, 230),
            width_px: 1.5,
            dash: Dash::Solid,
        });
        if opts.labels
            && (interest.contains(&ti) || Some(ti) == sdc || Some(ti) == opts.focus_track)
        {
            shapes.push(Shape::Text {
                pos: (s.center_x + w, s.center_y + w),
                text: format!("{ti}"),
                size_px: 14.0,
                color: Rgba(20, 20, 20, 255),
            });
        }
    }
    Scene {
        shapes,
        center,
        radius_m: opts.radius_m,
        size_px: opts.size_px,
        title: format!("{} t={}", scenario.scenario_id, cur),
    }
}

fn signal_color(state: i32) -> Rgba {
    match state {
        1 | 4 | 7 => Rgba(220, 30, 30, 255),
        2 | 5 | 8 => Rgba(240, 200, 0, 255),
        3 | 6 => Rgba(30, 180, 60, 255),
        _ => Rgba(150, 150, 150, 255),
    }
}

fn map_center(s: &Scenario) -> (f64, f64) {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
    for f in &s.map_features {
        if let Some(MapFeatureKind::Lane(l)) = &f.kind {
            for p in &l.polyline {
                sx += p.x;
                sy += p.y;
                n += 1;
            }
        }
    }
    if n == 0 {
        (0.0, 0.0)
    } else {
        (sx / n as f64, sy / n as f64)
    }
}
