//! `botlab bench lidar`: the RPLidar parser's throughput, standard nodes and express
//! capsules, from bytes to assembled revolutions in the robot's frame.

use std::hint::black_box;
use std::time::Instant;

use botlab_rplidar::{answer, Cabin, Capsule, Decoder, Descriptor, Event, Node};

use crate::lidar::{Assembler, Mount};

/// The figures of one run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LidarBench {
    /// Points per second through the standard-node path (decode and assemble).
    pub standard_points_per_s: f64,
    /// Points per second through the express-capsule path.
    pub express_points_per_s: f64,
    /// Points in each stream.
    pub points: usize,
    /// What a real lidar gives, points per second (an A2 at express rate, an S3).
    pub real_lidars: [(&'static str, f64); 3],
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

fn run_stream(bytes: &[u8]) -> (usize, f64) {
    let mut dec = Decoder::default();
    let mut asm = Assembler::new(Mount::default());
    let mut prev: Option<Capsule> = None;
    let (mut points, mut scans) = (0usize, 0usize);
    let t = Instant::now();
    for (i, chunk) in bytes.chunks(4096).enumerate() {
        let ts = i as i64 * 1000;
        dec.feed(chunk, |e| match e {
            Event::Node(n) => {
                points += 1;
                scans += usize::from(asm.push(ts, n.angle_deg(), n.distance_mm()).is_some());
            }
            Event::Capsule(c) => {
                if let Some(p) = prev.take() {
                    for pt in p.points(c.start_angle_q6) {
                        points += 1;
                        scans += usize::from(asm.push(ts, pt.angle_deg, pt.distance_mm).is_some());
                    }
                }
                prev = Some(c);
            }
            Event::Answer { .. } => {}
        });
    }
    black_box(scans);
    (points, t.elapsed().as_secs_f64())
}

/// Measures both paths over `points` points each (best of 5).
pub fn run(points: usize) -> LidarBench {
    let per_rev = 720usize;
    let mut standard = stream(answer::MEASUREMENT, 5);
    for k in 0..points {
        let n = Node {
            start: k % per_rev == 0,
            quality: 47,
            angle_q6: ((k % per_rev) * 64 * 360 / per_rev) as u16,
            distance_q2: 4000 + (k % 97) as u16 * 8,
        };
        standard.extend_from_slice(&n.encode());
    }
    let mut express = stream(answer::CAPSULED, 84);
    for c in 0..points.div_ceil(32) + 1 {
        let mut cabins = [Cabin::default(); 16];
        for (j, cab) in cabins.iter_mut().enumerate() {
            cab.distance_mm = [1000 + j as u16, 1500 + j as u16];
        }
        let cap = Capsule {
            start: c == 0,
            start_angle_q6: ((c * 32 % per_rev) * 64 * 360 / per_rev) as u16,
            cabins,
        };
        express.extend_from_slice(&cap.encode());
    }
    let best = |bytes: &[u8]| {
        (0..5)
            .map(|_| run_stream(bytes))
            .map(|(n, s)| n as f64 / s.max(1e-9))
            .fold(0.0, f64::max)
    };
    LidarBench {
        standard_points_per_s: best(&standard),
        express_points_per_s: best(&express),
        points,
        real_lidars: [
            ("A1 (standard)", 8_000.0),
            ("A2 (express)", 16_000.0),
            ("S3", 32_000.0),
        ],
    }
}
