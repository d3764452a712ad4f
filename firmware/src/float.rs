//! Float to integer without the soft-float library.
//!
//! The Cortex-M0 has no FPU: `v as i32` on an `f32` is a call that converts plus three float
//! compares for Rust's saturating semantics, about 170 instructions. Telemetry converts a
//! handful of readings per sample; reading the bits costs about 15.

/// `v as i32`, by the bits: truncates toward zero, saturates at the `i32` range, NaN gives 0.
pub fn to_i32(v: f32) -> i32 {
    let bits = v.to_bits();
    let exp = ((bits >> 23) & 0xFF) as i32;
    if exp < 127 {
        // |v| < 1, zero and subnormals included.
        return 0;
    }
    if exp == 0xFF && bits & 0x7F_FFFF != 0 {
        return 0;
    }
    let neg = bits >> 31 != 0;
    // v = 1.m * 2^e, and 2^31 or more (infinity included) saturates.
    let e = exp - 127;
    if e >= 31 {
        return if neg { i32::MIN } else { i32::MAX };
    }
    let m = (bits & 0x7F_FFFF) | 0x80_0000;
    let mag = if e >= 23 {
        m << (e - 23)
    } else {
        m >> (23 - e)
    };
    // Below 2^31 here, so the cast keeps the value.
    if neg {
        (mag as i32).wrapping_neg()
    } else {
        mag as i32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_as_at_the_edges() {
        let cases = [
            0.0f32,
            -0.0,
            0.5,
            -0.999,
            1.0,
            -1.0,
            1.5,
            -2.5,
            8_388_607.5,
            16_777_216.0,
            2_147_483_520.0,
            2_147_483_648.0,
            -2_147_483_648.0,
            -2_147_483_904.0,
            f32::MAX,
            f32::MIN,
            f32::MIN_POSITIVE,
            f32::EPSILON,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -f32::NAN,
        ];
        for v in cases {
            assert_eq!(to_i32(v), v as i32, "{v:e}");
        }
    }

    #[test]
    fn agrees_with_as_on_a_million_bit_patterns() {
        let mut x = 0x2545_F491_4F6C_DD1Du64;
        for _ in 0..1_000_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = f32::from_bits(x as u32);
            assert_eq!(to_i32(v), v as i32, "{v:e} ({:#010x})", v.to_bits());
            // And values in the range telemetry converts.
            let w = (x >> 40) as f32 * 1e-3 - 8_000.0;
            assert_eq!(to_i32(w), w as i32, "{w}");
        }
    }
}
