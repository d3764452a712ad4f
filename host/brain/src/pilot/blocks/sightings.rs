//! The blocks the pilot knows: each frame's tags placed on the map where the robot was
//! when the frame was taken, one block per tag id, its faces' heading smoothed over the
//! sightings by how well each was seen.

use super::BlockPilot;
use crate::arm::TagSighting;
use crate::geometry::{wrap, Pose};
use crate::pilot::PilotInput;

/// A block as the pilot knows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KnownBlock {
    /// Tag id.
    pub id: u16,
    /// Centre in the map, m.
    pub x: f64,
    /// Centre in the map, m.
    pub y: f64,
    /// The heading of the face it was last seen by (its outward normal), map frame, rad.
    pub face_rad: f64,
    /// Delivered to the drop zone.
    pub delivered: bool,
    /// Grasps tried.
    pub attempts: u32,
    /// Given up on.
    pub failed: bool,
}

/// Control periods of poses kept to place a frame's tags (2 s at 20 Hz: a frame is never
/// that late).
const POSES_KEPT: usize = 40;

/// A sighting moves a block's faces' heading only when the face is seen within this of
/// square (rad) ...
const FACING_MAX_RAD: f64 = 1.0;

/// ... and from nearer than this, m (a monocular pose's rotation is poor at a slant and far
/// off).
const FACING_RANGE_M: f64 = 1.5;

/// A sighting from this near (m), square on, moves the heading by [`FACING_WEIGHT`]; one
/// farther off by less, in proportion.
const FACING_NEAR_M: f64 = 0.35;

/// ... its share of the new heading.
const FACING_WEIGHT: f64 = 0.8;

/// The centre of the block a tag is on, in the robot frame: half an edge behind the face.
pub(super) fn block_centre(s: &TagSighting, half_edge_m: f64) -> (f64, f64) {
    let [px, py, _] = s.position_m;
    (
        px - half_edge_m * s.normal_rad.cos(),
        py - half_edge_m * s.normal_rad.sin(),
    )
}

/// Of the faces a quarter turn apart from `face`, the one whose heading is nearest `towards`.
pub(super) fn face_near(face: f64, towards: f64) -> f64 {
    let k = ((towards - face) / std::f64::consts::FRAC_PI_2).round();
    wrap(face + k * std::f64::consts::FRAC_PI_2)
}

impl BlockPilot {
    /// The pose at `t_us`, between the control periods around it (the newest if later).
    fn pose_at(&self, t_us: u64, now: &Pose) -> Pose {
        let mut before: Option<&(u64, Pose)> = None;
        for p in &self.poses {
            if p.0 >= t_us {
                return match before {
                    Some(b) if p.0 > b.0 => {
                        b.1.lerp(&p.1, (t_us - b.0) as f64 / (p.0 - b.0) as f64)
                    }
                    _ => p.1,
                };
            }
            before = Some(p);
        }
        *now
    }

    /// Blocks into the map from a new frame's sightings (a held block is ignored).
    pub(super) fn update_blocks(&mut self, input: &PilotInput, held: Option<u16>) {
        self.poses.push_back((input.now_us, input.pose));
        while self.poses.len() > POSES_KEPT {
            self.poses.pop_front();
        }
        let Some(t) = input.tags.first().map(|t| t.t_us) else {
            return;
        };
        if t == self.last_tag_us {
            return;
        }
        self.last_tag_us = t;
        let half = self.config.block_size_m / 2.0;
        for s in input.tags {
            if Some(s.id) == held {
                continue;
            }
            let [px, py, _] = s.position_m;
            let (cx, cy) = block_centre(s, half);
            let c = self
                .pose_at(s.t_us, &input.pose)
                .compose(&Pose::new(cx, cy, s.normal_rad));
            let e = self.blocks.entry(s.id).or_insert(KnownBlock {
                id: s.id,
                x: c.x,
                y: c.y,
                face_rad: c.theta,
                delivered: false,
                attempts: 0,
                failed: false,
            });
            if e.delivered {
                continue;
            }
            e.x = c.x;
            e.y = c.y;
            // The faces' heading, smoothed over sightings on the circle of four times the
            // angle (a cube's faces repeat every quarter turn), each weighted by how well it
            // was seen. A near, square view nearly replaces what was known.
            let facing = wrap(s.normal_rad - std::f64::consts::PI).abs();
            let range = px.hypot(py);
            if facing < FACING_MAX_RAD && range < FACING_RANGE_M {
                let w = (FACING_NEAR_M / range.max(0.1)).min(1.0)
                    * facing.cos().powi(2)
                    * FACING_WEIGHT;
                let (q0, q1) = ((4.0 * e.face_rad).cos(), (4.0 * e.face_rad).sin());
                let (n0, n1) = ((4.0 * c.theta).cos(), (4.0 * c.theta).sin());
                let mean = ((1.0 - w) * q1 + w * n1).atan2((1.0 - w) * q0 + w * n0) / 4.0;
                // The representative nearest the face just seen.
                e.face_rad = face_near(mean, c.theta);
            }
        }
    }

    /// The nearest block not delivered, given up or already in the zone.
    pub(super) fn next_block(&self, pose: &Pose) -> Option<u16> {
        let z = &self.config.drop_zone;
        self.blocks
            .values()
            .filter(|b| !b.delivered && !b.failed && !z.contains(b.x, b.y))
            .min_by(|a, b| {
                let da = (a.x - pose.x).hypot(a.y - pose.y);
                let db = (b.x - pose.x).hypot(b.y - pose.y);
                da.total_cmp(&db)
            })
            .map(|b| b.id)
    }
}
