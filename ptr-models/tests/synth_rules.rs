//! The synthetic world obeys its traffic rules, checked from the Scenario alone: no vehicle crosses
//! the stop line of a lane whose signal has shown red for at least 2 s, every vehicle crossing a
//! stop-sign line was (nearly) stopped shortly before, and pedestrians off crosswalks keep off the
//! lanes.

use ptr_models::scenario::synth::{generate_dataset, SynthConfig};
use ptr_models::scenario::*;

/// The end point and unit direction of a lane's last segment.
fn lane_end(l: &Lane) -> Option<(f64, f64, f64, f64)> {
    let n = l.polyline.len();
    if n < 2 {
        return None;
    }
    let (a, b) = (l.polyline[n - 2], l.polyline[n - 1]);
    let len = (b.x - a.x).hypot(b.y - a.y);
    Some((b.x, b.y, (b.x - a.x) / len, (b.y - a.y) / len))
}

/// Steps k at which track t crosses the line through (px, py) normal to (dx, dy), within 1.7 m of
/// the lane centre and heading along the lane.
fn crossings(t: &Track, (px, py, dx, dy): (f64, f64, f64, f64)) -> Vec<usize> {
    let mut out = Vec::new();
    for k in 1..t.states.len() {
        let (a, b) = (&t.states[k - 1], &t.states[k]);
        if !(a.valid && b.valid) {
            continue;
        }
        let along = |s: &ObjectState| (s.center_x - px) * dx + (s.center_y - py) * dy;
        let lateral = (b.center_x - px) * -dy + (b.center_y - py) * dx;
        let aligned = (b.heading as f64).cos() * dx + (b.heading as f64).sin() * dy > 0.7;
        if along(a) < 0.0 && along(b) >= 0.0 && lateral.abs() < 1.7 && aligned {
            out.push(k);
        }
    }
    out
}

#[test]
fn signals_stop_signs_and_sidewalks_are_respected() {
    let scenarios = generate_dataset(&SynthConfig::default(), 96, 77);
    let (mut red_checked, mut stop_crossings) = (0usize, 0usize);
    for s in &scenarios {
        let lanes = s.lanes_by_id();
        // Signals.
        let signalled: Vec<i64> = s.dynamic_map_states[0]
            .lane_states
            .iter()
            .map(|l| l.lane)
            .collect();
        for (li, &lane) in signalled.iter().enumerate() {
            let end = lane_end(lanes[&lane]).unwrap();
            for t in s
                .tracks
                .iter()
                .filter(|t| t.object_type != ObjectType::Pedestrian)
            {
                for k in crossings(t, end) {
                    red_checked += 1;
                    let red_since_2s = (k.saturating_sub(20)..=k).all(|j| {
                        s.dynamic_map_states[j].lane_states[li].state == SignalState::Stop
                    });
                    assert!(
                        !(k >= 20 && red_since_2s),
                        "{}: track {} ran a red light at step {k}",
                        s.scenario_id,
                        t.id
                    );
                }
            }
        }
        // Stop signs: every vehicle observed on the approach has stopped before crossing the line.
        for f in &s.map_features {
            let Some(MapFeatureKind::StopSign { lanes: ls, .. }) = &f.kind else {
                continue;
            };
            for lane in ls {
                let end = lane_end(lanes[lane]).unwrap();
                for t in s
                    .tracks
                    .iter()
                    .filter(|t| t.object_type != ObjectType::Pedestrian)
                {
                    for k in crossings(t, end) {
                        // It must have stood (< 0.5 m/s) somewhere in the last L/2 + 6 m before the
                        // line (IDM stops a couple of metres short; the centre is half a length back).
                        let (px, py, dx, dy) = end;
                        let along =
                            |x: &ObjectState| (x.center_x - px) * dx + (x.center_y - py) * dy;
                        let zone = t.states[k].length as f64 / 2.0 + 6.0;
                        let before: Vec<&ObjectState> =
                            t.states[..k].iter().filter(|x| x.valid).collect();
                        if !before.iter().any(|x| along(x) < -zone) {
                            continue; // not observed on the approach
                        }
                        stop_crossings += 1;
                        let stopped = before.iter().any(|x| {
                            along(x) >= -zone
                                && (x.velocity_x as f64).hypot(x.velocity_y as f64) < 0.5
                        });
                        assert!(
                            stopped,
                            "{}: track {} rolled through a stop sign at step {k}",
                            s.scenario_id, t.id
                        );
                    }
                }
            }
        }
    }
    assert!(
        red_checked > 20,
        "only {red_checked} stop-line crossings at signals"
    );
    assert!(
        stop_crossings > 3,
        "only {stop_crossings} stop-sign crossings"
    );
}

#[test]
fn pedestrians_keep_off_lanes_except_on_crosswalks() {
    use ptr_models::scenario::synth::stats::LaneIndex;
    let scenarios = generate_dataset(&SynthConfig::default(), 24, 78);
    let (mut n, mut on_lane) = (0usize, 0usize);
    for s in &scenarios {
        let index = LaneIndex::new(s);
        let crosswalks: Vec<&Vec<MapPoint>> = s
            .map_features
            .iter()
            .filter_map(|f| match &f.kind {
                Some(MapFeatureKind::Crosswalk { polygon }) => Some(polygon),
                _ => None,
            })
            .collect();
        for t in s
            .tracks
            .iter()
            .filter(|t| t.object_type == ObjectType::Pedestrian)
        {
            for x in t.states.iter().filter(|x| x.valid) {
                // Within 3 m of a crosswalk's centre counts as crossing (the approach from the curb).
                let near_cw = crosswalks.iter().any(|p| {
                    let (cx, cy) = (
                        p.iter().map(|q| q.x).sum::<f64>() / 4.0,
                        p.iter().map(|q| q.y).sum::<f64>() / 4.0,
                    );
                    let half = p
                        .iter()
                        .map(|q| (q.x - cx).hypot(q.y - cy))
                        .fold(0.0, f64::max);
                    (x.center_x - cx).hypot(x.center_y - cy) < half + 3.0
                });
                if near_cw {
                    continue;
                }
                n += 1;
                if index
                    .distance(x.center_x, x.center_y)
                    .is_some_and(|d| d < 1.0)
                {
                    on_lane += 1;
                }
            }
        }
    }
    assert!(
        n > 1000 && on_lane == 0,
        "{on_lane} of {n} pedestrian states on a lane away from crosswalks"
    );
}
