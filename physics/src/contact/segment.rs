//! The foot segments that carry contact spheres.

/// A foot segment that carries contact spheres (OpenSim's `calcn` and `toes` bodies).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Segment {
    Hindfoot,
    Toes,
}

impl Segment {
    pub const ALL: [Segment; 2] = [Segment::Hindfoot, Segment::Toes];

    pub fn name(self) -> &'static str {
        match self {
            Segment::Hindfoot => "hindfoot",
            Segment::Toes => "toes",
        }
    }
}
