//! A tiny seeded generator (SplitMix64) for reproducible random tests without a dependency.
#![allow(dead_code)]

pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    pub fn u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.u64() % n as u64) as usize
    }
    pub fn u8(&mut self) -> u8 {
        self.u64() as u8
    }
    pub fn bool(&mut self) -> bool {
        self.u64() & 1 == 1
    }
    /// Any bit pattern, NaN and infinities included.
    pub fn f32(&mut self) -> f32 {
        f32::from_bits(self.u64() as u32)
    }
    pub fn text<const N: usize>(&mut self) -> heapless::String<N> {
        let mut s = heapless::String::new();
        let len = self.below(N + 1);
        while s.len() < len {
            let c = char::from_u32((self.u64() % 0x800) as u32).unwrap_or('?');
            if s.push(c).is_err() {
                break;
            }
        }
        s
    }
}
