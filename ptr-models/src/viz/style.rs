//! Colours and line widths of the pictures (white background, as in the paper's figures).

use crate::scenario::{ObjectType, RoadLineType};

/// RGBA, 0-255.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rgba(pub u8, pub u8, pub u8, pub u8);

impl Rgba {
    pub fn with_alpha(self, a: f32) -> Self {
        Rgba(
            self.0,
            self.1,
            self.2,
            (a.clamp(0.0, 1.0) * 255.0).round() as u8,
        )
    }
    pub fn hex(self) -> String {
        format!("#{:02x}{:02x}{:02x}", self.0, self.1, self.2)
    }
    pub fn opacity(self) -> f32 {
        self.3 as f32 / 255.0
    }
}

pub const BACKGROUND: Rgba = Rgba(255, 255, 255, 255);
pub const LANE_CENTER: Rgba = Rgba(170, 170, 170, 255);
pub const ROAD_EDGE: Rgba = Rgba(20, 20, 20, 255);
pub const WHITE_LINE: Rgba = Rgba(120, 120, 120, 255);
pub const YELLOW_LINE: Rgba = Rgba(225, 180, 0, 255);
pub const CROSSWALK: Rgba = Rgba(200, 200, 215, 160);
pub const SPEED_BUMP: Rgba = Rgba(240, 160, 60, 140);
pub const DRIVEWAY: Rgba = Rgba(220, 220, 200, 120);
pub const STOP_SIGN: Rgba = Rgba(210, 30, 30, 255);
pub const REACHABLE: Rgba = Rgba(40, 180, 90, 110);
pub const GT_FUTURE: Rgba = Rgba(60, 60, 60, 255);
pub const PREDICTION: Rgba = Rgba(30, 90, 230, 255);
pub const SDC: Rgba = Rgba(220, 40, 40, 255);
pub const INTEREST_OUTLINE: Rgba = Rgba(235, 60, 160, 255);

pub fn agent_fill(t: ObjectType) -> Rgba {
    match t {
        ObjectType::Vehicle => Rgba(70, 130, 210, 255),
        ObjectType::Pedestrian => Rgba(240, 150, 30, 255),
        ObjectType::Cyclist => Rgba(140, 70, 200, 255),
        _ => Rgba(130, 130, 130, 255),
    }
}

/// Colour and dashing of a road line type.
pub fn road_line(t: RoadLineType) -> (Rgba, bool) {
    use RoadLineType::*;
    match t {
        BrokenSingleWhite => (WHITE_LINE, true),
        SolidSingleWhite | SolidDoubleWhite => (WHITE_LINE, false),
        BrokenSingleYellow | BrokenDoubleYellow => (YELLOW_LINE, true),
        SolidSingleYellow | SolidDoubleYellow | PassingDoubleYellow => (YELLOW_LINE, false),
        Unknown => (WHITE_LINE, true),
    }
}
