//! The last stretch to a block: which face to take it by, the approach pose behind it, and
//! the docking from there, either straight onto the face's normal by the latest frame
//! ([`ApproachMode::Direct`]) or by the report's visual servoing, in small stopped steps
//! ([`ApproachMode::VisualServo`]).

use super::sightings::face_near;
use super::{ApproachMode, BlockPilot, BlockState, KnownBlock, ServoStep};
use crate::arm::Gripper;
use crate::geometry::{wrap, Pose};
use crate::map::OccupancyGrid;
use crate::pilot::{Command, PilotInput};

/// A grasp pose has room when the robot's centre there is this far from every wall, m (the
/// block's own cells are 0.19 m from it, so they do not count).
const GRASP_ROOM_M: f64 = 0.12;

/// ... and its approach pose this far, room to turn, m.
const APPROACH_ROOM_M: f64 = 0.17;

/// The way in to a face, from its approach pose to the block, must cross no wall on the map;
/// it is checked from this far out from the block's centre (nearer, the block's own cells),
/// every [`WAY_SAMPLE_M`], m.
const WAY_FROM_BLOCK_M: f64 = 0.08;

/// See [`WAY_FROM_BLOCK_M`].
const WAY_SAMPLE_M: f64 = 0.01;

/// Each face as estimated, then turned a little either way (the estimate may be a few
/// degrees off; the docking turns onto the face as seen from close by), rad.
const FACE_TURNS_RAD: [f64; 7] = [0.0, 0.1, -0.1, 0.2, -0.2, 0.3, -0.3];

impl BlockPilot {
    /// Docking on block `id` from its approach pose, up to the grasp pose.
    pub(super) fn align(&mut self, input: &PilotInput, id: u16) -> Command {
        let (now, pose) = (input.now_us, input.pose);
        let t = self.config.tuning;
        let Some(b) = self.blocks.get(&id).copied() else {
            self.set(now, BlockState::Done);
            return Command::Stop;
        };
        // Stopped for a first fresh look, then onto the face's normal.
        if self.elapsed_s(now) < self.config.dwell_s * t.align_first_look_share {
            return Command::Stop;
        }
        if self.config.approach == ApproachMode::VisualServo {
            return self.servo_step(now, id, &b, &pose, input);
        }
        // The face is chosen once per docking, so the goal does not jump to the next face as
        // the robot swings round; its position follows each new frame.
        let face = *self
            .face_lock
            .get_or_insert_with(|| face_near(b.face_rad, (pose.y - b.y).atan2(pose.x - b.x)));
        let goal = self.grasp_pose_facing(&b, face);
        self.target = Some(goal);
        let g = pose.between(&goal);
        let (sn, cs) = g.theta.sin_cos();
        let (along, lateral) = (g.x * cs + g.y * sn, g.x * sn - g.y * cs);
        if let BlockState::Align {
            looked: looked @ false,
            ..
        } = &mut self.state
        {
            // The first look from the approach pose: a line that moved since the approach
            // was planned (a first sighting from afar, at a slant) is approached afresh
            // rather than steered onto.
            *looked = true;
            if (lateral.abs() > t.realign_lateral_m || along < t.realign_min_along_m)
                && self.reapproaches < t.max_reapproaches
            {
                self.reapproaches += 1;
                self.start_approach(now, id, &pose, input.map);
                return Command::Stop;
            }
        }
        if along.abs() < t.side_exit_along_m
            && lateral.abs() > t.side_exit_lateral_m
            && self.elapsed_s(now) > t.side_exit_after_s
        {
            // Beside the line with no room left to steer onto it: the arm's yaw may still
            // reach (confirm says), else it backs off and docks again.
            self.seen.clear();
            self.set(now, BlockState::Confirm(id));
            return Command::Stop;
        }
        match Self::dock(&goal, &pose, t.dock_speed_m_s, t.dock_tolerance_m) {
            Some(c) if self.elapsed_s(now) < t.dock_timeout_s => c,
            _ => {
                self.seen.clear();
                self.set(now, BlockState::Confirm(id));
                Command::Stop
            }
        }
    }

    /// Drives straight onto the line through `goal` along its heading and up to it; `None`
    /// once there (within the tolerance along it, four times that across, twelve times it
    /// in heading).
    pub(super) fn dock(goal: &Pose, pose: &Pose, max_v: f64, tolerance_m: f64) -> Option<Command> {
        let g = pose.between(goal);
        // Far off the goal's heading: turn on the spot first, the short way.
        if g.theta.abs() > 0.35 && g.x.hypot(g.y) > 0.02 {
            return Some(Command::drive((0.0, (2.5 * g.theta).clamp(-1.5, 1.5))));
        }
        let (s, c) = g.theta.sin_cos();
        let along = g.x * c + g.y * s;
        let lateral = g.x * s - g.y * c;
        let tol = tolerance_m;
        if along.abs() < tol && lateral.abs() < 4.0 * tol && g.theta.abs() < 12.0 * tol {
            return None;
        }
        // Proportional to the distance left, but no slower than 2 cm/s until there.
        let v = (3.0 * along).clamp(-0.06, max_v);
        let v = if along.abs() >= tol && v.abs() < 0.02 {
            0.02 * along.signum()
        } else {
            v
        };
        let w = (2.0 * g.theta - 10.0 * lateral * v.signum()).clamp(-1.0, 1.0);
        Some(Command::drive((v, w)))
    }

    /// The servo fields of the current [`BlockState::Align`].
    fn servo(&mut self) -> Option<(&mut u32, &mut Option<ServoStep>)> {
        match &mut self.state {
            BlockState::Align {
                servo_steps,
                servo_goal,
                ..
            } => Some((servo_steps, servo_goal)),
            _ => None,
        }
    }

    /// Starts a visual-servoing step from `pose`: (turn rad, move m).
    fn start_servo_step(&mut self, now: u64, pose: &Pose, step: (f64, f64)) {
        if let Some((_, goal)) = self.servo() {
            *goal = Some((*pose, step));
        }
        self.since_us = now;
    }

    /// One step of the report's visual servoing towards block `id`: each step starts
    /// stopped, with a frame taken after the stop; a turn while the tag's bearing is off,
    /// else a move while the block is farther than the reach; then confirm.
    fn servo_step(
        &mut self,
        now: u64,
        id: u16,
        b: &KnownBlock,
        pose: &Pose,
        input: &PilotInput,
    ) -> Command {
        let t = self.config.tuning;
        let (steps, under_way) = match self.state {
            BlockState::Align {
                servo_steps,
                servo_goal,
                ..
            } => (servo_steps, servo_goal),
            _ => return Command::Stop,
        };
        if let Some((from, goal)) = under_way {
            // A step under way: until the pose has moved by it.
            let turned = wrap(pose.theta - from.theta).abs();
            let moved = from.distance(pose);
            let (turn, dist) = goal;
            let done = if turn != 0.0 {
                turned >= turn.abs() - 0.005
            } else {
                moved >= dist - 0.002
            };
            if !done && self.elapsed_s(now) < t.servo_step_timeout_s {
                // Slowing into the end of the step, so it stops where it was meant to.
                return if turn != 0.0 {
                    let left = turn.abs() - turned;
                    Command::drive((0.0, (3.0 * left).clamp(0.15, 1.0) * turn.signum()))
                } else {
                    Command::drive(((2.0 * (dist - moved)).clamp(0.02, 0.08), 0.0))
                };
            }
            if let Some((n, goal)) = self.servo() {
                *n += 1;
                *goal = None;
            }
            self.since_us = now;
            return Command::Stop;
        }
        let mut steps = steps;
        if steps == 0 {
            // First face the block where the map has it (the approach leg ends without
            // turning), so its tag is in view.
            let bearing = wrap((b.y - pose.y).atan2(b.x - pose.x) - pose.theta);
            steps = 1;
            if let Some((n, _)) = self.servo() {
                *n = 1;
            }
            if bearing.abs() > t.servo_face_first_rad {
                self.start_servo_step(now, pose, (bearing, 0.0));
                return Command::Stop;
            }
        }
        // Stopped: wait for a frame taken after the stop.
        let fresh = input
            .tags
            .iter()
            .find(|s| s.id == id && s.t_us >= self.since_us + t.servo_frame_delay_us);
        let Some(s) = fresh else {
            if self.elapsed_s(now) > t.servo_lost_s || steps > t.servo_max_steps {
                self.seen.clear();
                self.set(now, BlockState::Confirm(id));
            }
            return Command::Stop;
        };
        let c = &self.config;
        let [px, py, _] = s.position_m;
        let bearing = py.atan2(px - c.mount.arm_in_robot_m[0]);
        let reach = px - c.mount.arm_in_robot_m[0] + c.block_size_m / 2.0;
        let reach_m = c.reach_m;
        if steps > t.servo_max_steps {
            self.seen.clear();
            self.set(now, BlockState::Confirm(id));
        } else if bearing.abs() > t.servo_bearing_rad {
            let turn = t.servo_turn_rad.min(bearing.abs()) * bearing.signum();
            self.start_servo_step(now, pose, (turn, 0.0));
        } else if reach > reach_m + t.servo_reach_slack_m {
            self.start_servo_step(now, pose, (0.0, t.servo_move_m.min(reach - reach_m)));
        } else {
            self.seen.clear();
            self.set(now, BlockState::Confirm(id));
        }
        Command::Stop
    }

    /// The grasp pose for a block: facing its face (the one whose normal is nearest to
    /// `towards`, a heading in the map), the block `reach_m` ahead of the arm's base.
    fn grasp_pose_facing(&self, b: &KnownBlock, towards: f64) -> Pose {
        self.grasp_pose_facing_exactly(b, face_near(b.face_rad, towards))
    }

    /// The grasp pose with the block along `face` (a heading from the block), `reach_m`
    /// ahead of the arm's base.
    pub(super) fn grasp_pose_facing_exactly(&self, b: &KnownBlock, face: f64) -> Pose {
        let back = self.config.grasp_reach_m();
        Pose::new(
            b.x + back * face.cos(),
            b.y + back * face.sin(),
            wrap(face + std::f64::consts::PI),
        )
    }

    /// The face to grasp a block by: of its four, the one most nearly facing the robot whose
    /// grasp pose has room for the robot's body and whose approach pose room to turn, on the
    /// map as it is (unknown counts as blocked); the nearest to facing if none has.
    pub(super) fn choose_face(
        &self,
        b: &KnownBlock,
        pose: &Pose,
        map: Option<&OccupancyGrid>,
    ) -> f64 {
        use crate::planning::distance::{DistanceConfig, ObstacleDistanceGrid, UnknownCells};
        let to_robot = (pose.y - b.y).atan2(pose.x - b.x);
        let mut faces: Vec<f64> = (0..4)
            .map(|k| wrap(b.face_rad + f64::from(k) * std::f64::consts::FRAC_PI_2))
            .collect();
        faces.sort_by(|x, y| {
            wrap(x - to_robot)
                .abs()
                .total_cmp(&wrap(y - to_robot).abs())
        });
        let Some(map) = map else { return faces[0] };
        let dist = ObstacleDistanceGrid::new(
            map,
            DistanceConfig {
                robot_radius_m: 0.0,
                unknown: UnknownCells::Obstacle,
            },
        );
        let clear = |x: f64, y: f64| f64::from(dist.distance_m(map.world_to_cell(x, y)));
        // With no face roomy enough, the one with the most room (as a share of what it needs).
        let mut roomiest = (f64::NEG_INFINITY, faces[0]);
        // Faces found out of reach go last.
        let refused = |f: f64| self.refused_faces.iter().any(|r| wrap(r - f).abs() < 0.4);
        faces.sort_by_key(|&f| refused(f));
        for f in faces.iter().copied() {
            for turn in FACE_TURNS_RAD {
                let g = self.grasp_pose_facing_exactly(b, wrap(f + turn));
                let back = self.config.standoff_m;
                let (ax, ay) = (g.x - back * g.theta.cos(), g.y - back * g.theta.sin());
                let room = (clear(g.x, g.y) / GRASP_ROOM_M).min(clear(ax, ay) / APPROACH_ROOM_M);
                // A grasp pose with room beyond a wall the block stands against (the next
                // room's floor) is no way in: it ranks below every face that is one.
                let room = if crosses_wall(map, (b.x, b.y), (ax, ay)) {
                    room.min(1.0) - 2.0
                } else {
                    room
                };
                if room >= 1.0 {
                    return wrap(f + turn);
                }
                if room > roomiest.0 {
                    roomiest = (room, wrap(f + turn));
                }
            }
        }
        roomiest.1
    }

    /// The leg to block `id`'s approach pose, `standoff_m` behind the grasp pose of its
    /// chosen face.
    pub(super) fn start_approach(
        &mut self,
        now: u64,
        id: u16,
        pose: &Pose,
        map: Option<&OccupancyGrid>,
    ) {
        let Some(b) = self.blocks.get(&id).copied() else {
            return;
        };
        // However it came back to this block (lost from view, out of reach, a contact),
        // only so many approaches before it is given up.
        self.approaches = match self.approaches {
            (last, n) if last == id => (id, n + 1),
            _ => (id, 1),
        };
        if self.approaches.1 > self.config.tuning.max_approaches {
            self.approaches = (id, 0);
            self.give_up(now, id, pose, map);
            return;
        }
        let face = self.choose_face(&b, pose, map);
        let g = self.grasp_pose_facing_exactly(&b, face);
        let back = self.config.standoff_m;
        let approach = Pose::new(
            g.x - back * g.theta.cos(),
            g.y - back * g.theta.sin(),
            g.theta,
        );
        self.arm_cmd = self.stowed(Gripper::Open);
        self.go(approach);
        self.set(now, BlockState::Approach(id));
        self.face_lock = Some(face);
    }
}

/// Whether the straight way from `from` (a block's centre, the first
/// [`WAY_FROM_BLOCK_M`] left out) to `to` passes an occupied cell of `map`.
fn crosses_wall(map: &OccupancyGrid, from: (f64, f64), to: (f64, f64)) -> bool {
    let (dx, dy) = (to.0 - from.0, to.1 - from.1);
    let len = dx.hypot(dy);
    if len <= WAY_FROM_BLOCK_M {
        return false;
    }
    let n = ((len - WAY_FROM_BLOCK_M) / WAY_SAMPLE_M).ceil() as usize;
    (0..=n).any(|k| {
        let d = (WAY_FROM_BLOCK_M + k as f64 * WAY_SAMPLE_M).min(len) / len;
        map.get(map.world_to_cell(from.0 + d * dx, from.1 + d * dy)) > 0
    })
}

#[cfg(test)]
mod tests {
    use super::super::BlockTaskConfig;
    use super::*;
    use crate::explore::pockets::tests::dead_end;

    /// Two 1 m rooms split by a wall one 2.5 cm cell thick, a block in the west room 3 cm
    /// from the wall and the robot in the east room: the east face's grasp pose has room
    /// (the east room's floor), but its way in goes through the wall.
    #[test]
    fn a_face_whose_way_in_crosses_a_wall_is_not_taken() {
        let p = BlockPilot::new(BlockTaskConfig::default());
        let mut g = OccupancyGrid::new(100, 60, 0.025, -0.25, -0.25);
        for cy in 0..60 {
            for cx in 0..100 {
                let (x, y) = g.cell_center((cx, cy));
                let outer = !(0.0..2.0).contains(&x) || !(0.0..1.0).contains(&y);
                let wall = (1.0..1.025).contains(&x);
                g.set((cx, cy), if outer || wall { 100 } else { -100 });
            }
        }
        let b = KnownBlock {
            id: 1,
            x: 1.0125 - 0.07,
            y: 0.5,
            face_rad: 0.0,
            delivered: false,
            attempts: 0,
            failed: false,
        };
        let f = p.choose_face(&b, &Pose::new(1.6, 0.5, std::f64::consts::PI), Some(&g));
        assert!(wrap(f - std::f64::consts::PI).abs() < 0.35, "{f}");
        assert!(crosses_wall(&g, (b.x, b.y), (1.4, 0.5)));
        assert!(!crosses_wall(&g, (b.x, b.y), (0.5, 0.5)));
    }

    #[test]
    fn the_grasp_face_has_room_on_the_map() {
        let p = BlockPilot::new(BlockTaskConfig::default());
        // A block 0.15 m from the dead end's wall, faces along the axes: only the east face
        // has room in front of it for the robot.
        let b = KnownBlock {
            id: 1,
            x: 0.15,
            y: 0.0,
            face_rad: 0.0,
            delivered: false,
            attempts: 0,
            failed: false,
        };
        let f = p.choose_face(&b, &Pose::new(1.5, 0.2, 3.0), Some(&dead_end()));
        assert!(f.abs() < 0.35, "{f}");
    }
}
