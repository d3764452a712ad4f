//! The cost of a step, shared by both planners (BotLab report eq. 17 and 18).

/// Costs of a path: distance, obstacle proximity and (3D only) turning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostConfig {
    /// Heuristic weight w >= 1 (1: optimal A*; larger: weighted A*, cost within w of optimal).
    pub weight: f64,
    /// Obstacle distance below which the proximity penalty applies, m (report: 1.5).
    pub penalty_threshold_m: f64,
    /// Penalty gain: `p = gain * (threshold - distance)^2` (report eq. 18: 0.5). 0 disables it.
    pub penalty_gain: f64,
    /// When true, the penalty `(p_k + p_{k-1}) / 2` is added once per step, as eq. 17 is
    /// written; it then outweighs distance 20-fold at 5 cm cells and depends on the resolution.
    /// When false (default), it scales the step's length, `d * (1 + (p_k + p_{k-1}) / 2)`:
    /// the same penalty per metre at any resolution.
    pub penalty_per_step: bool,
    /// Cost of turning, per radian of heading change (3D A* only; eq. 17's psi has weight 1).
    pub turn_cost_per_rad: f64,
    /// Give up after expanding this many states.
    pub max_expansions: usize,
}

impl Default for CostConfig {
    fn default() -> Self {
        Self {
            weight: 1.0,
            penalty_threshold_m: 1.5,
            penalty_gain: 0.5,
            penalty_per_step: false,
            turn_cost_per_rad: 1.0,
            max_expansions: 10_000_000,
        }
    }
}

impl CostConfig {
    /// Plain shortest paths: no proximity penalty, no turning cost.
    pub fn distance_only() -> Self {
        Self {
            penalty_gain: 0.0,
            turn_cost_per_rad: 0.0,
            ..Self::default()
        }
    }

    /// The proximity penalty of a cell at obstacle distance `d_m` (eq. 18).
    #[inline]
    pub fn penalty(&self, d_m: f32) -> f64 {
        let d = f64::from(d_m);
        if d >= self.penalty_threshold_m {
            0.0
        } else {
            let e = self.penalty_threshold_m - d;
            self.penalty_gain * e * e
        }
    }

    /// Cost of a step of `len_m` metres between cells with penalties `pa` and `pb`
    /// (turning excluded).
    #[inline]
    pub fn step(&self, len_m: f64, pa: f64, pb: f64) -> f64 {
        let p = 0.5 * (pa + pb);
        if self.penalty_per_step {
            len_m + p
        } else {
            len_m * (1.0 + p)
        }
    }
}
