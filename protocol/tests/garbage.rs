//! Garbage in: random streams and mutated frames never panic the decoder, and no damaged
//! message is ever accepted.

mod rng;
mod samples;

use botlab_protocol::*;
use rng::Rng;

#[test]
fn a_million_random_bytes_yield_no_frame() {
    let mut r = Rng::new(0xbad);
    let mut mcu = McuDecoder::new();
    let mut host = HostDecoder::new();
    let mut accepted = 0;
    let mut chunk = [0u8; 4096];
    for _ in 0..(1 << 20) / chunk.len() {
        for b in chunk.iter_mut() {
            // Zeros a little more often than chance, so there are many short frames too.
            *b = if r.below(64) == 0 { 0 } else { r.u8() };
        }
        mcu.feed(&chunk, |f| accepted += f.is_ok() as u32);
        host.feed(&chunk, |f| accepted += f.is_ok() as u32);
    }
    assert_eq!(accepted, 0);
    let s = mcu.stats();
    assert_eq!(s.bytes, 1 << 20);
    assert!(s.dropped() > 10_000, "{s:?}");
    assert!(s.crc_errors > 0 && s.cobs_errors > 0 && s.oversize > 0 && s.too_short > 0);
}

/// Random bytes that happen to pass the CRC check (we forge the CRC) but are not messages are
/// counted as malformed, never decoded.
#[test]
fn valid_crc_over_garbage_is_malformed() {
    let mut r = Rng::new(7);
    let mut dec = McuDecoder::new();
    let mut accepted_garbage = 0;
    for _ in 0..20_000 {
        let len = 3 + r.below(60);
        let mut raw: Vec<u8> = (0..len).map(|_| r.u8()).collect();
        raw[2] = 0x06 + r.u8() % 250; // no McuMsg variant has a tag of 6 or more
        let crc = crc32::checksum(&raw).to_le_bytes();
        raw.extend_from_slice(&crc);
        let mut enc = vec![0u8; cobs::max_encoded_len(raw.len()) + 1];
        let n = cobs::encode(&raw, &mut enc).unwrap();
        enc[n] = 0;
        dec.feed(&enc[..=n], |f| accepted_garbage += f.is_ok() as u32);
    }
    assert_eq!(accepted_garbage, 0);
    assert_eq!(dec.stats().malformed, 20_000);
}

#[test]
fn a_hundred_thousand_mutations_are_all_caught() {
    let mut r = Rng::new(42);
    let msgs: Vec<McuMsg> = samples::mcu().into_iter().map(|(_, m)| m).collect();
    let mut dec = McuDecoder::new();
    let mut resynced = 0;
    let mut benign = 0;
    for i in 0..100_000u32 {
        let seq = i as u16;
        let msg = &msgs[r.below(msgs.len())];
        let good = samples::frame(seq, msg);
        let mut bad = good.clone();
        let at = r.below(bad.len() - 1); // leave the terminator alone
        match r.below(4) {
            0 => bad[at] ^= 1 << r.below(8),
            1 => {
                let v = r.u8();
                bad[at] = if v == bad[at] { v ^ 0x80 } else { v };
            }
            2 => {
                bad.insert(at, r.u8());
            }
            _ => {
                bad.remove(at);
            }
        }
        if bad == good {
            continue;
        }
        let mut accepted = Vec::new();
        dec.feed(&bad, |f| {
            if let Ok(f) = f {
                accepted.push(f)
            }
        });
        // A mutation may only be accepted when it did not change the message: an idle 0x00
        // inserted before the frame is the one such case. Anything else is a damaged message.
        for f in &accepted {
            assert_eq!(
                (f.seq, &f.msg),
                (seq, msg),
                "damaged frame {i} accepted: {bad:02x?}"
            );
            assert_eq!(bad[1..], good[..], "mutation {i} accepted: {bad:02x?}");
            benign += 1;
        }
        // The next good frame after an idle 0x00 is received intact.
        let next = samples::frame(seq, msg);
        let mut got = 0;
        dec.feed(&[0], |_| {});
        dec.feed(&next, |f| {
            got += f.map(|f| (f.msg == *msg) as u32).unwrap_or(0)
        });
        resynced += got;
    }
    assert_eq!(resynced, 100_000);
    let s = dec.stats();
    assert!(benign < 1_000, "{benign}");
    assert!(s.dropped() >= 100_000 - benign, "{s:?}");
}

#[test]
fn any_chunking_gives_the_same_frames() {
    let mut stream = Vec::new();
    let msgs: Vec<McuMsg> = samples::mcu().into_iter().map(|(_, m)| m).collect();
    for (i, m) in msgs.iter().enumerate() {
        stream.extend(samples::frame(i as u16, m));
    }
    let mut r = Rng::new(5);
    for _ in 0..500 {
        let mut dec = McuDecoder::new();
        let mut got = Vec::new();
        let mut rest = &stream[..];
        while !rest.is_empty() {
            let n = 1 + r.below(rest.len().min(40));
            dec.feed(&rest[..n], |f| got.push(f.unwrap().msg));
            rest = &rest[n..];
        }
        assert_eq!(got, msgs);
    }
}

#[test]
fn sequence_gaps_count_as_lost_frames() {
    let mut dec = HostDecoder::new();
    for seq in [10u16, 11, 14, 15, 65535, 0, 1] {
        dec.feed(&samples::frame(seq, &HostMsg::Heartbeat), |f| {
            f.unwrap();
        });
    }
    // 12 and 13 are lost; the jump from 15 to 65535 is more than half the sequence space, so it
    // is taken for a restart of the peer, not for 65519 lost frames; 65535 → 0 wraps cleanly.
    assert_eq!(dec.stats().lost, 2);
}
