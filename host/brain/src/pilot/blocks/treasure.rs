//! The treasure hunt: the explorer first, then the block task on the map it made.

use super::{BlockPilot, BlockState, BlockTaskConfig};
use crate::arm::ArmCommand;
use crate::explore::ExploreConfig;
use crate::geometry::Pose;
use crate::pilot::{Command, ExplorePilot, Pilot, PilotInput, PilotReport};

/// The treasure hunt: explore the unknown world first (frontiers, then home), the camera
/// noting every tag it passes, then fetch the blocks as [`BlockPilot`] does, searching the
/// map for any not seen yet.
pub struct TreasurePilot {
    explore: Option<ExplorePilot>,
    /// The block phase (and the blocks seen while exploring).
    pub blocks: BlockPilot,
    /// When exploring ended, us.
    pub explored_at_us: Option<u64>,
}

impl TreasurePilot {
    /// Exploring from `home` with `explore`, then the blocks by `config`.
    pub fn new(explore: ExploreConfig, home: Pose, config: BlockTaskConfig) -> Self {
        let mut blocks = BlockPilot::new(config);
        blocks.history = vec![(0.0, "Exploring".into())];
        Self {
            explore: Some(ExplorePilot::new(explore, home)),
            blocks,
            explored_at_us: None,
        }
    }

    /// Given a map: no exploring, straight to the blocks.
    pub fn with_map(config: BlockTaskConfig) -> Self {
        Self {
            explore: None,
            blocks: BlockPilot::new(config),
            explored_at_us: Some(0),
        }
    }
}

impl Pilot for TreasurePilot {
    fn step(&mut self, input: &PilotInput) -> Command {
        if let Some(e) = self.explore.as_mut() {
            self.blocks.observe(input);
            let c = e.step(input);
            if e.finished() {
                self.explore = None;
                self.explored_at_us = Some(input.now_us);
                self.blocks.set(input.now_us, BlockState::survey());
                return Command::Stop;
            }
            return c;
        }
        self.blocks.step(input)
    }

    fn state(&self) -> String {
        match &self.explore {
            Some(e) => format!("Exploring({})", e.state()),
            None => self.blocks.state(),
        }
    }

    fn finished(&self) -> bool {
        self.explore.is_none() && self.blocks.finished()
    }

    fn path(&self) -> &[(f64, f64)] {
        match &self.explore {
            Some(e) => e.path(),
            None => self.blocks.path(),
        }
    }

    fn frontiers(&self) -> &[crate::explore::Frontier] {
        self.explore.as_ref().map_or(&[], |e| e.frontiers())
    }

    fn arm_command(&self) -> Option<ArmCommand> {
        self.blocks.arm_command()
    }

    fn explorer(&self) -> Option<&crate::explore::Explorer> {
        self.explore.as_ref().map(|e| e.explorer())
    }

    fn report(&self) -> PilotReport {
        let mut blocks = self.blocks.blocks_report();
        blocks.explored_at_us = self.explored_at_us;
        PilotReport {
            state: self.state(),
            completed: self.finished(),
            history: self.blocks.history.clone(),
            frontiers_left: None,
            blocks: Some(blocks),
        }
    }
}
