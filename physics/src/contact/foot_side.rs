//! Right or left foot: one sphere set for both.
//!
//! The presets and custom spheres are given in the right foot's segment frames (x anterior,
//! y up, z to the subject's right, i.e. lateral). In a ground frame whose lateral axis points
//! to the subject's right (OpenSim: X forward, Y up, Z right), the left foot's segment frames
//! are the right foot's mirrored across the sagittal (x–y) plane, so its spheres are the
//! right foot's with z negated: medial stays medial, lateral stays lateral. This is how
//! OpenSim's models place the left spheres (`calcn_l` = `calcn_r` with z → −z).
use super::Sphere;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FootSide {
    #[default]
    Right,
    Left,
}

impl FootSide {
    /// The right-foot spheres placed on this side's segments.
    pub fn place(self, spheres: Vec<Sphere>) -> Vec<Sphere> {
        match self {
            FootSide::Right => spheres,
            FootSide::Left => spheres.into_iter().map(|s| s.mirrored()).collect(),
        }
    }
}

impl Sphere {
    /// The same sphere on the mirrored (other) foot: centre z negated.
    pub fn mirrored(&self) -> Sphere {
        let mut s = self.clone();
        s.center.z = -s.center.z;
        s
    }
}

#[cfg(test)]
mod tests {
    use super::super::{sphere_preset, PRESET_NAMES};
    use super::*;

    #[test]
    fn left_spheres_are_the_right_ones_with_z_negated() {
        for name in PRESET_NAMES {
            let right = sphere_preset(name).unwrap();
            let left = FootSide::Left.place(right.clone());
            assert_eq!(FootSide::Right.place(right.clone()), right);
            for (r, l) in right.iter().zip(&left) {
                assert_eq!((l.center.x, l.center.y, l.center.z), (r.center.x, r.center.y, -r.center.z));
                assert_eq!((l.radius, l.segment, &l.name), (r.radius, r.segment, &r.name));
            }
        }
    }
}
