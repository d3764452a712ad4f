//! The schema hash: a fingerprint of the message definitions.

/// FNV-1a (64 bit) over the significant text of a Rust source file: every character except
/// whitespace and `//` comments, so reformatting or rewording docs does not change it, but
/// renaming, reordering, retyping or adding a field or variant does.
pub const fn source_hash(src: &str) -> u64 {
    let b = src.as_bytes();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'/' && i + 1 < b.len() && b[i + 1] == b'/' {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
            continue;
        }
        if !b[i].is_ascii_whitespace() {
            h ^= b[i] as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        i += 1;
    }
    h
}

#[cfg(test)]
mod tests {
    use super::source_hash;

    #[test]
    fn ignores_whitespace_and_comments_only() {
        let a = source_hash("struct A { x: u8 }");
        assert_eq!(a, source_hash("struct A {\n    // the x\n    x:   u8\n}\n"));
        assert_ne!(a, source_hash("struct A { x: u16 }"));
        assert_ne!(a, source_hash("struct A { y: u8 }"));
        assert_ne!(a, source_hash("struct A { x: u8, y: u8 }"));
    }
}
