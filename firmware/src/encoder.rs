//! Quadrature encoders: a software decoder for boards that sample the A/B pins, and the
//! count-source trait for boards that count in hardware (RP2040 PIO, STM32 timers).

/// Anything that yields a wheel's cumulative encoder count.
pub trait CountSource {
    /// Cumulative count since start, forward positive before polarity correction. Wraps.
    fn count(&mut self) -> i32;
}

/// A software x4 quadrature decoder: feed it every sample of the A and B lines.
///
/// A transition that changes both lines at once cannot be decoded (the direction is unknown);
/// it is counted in [`illegal`](Self::illegal) and does not move the count. Contact bounce
/// (A toggling back and forth while B holds) counts up and down and nets to zero.
#[derive(Debug, Clone, Default)]
pub struct Quadrature {
    state: u8,
    count: i32,
    illegal: u32,
    started: bool,
}

// Index: previous state (2 bits) << 2 | new state; states are Gray-coded A << 1 | B.
// +1 for A leading B (00 -> 10 -> 11 -> 01 -> 00), -1 the other way, 0 for no change,
// 2 for an illegal jump.
const TABLE: [i8; 16] = [0, -1, 1, 2, 1, 0, 2, -1, -1, 2, 0, 1, 2, 1, -1, 0];

impl Quadrature {
    /// A decoder with count 0.
    pub const fn new() -> Self {
        Self {
            state: 0,
            count: 0,
            illegal: 0,
            started: false,
        }
    }

    /// Feeds one sample of the A and B lines; returns the step taken (-1, 0 or +1).
    pub fn update(&mut self, a: bool, b: bool) -> i8 {
        let new = (u8::from(a) << 1) | u8::from(b);
        if !self.started {
            self.started = true;
            self.state = new;
            return 0;
        }
        let step = TABLE[usize::from((self.state << 2) | new)];
        self.state = new;
        if step == 2 {
            self.illegal = self.illegal.wrapping_add(1);
            return 0;
        }
        self.count = self.count.wrapping_add(i32::from(step));
        step
    }

    /// Transitions that skipped a state (both lines changed between two samples).
    pub fn illegal(&self) -> u32 {
        self.illegal
    }
}

impl CountSource for Quadrature {
    fn count(&mut self) -> i32 {
        self.count
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FWD: [(bool, bool); 4] = [(false, false), (true, false), (true, true), (false, true)];

    #[test]
    fn counts_both_directions() {
        let mut q = Quadrature::new();
        for i in 0..=40 {
            let (a, b) = FWD[i % 4];
            q.update(a, b);
        }
        assert_eq!(q.count(), 40);
        for i in (0..40).rev() {
            let (a, b) = FWD[i % 4];
            q.update(a, b);
        }
        assert_eq!(q.count(), 0);
        assert_eq!(q.illegal(), 0);
    }

    #[test]
    fn bounce_nets_to_zero_and_illegal_jumps_are_counted() {
        let mut q = Quadrature::new();
        q.update(false, false);
        // A bounces five times before settling high.
        for _ in 0..5 {
            q.update(true, false);
            q.update(false, false);
        }
        q.update(true, false);
        assert_eq!(q.count(), 1);
        // 10 -> 01 changes both lines: illegal, no count.
        q.update(false, true);
        assert_eq!((q.count(), q.illegal()), (1, 1));
        // Repeated samples change nothing.
        q.update(false, true);
        assert_eq!((q.count(), q.illegal()), (1, 1));
    }
}
