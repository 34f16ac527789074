//! What the window shows: its tabs, the camera a picture is seen from, and how points are
//! coloured.

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tab {
    Frames,
    Field,
    Points,
    Action,
    BeforeAfter,
    Instances,
    Eval,
}

impl Tab {
    pub const ALL: [Tab; 7] = [
        Tab::Frames,
        Tab::Field,
        Tab::Points,
        Tab::Action,
        Tab::BeforeAfter,
        Tab::Instances,
        Tab::Eval,
    ];

    pub fn name(&self) -> &'static str {
        match self {
            Tab::Frames => "frames",
            Tab::Field => "field",
            Tab::Points => "points",
            Tab::Action => "action",
            Tab::BeforeAfter => "before / after",
            Tab::Instances => "instances",
            Tab::Eval => "eval",
        }
    }

    pub fn parse(s: &str) -> Option<Tab> {
        Tab::ALL
            .into_iter()
            .find(|t| t.name().split(' ').next() == Some(s))
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CameraChoice {
    Frame(usize),
    Orbit {
        azimuth: f32,
        elevation: f32,
        radius: f32,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointColour {
    Node,
    Level,
    Visibility,
}
