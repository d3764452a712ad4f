#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

use thiserror::Error;

/// The RP2040's UF2 family id.
pub const RP2040_FAMILY_ID: u32 = 0xe48b_ff56;
/// Payload bytes per UF2 block.
pub const PAGE: u32 = 256;
/// Bytes per UF2 block.
pub const BLOCK_LEN: usize = 512;

const MAGIC_START0: u32 = 0x0A32_4655;
const MAGIC_START1: u32 = 0x9E5D_5157;
const MAGIC_END: u32 = 0x0AB1_6F30;
const FLAG_FAMILY_ID: u32 = 0x0000_2000;
const PT_LOAD: u32 = 1;
const EM_ARM: u16 = 40;

/// Where an image may live.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryMap {
    /// Flash (XIP) start and length.
    pub flash: (u32, u32),
    /// RAM start and length.
    pub ram: (u32, u32),
}

impl MemoryMap {
    /// The RP2040 with 2 MiB of flash and its 264 KiB of SRAM.
    pub const RP2040: Self = Self {
        flash: (0x1000_0000, 2 * 1024 * 1024),
        ram: (0x2000_0000, 264 * 1024),
    };

    fn in_flash(&self, addr: u32, len: u32) -> bool {
        within(self.flash, addr, len)
    }

    fn in_ram(&self, addr: u32, len: u32) -> bool {
        within(self.ram, addr, len)
    }
}

fn within((start, size): (u32, u32), addr: u32, len: u32) -> bool {
    addr >= start && u64::from(addr) + u64::from(len) <= u64::from(start) + u64::from(size)
}

/// What is wrong with an ELF file.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum ElfError {
    /// The magic bytes are missing.
    #[error("not an ELF file (no \\x7fELF magic)")]
    NotElf,
    /// A 64-bit or big-endian ELF.
    #[error("not a 32-bit little-endian ELF (class {class}, data {data})")]
    WrongClass {
        /// EI_CLASS.
        class: u8,
        /// EI_DATA.
        data: u8,
    },
    /// Built for another machine.
    #[error("built for machine {0}, not ARM (40)")]
    NotArm(u16),
    /// The file ends inside a header or a segment.
    #[error("truncated: {what} needs bytes {start}..{end}, the file has {len}")]
    Truncated {
        /// What was being read.
        what: String,
        /// First byte needed.
        start: u64,
        /// One past the last byte needed.
        end: u64,
        /// File length.
        len: usize,
    },
    /// A segment to be flashed lies outside flash.
    #[error("segment {index} at 0x{addr:08x} (+{len} bytes) is outside flash 0x{flash_start:08x}..0x{flash_end:08x}")]
    OutsideFlash {
        /// Program header index.
        index: usize,
        /// Load address.
        addr: u32,
        /// Bytes.
        len: u32,
        /// Flash start.
        flash_start: u32,
        /// Flash end.
        flash_end: u64,
    },
    /// Nothing to flash.
    #[error("no loadable segment with data")]
    Empty,
}

fn u16_at(b: &[u8], at: usize, what: &str) -> Result<u16, ElfError> {
    let s = slice(b, at as u64, 2, what)?;
    Ok(u16::from_le_bytes([s[0], s[1]]))
}

fn u32_at(b: &[u8], at: usize, what: &str) -> Result<u32, ElfError> {
    let s = slice(b, at as u64, 4, what)?;
    Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
}

fn slice<'a>(b: &'a [u8], start: u64, len: u64, what: &str) -> Result<&'a [u8], ElfError> {
    let end = start + len;
    if end > b.len() as u64 {
        return Err(ElfError::Truncated {
            what: what.to_string(),
            start,
            end,
            len: b.len(),
        });
    }
    Ok(&b[start as usize..end as usize])
}

/// A loadable segment.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Segment {
    /// Load (physical) address: where its bytes are stored.
    pub load_addr: u32,
    /// Run (virtual) address.
    pub run_addr: u32,
    /// Bytes in the file.
    pub data: Vec<u8>,
    /// Bytes in memory (more than `data` for zero-initialised memory).
    pub mem_size: u32,
}

/// The loadable segments of a 32-bit little-endian ARM ELF.
pub fn segments(elf: &[u8]) -> Result<Vec<Segment>, ElfError> {
    if elf.len() < 4 || elf[..4] != *b"\x7fELF" {
        return Err(ElfError::NotElf);
    }
    let ident = slice(elf, 0, 16, "ELF identification")?;
    if ident[4] != 1 || ident[5] != 1 {
        return Err(ElfError::WrongClass {
            class: ident[4],
            data: ident[5],
        });
    }
    let machine = u16_at(elf, 18, "ELF header")?;
    if machine != EM_ARM {
        return Err(ElfError::NotArm(machine));
    }
    let phoff = u32_at(elf, 28, "ELF header")? as usize;
    let phentsize = usize::from(u16_at(elf, 42, "ELF header")?);
    let phnum = usize::from(u16_at(elf, 44, "ELF header")?);
    let mut out = Vec::new();
    for i in 0..phnum {
        let what = format!("program header {i}");
        let h = slice(elf, (phoff + i * phentsize) as u64, 32, &what)?;
        let word = |k: usize| u32::from_le_bytes([h[k], h[k + 1], h[k + 2], h[k + 3]]);
        let (p_type, offset, vaddr, paddr, filesz, memsz) =
            (word(0), word(4), word(8), word(12), word(16), word(20));
        if p_type != PT_LOAD {
            continue;
        }
        let data = slice(
            elf,
            u64::from(offset),
            u64::from(filesz),
            &format!("segment {i}"),
        )?
        .to_vec();
        out.push(Segment {
            load_addr: paddr,
            run_addr: vaddr,
            data,
            mem_size: memsz,
        });
    }
    Ok(out)
}

/// Flash and RAM an image takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Usage {
    /// Bytes stored in flash (code, read-only data, initial values of data).
    pub flash: u32,
    /// Bytes of RAM reserved statically (data and bss; the stack comes on top).
    pub ram: u32,
}

/// What `segments` take of `map`.
pub fn usage(segments: &[Segment], map: &MemoryMap) -> Usage {
    let mut u = Usage { flash: 0, ram: 0 };
    for s in segments {
        if map.in_flash(s.load_addr, s.data.len() as u32) {
            u.flash += s.data.len() as u32;
        }
        if map.in_ram(s.run_addr, s.mem_size) {
            u.ram += s.mem_size;
        }
    }
    u
}

/// The UF2 image of the segments' file bytes at their load addresses, in 256-byte pages
/// (gaps inside a page are zero).
pub fn to_uf2(segments: &[Segment], map: &MemoryMap, family: u32) -> Result<Vec<u8>, ElfError> {
    let mut pages: std::collections::BTreeMap<u32, [u8; PAGE as usize]> = Default::default();
    for (index, s) in segments.iter().enumerate() {
        if s.data.is_empty() {
            continue;
        }
        let len = s.data.len() as u32;
        if !map.in_flash(s.load_addr, len) {
            return Err(ElfError::OutsideFlash {
                index,
                addr: s.load_addr,
                len,
                flash_start: map.flash.0,
                flash_end: u64::from(map.flash.0) + u64::from(map.flash.1),
            });
        }
        for (k, &byte) in s.data.iter().enumerate() {
            let addr = s.load_addr + k as u32;
            let page = pages
                .entry(addr & !(PAGE - 1))
                .or_insert([0; PAGE as usize]);
            page[(addr & (PAGE - 1)) as usize] = byte;
        }
    }
    if pages.is_empty() {
        return Err(ElfError::Empty);
    }
    let n = pages.len() as u32;
    let mut out = Vec::with_capacity(pages.len() * BLOCK_LEN);
    for (i, (addr, data)) in pages.iter().enumerate() {
        let mut block = [0u8; BLOCK_LEN];
        let header = [
            MAGIC_START0,
            MAGIC_START1,
            FLAG_FAMILY_ID,
            *addr,
            PAGE,
            i as u32,
            n,
            family,
        ];
        for (k, w) in header.iter().enumerate() {
            block[k * 4..k * 4 + 4].copy_from_slice(&w.to_le_bytes());
        }
        block[32..32 + PAGE as usize].copy_from_slice(data);
        block[508..512].copy_from_slice(&MAGIC_END.to_le_bytes());
        out.extend_from_slice(&block);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A minimal ARM ELF with the given (paddr, vaddr, bytes, memsz) segments.
    fn elf(segs: &[(u32, u32, &[u8], u32)]) -> Vec<u8> {
        let phoff = 52u32;
        let mut data_off = phoff + 32 * segs.len() as u32;
        let mut e = vec![0u8; 52];
        e[..4].copy_from_slice(b"\x7fELF");
        e[4] = 1;
        e[5] = 1;
        e[6] = 1;
        e[16..18].copy_from_slice(&2u16.to_le_bytes());
        e[18..20].copy_from_slice(&EM_ARM.to_le_bytes());
        e[28..32].copy_from_slice(&phoff.to_le_bytes());
        e[42..44].copy_from_slice(&32u16.to_le_bytes());
        e[44..46].copy_from_slice(&(segs.len() as u16).to_le_bytes());
        let mut bodies = Vec::new();
        for (paddr, vaddr, bytes, memsz) in segs {
            for w in [
                PT_LOAD,
                data_off,
                *vaddr,
                *paddr,
                bytes.len() as u32,
                *memsz,
                5,
                4,
            ] {
                e.extend_from_slice(&w.to_le_bytes());
            }
            data_off += bytes.len() as u32;
            bodies.extend_from_slice(bytes);
        }
        e.extend_from_slice(&bodies);
        e
    }

    #[test]
    fn pages_blocks_and_usage() {
        let text: Vec<u8> = (0..300u32).map(|i| i as u8).collect();
        // .text at the start of flash; .data stored right after it, run in RAM; .bss only
        // in RAM.
        let image = elf(&[
            (0x1000_0000, 0x1000_0000, &text, 300),
            (0x1000_012c, 0x2000_0000, &[0xAA; 8], 8),
            (0x2000_0008, 0x2000_0008, &[], 64),
        ]);
        let segs = segments(&image).unwrap();
        assert_eq!(segs.len(), 3);
        let u = usage(&segs, &MemoryMap::RP2040);
        assert_eq!(
            u,
            Usage {
                flash: 308,
                ram: 72
            }
        );
        let uf2 = to_uf2(&segs, &MemoryMap::RP2040, RP2040_FAMILY_ID).unwrap();
        assert_eq!(uf2.len(), 2 * BLOCK_LEN);
        let word = |b: usize, k: usize| {
            let o = b * BLOCK_LEN + k * 4;
            u32::from_le_bytes(uf2[o..o + 4].try_into().unwrap())
        };
        for b in 0..2 {
            assert_eq!(word(b, 0), MAGIC_START0);
            assert_eq!(word(b, 1), MAGIC_START1);
            assert_eq!(word(b, 2), FLAG_FAMILY_ID);
            assert_eq!(word(b, 3), 0x1000_0000 + 256 * b as u32);
            assert_eq!(word(b, 4), 256);
            assert_eq!((word(b, 5), word(b, 6)), (b as u32, 2));
            assert_eq!(word(b, 7), RP2040_FAMILY_ID);
            assert_eq!(word(b, 127), MAGIC_END);
        }
        // Second page: text bytes 256..300, then .data's 8 bytes, then zeros.
        let p = &uf2[BLOCK_LEN + 32..BLOCK_LEN + 32 + 256];
        assert_eq!(&p[..44], &text[256..]);
        assert_eq!(&p[44..52], &[0xAA; 8]);
        assert!(p[52..].iter().all(|&b| b == 0));
    }

    #[test]
    fn bad_files_are_named_not_panicked_on() {
        assert_eq!(segments(b"hello"), Err(ElfError::NotElf));
        let mut image = elf(&[(0x1000_0000, 0x1000_0000, &[1, 2, 3, 4], 4)]);
        let full = image.clone();
        for cut in 0..full.len() {
            // Every truncation is an error, never a panic.
            assert!(segments(&full[..cut]).is_err(), "cut at {cut}");
        }
        image[18] = 62; // x86-64
        assert_eq!(segments(&image), Err(ElfError::NotArm(62)));
        let wild = segments(&elf(&[(0x0800_0000, 0x0800_0000, &[1], 1)])).unwrap();
        assert!(matches!(
            to_uf2(&wild, &MemoryMap::RP2040, RP2040_FAMILY_ID),
            Err(ElfError::OutsideFlash {
                addr: 0x0800_0000,
                ..
            })
        ));
        let none = segments(&elf(&[(0x2000_0000, 0x2000_0000, &[], 16)])).unwrap();
        assert_eq!(
            to_uf2(&none, &MemoryMap::RP2040, RP2040_FAMILY_ID),
            Err(ElfError::Empty)
        );
    }
}
