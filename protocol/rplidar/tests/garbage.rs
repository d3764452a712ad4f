//! Garbage in: random streams and damaged records never panic the decoder, and no damaged
//! capsule or node (a flipped bit its checks can see) ever yields a point.

use botlab_rplidar::*;

/// xorshift64*.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() >> 11) as usize % n
    }
}

fn stream(data_type: u8, len: u32) -> Vec<u8> {
    Descriptor {
        len,
        stream: true,
        data_type,
    }
    .encode()
    .to_vec()
}

fn capsule(k: u16) -> Capsule {
    let mut cabins = [Cabin::default(); 16];
    for (i, c) in cabins.iter_mut().enumerate() {
        c.distance_mm = [1000 + i as u16 * 7 + k, 2000 + k];
        c.offset_q3 = [(i as u8 * 3) % 64, (k as u8) % 64];
    }
    Capsule {
        start: k == 0,
        start_angle_q6: (k * 640) % FULL_TURN_Q6,
        cabins,
    }
}

#[test]
fn a_mebibyte_of_random_bytes_never_panics() {
    let mut r = Rng(0xbad5eed);
    let mut d = Decoder::default();
    let mut chunk = [0u8; 4096];
    let mut events = 0u64;
    for i in 0..256 {
        for b in chunk.iter_mut() {
            // Sync bytes more often than chance, so descriptors turn up.
            *b = match r.below(32) {
                0 => SYNC,
                1 => SYNC2,
                _ => r.next() as u8,
            };
        }
        if i % 64 == 0 {
            d.expect_descriptor();
        }
        d.feed(&chunk, |_| events += 1);
    }
    assert_eq!(d.stats.bytes, 1 << 20);
    let mut p = RequestParser::default();
    for _ in 0..(1 << 20) {
        let _ = p.push(r.next() as u8);
    }
}

#[test]
fn a_capsule_with_one_flipped_bit_is_never_accepted() {
    let mut r = Rng(7);
    let good: Vec<[u8; 84]> = (0..8).map(|k| capsule(k).encode()).collect();
    let mut accepted_damaged = 0;
    for _ in 0..100_000 {
        let k = r.below(good.len());
        let mut c = good[k];
        let bit = r.below(84 * 8);
        c[bit / 8] ^= 1 << (bit % 8);
        let mut d = Decoder::default();
        let mut bytes = stream(answer::CAPSULED, 84);
        bytes.extend_from_slice(&c);
        d.feed(&bytes, |e| {
            if let Event::Capsule(x) = e {
                if x != capsule(k as u16) {
                    accepted_damaged += 1;
                }
            }
        });
        assert!(Capsule::decode(&c).is_none());
    }
    assert_eq!(accepted_damaged, 0);
}

#[test]
fn nodes_with_bad_start_or_check_bits_are_never_accepted_and_the_stream_recovers() {
    let mut r = Rng(11);
    for _ in 0..100_000 {
        let n = Node {
            start: r.below(2) == 0,
            quality: r.below(64) as u8,
            angle_q6: r.below(FULL_TURN_Q6 as usize) as u16,
            distance_q2: r.next() as u16,
        };
        let mut b = n.encode();
        assert_eq!(Node::decode(&b), Some(n));
        match r.below(3) {
            0 => b[0] ^= 0x01,
            1 => b[0] ^= 0x02,
            _ => b[1] &= !1,
        }
        assert_eq!(Node::decode(&b), None);
    }
    // A stream of good nodes with random damage: every good node after the damage is read.
    let mut bytes = stream(answer::MEASUREMENT, 5);
    let nodes: Vec<Node> = (0..2000)
        .map(|k| Node {
            start: k % 360 == 0,
            quality: 40,
            angle_q6: ((k % 360) * 64) as u16,
            distance_q2: 4000,
        })
        .collect();
    for (k, n) in nodes.iter().enumerate() {
        if k % 97 == 50 {
            bytes.extend_from_slice(&[0x00, 0x00, 0x00]);
        }
        bytes.extend_from_slice(&n.encode());
    }
    let mut d = Decoder::default();
    let mut got = 0;
    d.feed(&bytes, |e| got += matches!(e, Event::Node(_)) as usize);
    assert!(got >= 2000 - 25, "{got} of 2000: {:?}", d.stats);
}

#[test]
fn answers_of_fixed_length_come_out_whole() {
    let info = DeviceInfo {
        model: 0x28,
        firmware_minor: 29,
        firmware_major: 1,
        hardware: 7,
        serial: [9; 16],
    };
    let mut bytes = Descriptor {
        len: 20,
        stream: false,
        data_type: answer::DEVICE_INFO,
    }
    .encode()
    .to_vec();
    bytes.extend_from_slice(&info.encode());
    let mut d = Decoder::default();
    let mut got = None;
    d.feed(&bytes, |e| {
        if let Event::Answer { descriptor, data } = e {
            assert_eq!(descriptor.data_type, answer::DEVICE_INFO);
            got = Some(DeviceInfo::decode(data.try_into().unwrap()));
        }
    });
    assert_eq!(got, Some(info));
    assert_eq!(info.family(), 2);
    let h = Health {
        status: HEALTH_ERROR,
        error_code: 0x1234,
    };
    assert_eq!(Health::decode(&h.encode()), h);
}
