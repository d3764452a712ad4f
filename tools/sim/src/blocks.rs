//! Blocks: cubes with an AprilTag (tag36h11) on each vertical face, world objects the camera
//! sees, the lidar hits and the robot bumps into, and the arm carries.

use std::f64::consts::FRAC_PI_2;

use crate::world::Pose;

/// One block.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Block {
    /// Centre x, m (world).
    pub x: f64,
    /// Centre y, m (world).
    pub y: f64,
    /// Centre height above the floor, m (half the size when it rests on the floor).
    pub z: f64,
    /// Heading of one face's outward normal, rad.
    pub yaw: f64,
    /// Edge length, m.
    pub size_m: f64,
    /// The tag id on its four vertical faces.
    pub tag: u16,
    /// In the gripper (it moves with the arm; the lidar and the robot ignore it).
    pub held: bool,
}

/// The default block's edge, m (the MBot blocks).
pub use botlab_brain::arm::BLOCK_SIZE_M;

impl Block {
    /// A block of the default size on the floor.
    pub fn on_floor(x: f64, y: f64, yaw: f64, tag: u16) -> Self {
        Self {
            x,
            y,
            z: BLOCK_SIZE_M / 2.0,
            yaw,
            size_m: BLOCK_SIZE_M,
            tag,
            held: false,
        }
    }

    /// The point (x, y) in the block's own frame (x along the yaw).
    fn local(&self, x: f64, y: f64) -> (f64, f64) {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (x - self.x, y - self.y);
        (c * dx + s * dy, -s * dx + c * dy)
    }

    /// Whether the block stands on the floor where the lidar and the robot meet it (not
    /// held; its top above a beam's height is not asked).
    pub fn is_obstacle(&self) -> bool {
        !self.held && self.z - self.size_m / 2.0 < 0.05
    }

    /// Whether a disc of radius `r` at (x, y) overlaps the block's footprint.
    pub fn overlaps_disc(&self, x: f64, y: f64, r: f64) -> bool {
        let (lx, ly) = self.local(x, y);
        let h = self.size_m / 2.0;
        let nx = lx.clamp(-h, h);
        let ny = ly.clamp(-h, h);
        (lx - nx).powi(2) + (ly - ny).powi(2) < r * r
    }

    /// Distance along a ray from (x, y) at `angle` to the block's footprint, if it hits
    /// (slab test in the block's frame).
    pub fn raycast(&self, x: f64, y: f64, angle: f64) -> Option<f64> {
        let (lx, ly) = self.local(x, y);
        let a = angle - self.yaw;
        let (dy, dx) = a.sin_cos();
        let h = self.size_m / 2.0;
        let mut t0 = 0.0f64;
        let mut t1 = f64::INFINITY;
        for (p, d) in [(lx, dx), (ly, dy)] {
            if d.abs() < 1e-12 {
                if p.abs() > h {
                    return None;
                }
                continue;
            }
            let (mut a, mut b) = ((-h - p) / d, (h - p) / d);
            if a > b {
                std::mem::swap(&mut a, &mut b);
            }
            t0 = t0.max(a);
            t1 = t1.min(b);
            if t0 > t1 {
                return None;
            }
        }
        Some(t0)
    }

    /// The face whose normal points most nearly along `heading` (world), as the heading
    /// of that normal: a robot facing the block squarely faces along its reverse.
    pub fn face_towards(&self, heading: f64) -> f64 {
        let k = ((heading - self.yaw) / FRAC_PI_2).round();
        botlab_brain::geometry::wrap(self.yaw + k * FRAC_PI_2)
    }

    /// The block's pose on the floor plane.
    pub fn pose(&self) -> Pose {
        Pose::new(self.x, self.y, self.yaw)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rays_and_discs_meet_the_footprint() {
        let b = Block::on_floor(1.0, 0.0, 0.3, 0);
        let d = b.raycast(0.0, 0.0, 0.0).unwrap();
        assert!(d > 0.97 && d < 0.99, "{d}");
        assert!(b.raycast(0.0, 0.0, 0.5).is_none());
        assert!(b.raycast(0.0, 0.0, std::f64::consts::PI).is_none());
        assert!(b.overlaps_disc(0.9, 0.0, 0.09));
        assert!(!b.overlaps_disc(0.8, 0.0, 0.1));
        let mut held = b;
        held.held = true;
        assert!(b.is_obstacle() && !held.is_obstacle());
    }
}
