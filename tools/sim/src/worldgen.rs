//! Generated worlds, so exploration is checked on more than the shipped two: perfect mazes
//! with extra openings and corridors from 0.35 to 0.8 m, rooms joined by doors, offices
//! (a corridor with rooms on both sides and boxes in them), open arenas with pillars and
//! clutter, and buildings (corridors around a grid of blocks: one big loop around them all, a
//! small one around each block, 150 m of corridor and more). A kind and a seed give the same world on every machine. Walls are 0.1 m;
//! cells 5 cm; the robot (0.1 m radius) starts in free space, and every generated world is
//! checked to be connected from there.

use crate::rng::Rng;
use crate::world::{Pose, World, WorldConfig};
use botlab_map::OccupancyGrid;

const RES: f64 = 0.05;
const FREE: i8 = -128;
const WALL: i8 = 127;
const WALL_M: f64 = 0.1;

/// Which kind of world.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WorldKind {
    /// A perfect maze with a few loops.
    Maze,
    /// A grid of rooms joined by doors.
    Rooms,
    /// A corridor with rooms on both sides, boxes in the rooms.
    Office,
    /// An open room with pillars and clutter.
    Arena,
    /// Corridors around a grid of solid blocks, doorways and niches along their walls.
    Building,
}

impl std::str::FromStr for WorldKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "maze" => Self::Maze,
            "rooms" => Self::Rooms,
            "office" => Self::Office,
            "arena" => Self::Arena,
            "building" => Self::Building,
            _ => {
                return Err(format!(
                    "`{s}` is not a world kind (maze, rooms, office, arena, building)"
                ))
            }
        })
    }
}

struct Canvas {
    grid: OccupancyGrid,
}

impl Canvas {
    /// A `w_m` x `h_m` field of free cells inside an outer wall; (0, 0) is its corner.
    fn new(w_m: f64, h_m: f64) -> Self {
        let (w, h) = (
            ((w_m + 2.0 * WALL_M) / RES).ceil() as usize,
            ((h_m + 2.0 * WALL_M) / RES).ceil() as usize,
        );
        let mut grid = OccupancyGrid::new(w, h, RES, -WALL_M, -WALL_M);
        grid.cells.fill(FREE);
        let mut c = Self { grid };
        let (x1, y1) = (w as f64 * RES - WALL_M, h as f64 * RES - WALL_M);
        c.rect(-WALL_M, -WALL_M, x1 + WALL_M, 0.0, WALL);
        c.rect(-WALL_M, y1 - WALL_M, x1 + WALL_M, y1 + WALL_M, WALL);
        c.rect(-WALL_M, -WALL_M, 0.0, y1 + WALL_M, WALL);
        c.rect(x1 - WALL_M, -WALL_M, x1 + WALL_M, y1 + WALL_M, WALL);
        c
    }

    /// Sets the cells whose centres lie in the box.
    fn rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, v: i8) {
        let g = &mut self.grid;
        for cy in 0..g.height {
            let y = g.origin_y_m + (cy as f64 + 0.5) * RES;
            if y < y0 || y > y1 {
                continue;
            }
            for cx in 0..g.width {
                let x = g.origin_x_m + (cx as f64 + 0.5) * RES;
                if x >= x0 && x <= x1 {
                    g.cells[cy * g.width + cx] = v;
                }
            }
        }
    }
}

/// A place of a grid of places (maze cells, rooms).
type Place = (usize, usize);
/// Two neighbouring places with an opening between them.
type Link = (Place, Place);

fn uniform(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.uniform()
}

fn below(rng: &mut Rng, n: usize) -> usize {
    (rng.next_u64() % n.max(1) as u64) as usize
}

/// A random spanning tree of an `nx` x `ny` grid of places (depth first), then a few more
/// links: the pairs of neighbours to open, as ((x, y), (x, y)).
fn links(rng: &mut Rng, nx: usize, ny: usize, extra: f64) -> Vec<Link> {
    let mut seen = vec![false; nx * ny];
    let mut out = Vec::new();
    let mut stack = vec![(0usize, 0usize)];
    seen[0] = true;
    while let Some(&(x, y)) = stack.last() {
        let next: Vec<(usize, usize)> = [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)]
            .iter()
            .map(|&(dx, dy)| (x as i64 + dx, y as i64 + dy))
            .filter(|&(a, b)| a >= 0 && b >= 0 && (a as usize) < nx && (b as usize) < ny)
            .map(|(a, b)| (a as usize, b as usize))
            .filter(|&(a, b)| !seen[b * nx + a])
            .collect();
        if next.is_empty() {
            stack.pop();
            continue;
        }
        let n = next[below(rng, next.len())];
        seen[n.1 * nx + n.0] = true;
        out.push(((x, y), n));
        stack.push(n);
    }
    for y in 0..ny {
        for x in 0..nx {
            for n in [(x + 1, y), (x, y + 1)] {
                if n.0 < nx
                    && n.1 < ny
                    && !out.contains(&((x, y), n))
                    && !out.contains(&(n, (x, y)))
                    && rng.chance(extra)
                {
                    out.push(((x, y), n));
                }
            }
        }
    }
    out
}

/// Walls between places of a `pitch` grid, with openings of `gap` for each link (centred,
/// or the whole side when `gap` is the pitch).
fn partition(c: &mut Canvas, nx: usize, ny: usize, pitch: f64, gap: f64, open: &[Link]) {
    let linked =
        |a: (usize, usize), b: (usize, usize)| open.contains(&(a, b)) || open.contains(&(b, a));
    for y in 0..ny {
        for x in 0..nx {
            let (x0, y0) = (x as f64 * pitch, y as f64 * pitch);
            if x + 1 < nx {
                let wx = x0 + pitch - WALL_M / 2.0;
                if linked((x, y), (x + 1, y)) {
                    let mid = y0 + pitch / 2.0;
                    c.rect(wx, y0, wx + WALL_M, mid - gap / 2.0, WALL);
                    c.rect(wx, mid + gap / 2.0, wx + WALL_M, y0 + pitch, WALL);
                } else {
                    c.rect(wx, y0, wx + WALL_M, y0 + pitch, WALL);
                }
            }
            if y + 1 < ny {
                let wy = y0 + pitch - WALL_M / 2.0;
                if linked((x, y), (x, y + 1)) {
                    let mid = x0 + pitch / 2.0;
                    c.rect(x0, wy, mid - gap / 2.0, wy + WALL_M, WALL);
                    c.rect(mid + gap / 2.0, wy, x0 + pitch, wy + WALL_M, WALL);
                } else {
                    c.rect(x0, wy, x0 + pitch, wy + WALL_M, WALL);
                }
            }
        }
    }
}

/// Generates a world of `kind` from `seed`, about `size_m` across (a default per kind).
pub fn generate(kind: WorldKind, seed: u64, size_m: Option<f64>) -> World {
    let mut rng = Rng::fork(seed, 0x0057_6F72_6C64);
    let (canvas, start, name) = match kind {
        WorldKind::Maze => {
            let corridor = uniform(&mut rng, 0.35, 0.8);
            let pitch = corridor + WALL_M;
            let n = ((size_m.unwrap_or(4.0) / pitch).round() as usize).clamp(2, 40);
            let mut c = Canvas::new(n as f64 * pitch - WALL_M, n as f64 * pitch - WALL_M);
            // The maze's own walls, with openings as wide as the corridor.
            let open = links(&mut rng, n, n, 0.06);
            partition(&mut c, n, n, pitch, pitch, &open);
            // Posts where walls meet, so an opening never leaves a wall's end floating free.
            for y in 1..n {
                for x in 1..n {
                    let (px, py) = (
                        x as f64 * pitch - WALL_M / 2.0,
                        y as f64 * pitch - WALL_M / 2.0,
                    );
                    c.rect(px, py, px + WALL_M, py + WALL_M, WALL);
                }
            }
            let s = corridor / 2.0;
            (c, Pose::new(s, s, 0.0), "maze")
        }
        WorldKind::Rooms => {
            let room = uniform(&mut rng, 2.0, 2.8);
            let n = ((size_m.unwrap_or(7.0) / room).round() as usize).clamp(2, 8);
            let mut c = Canvas::new(n as f64 * room, n as f64 * room);
            let open = links(&mut rng, n, n, 0.3);
            let door = uniform(&mut rng, 0.7, 0.9);
            partition(&mut c, n, n, room, door, &open);
            (c, Pose::new(room / 2.0, room / 2.0, 0.0), "rooms")
        }
        WorldKind::Office => {
            let len = size_m.unwrap_or(10.0).clamp(4.0, 40.0);
            let (depth, corridor) = (2.5, uniform(&mut rng, 1.0, 1.4));
            let h = 2.0 * depth + corridor;
            let mut c = Canvas::new(len, h);
            for side in [0, 1] {
                let (wy, y0, y1) = if side == 0 {
                    (depth, 0.0, depth)
                } else {
                    (depth + corridor, depth + corridor, h)
                };
                // The corridor wall, then rooms along it, each with a door.
                c.rect(0.0, wy - WALL_M / 2.0, len, wy + WALL_M / 2.0, WALL);
                let mut x = 0.0;
                while x < len - 1.5 {
                    let w = uniform(&mut rng, 2.0, 3.0).min(len - x);
                    if x > 0.0 {
                        c.rect(x - WALL_M / 2.0, y0, x + WALL_M / 2.0, y1, WALL);
                    }
                    let door = uniform(&mut rng, 0.65, 0.8);
                    let dx = x + uniform(&mut rng, 0.3, (w - door - 0.3).max(0.31));
                    c.rect(dx, wy - WALL_M, dx + door, wy + WALL_M, FREE);
                    // Boxes, kept off the door and the walls.
                    for _ in 0..1 + below(&mut rng, 3) {
                        let b = uniform(&mut rng, 0.3, 0.6);
                        let bx = x + uniform(&mut rng, 0.35, (w - b - 0.35).max(0.36));
                        let (lo, hi) = if side == 0 {
                            (0.35, depth - 0.9)
                        } else {
                            (depth + corridor + 0.9, h - 0.35)
                        };
                        let by = uniform(&mut rng, lo, (hi - b).max(lo + 0.01));
                        c.rect(bx, by, bx + b, by + b, WALL);
                    }
                    x += w;
                }
            }
            (c, Pose::new(0.5, depth + corridor / 2.0, 0.0), "office")
        }
        WorldKind::Arena => {
            let s = size_m
                .unwrap_or(uniform(&mut rng, 5.0, 8.0))
                .clamp(3.0, 30.0);
            let mut c = Canvas::new(s, s);
            let items = 4 + below(&mut rng, 8);
            for _ in 0..items {
                let b = uniform(&mut rng, 0.2, 0.6);
                let (x, y) = (
                    uniform(&mut rng, 0.6, s - 0.6 - b),
                    uniform(&mut rng, 0.6, s - 0.6 - b),
                );
                // Keep the start's neighbourhood clear.
                if (x - s / 2.0).abs() < 0.8 && (y - s / 2.0).abs() < 0.8 {
                    continue;
                }
                c.rect(x, y, x + b, y + b, WALL);
            }
            (c, Pose::new(s / 2.0, s / 2.0, 0.0), "arena")
        }
        WorldKind::Building => {
            // Blocks across (`size_m` / 10, so the default 30 m is 3 x 2), each 7 to 9 m a
            // side, with corridors of 1.4 to 2 m between them and around them: at least
            // 150 m of corridor.
            let nx = ((size_m.unwrap_or(30.0) / 10.0).round() as usize).clamp(2, 6);
            let ny = (nx - 1).max(2);
            let corridor = uniform(&mut rng, 1.4, 2.0);
            let bw: Vec<f64> = (0..nx).map(|_| uniform(&mut rng, 7.0, 9.0)).collect();
            let bh: Vec<f64> = (0..ny).map(|_| uniform(&mut rng, 7.0, 9.0)).collect();
            let w = bw.iter().sum::<f64>() + corridor * (nx + 1) as f64;
            let h = bh.iter().sum::<f64>() + corridor * (ny + 1) as f64;
            let mut c = Canvas::new(w, h);
            let mut y = corridor;
            for &hb in &bh {
                let mut x = corridor;
                for &wb in &bw {
                    c.rect(x, y, x + wb, y + hb, WALL);
                    // Doorways and niches along each side: something for a scan to place
                    // the robot along the corridor by.
                    for side in 0..4 {
                        let len = if side % 2 == 0 { wb } else { hb };
                        let mut at = uniform(&mut rng, 0.5, 2.5);
                        while at < len - 1.5 {
                            let (nw, nd) =
                                (uniform(&mut rng, 0.6, 1.2), uniform(&mut rng, 0.3, 0.8));
                            let (x0, y0, x1, y1) = match side {
                                0 => (x + at, y, x + at + nw, y + nd),
                                1 => (x + wb - nd, y + at, x + wb, y + at + nw),
                                2 => (x + at, y + hb - nd, x + at + nw, y + hb),
                                _ => (x, y + at, x + nd, y + at + nw),
                            };
                            c.rect(x0, y0, x1, y1, FREE);
                            at += nw + uniform(&mut rng, 1.5, 4.0);
                        }
                    }
                    x += wb + corridor;
                }
                y += hb + corridor;
            }
            let s = corridor / 2.0;
            (c, Pose::new(corridor + 1.0, s, 0.0), "building")
        }
    };
    let name = format!("gen:{name}:{seed}");
    let w = World::from_grid(&name, canvas.grid, WorldConfig::default());
    if let Ok(w) = w.clone().with_start(start, 0.1) {
        return w;
    }
    // The planned start is blocked (a box on it): the first place with room, from the corner.
    let g = &w.grid;
    let free = (0..g.cells.len())
        .map(|i| g.cell_center(((i % g.width) as i32, (i / g.width) as i32)))
        .find(|&(x, y)| !w.collides(x, y, 0.15));
    match free {
        Some((x, y)) => w.clone().with_start(Pose::new(x, y, 0.0), 0.1).unwrap_or(w),
        None => w,
    }
}

/// `gen:KIND:SEED` (a generated world), if `spec` is one.
pub fn parse_spec(spec: &str) -> Option<Result<(WorldKind, u64), String>> {
    let rest = spec.strip_prefix("gen:")?;
    let Some((kind, seed)) = rest.split_once(':') else {
        return Some(Err(format!("`{spec}`: expected gen:KIND:SEED")));
    };
    Some(match (kind.parse::<WorldKind>(), seed.parse::<u64>()) {
        (Ok(k), Ok(s)) => Ok((k, s)),
        (Err(e), _) => Err(e),
        (_, Err(_)) => Err(format!("`{seed}` is not a seed")),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_building_has_150_m_of_corridor_around_its_blocks() {
        for seed in 1..=6 {
            let w = generate(WorldKind::Building, seed, None);
            let g = &w.grid;
            // Free cells over the corridor's width: the corridor's length (niches add a
            // little).
            let free = g.cells.iter().filter(|&&v| v < 0).count() as f64 * RES * RES;
            let (wm, hm) = (g.width as f64 * RES, g.height as f64 * RES);
            assert!(wm > 25.0 && hm > 17.0, "seed {seed}: {wm} x {hm} m");
            // The narrowest corridor is 1.4 m: at least 150 m of it.
            assert!(free > 150.0 * 1.4, "seed {seed}: {free} m^2 free");
        }
    }

    #[test]
    fn every_kind_is_connected_from_its_start_and_repeats_per_seed() {
        for kind in [
            WorldKind::Maze,
            WorldKind::Rooms,
            WorldKind::Office,
            WorldKind::Arena,
            WorldKind::Building,
        ] {
            for seed in 1..=6 {
                let w = generate(kind, seed, None);
                let reach = w.reachable_cells(0.1);
                let reached = reach.iter().filter(|&&r| r).count();
                assert!(reached > 500, "{kind:?} {seed}: {reached} cells reachable");
                // Almost every free cell a 0.1 m robot can stand on is reachable.
                let standable = (0..w.grid.cells.len())
                    .filter(|&i| {
                        let c = ((i % w.grid.width) as i32, (i / w.grid.width) as i32);
                        let (x, y) = w.grid.cell_center(c);
                        !w.collides(x, y, 0.1)
                    })
                    .count();
                assert!(
                    reached as f64 >= 0.9 * standable as f64,
                    "{kind:?} {seed}: {reached} of {standable} reachable"
                );
                assert_eq!(generate(kind, seed, None).grid, w.grid);
            }
            assert_ne!(generate(kind, 1, None).grid, generate(kind, 2, None).grid);
        }
    }

    #[test]
    fn specs_are_parsed_and_bad_ones_named() {
        assert_eq!(parse_spec("gen:maze:7"), Some(Ok((WorldKind::Maze, 7))));
        assert!(parse_spec("gen:cave:7").unwrap().is_err());
        assert!(parse_spec("gen:maze").unwrap().is_err());
        assert_eq!(parse_spec("maze"), None);
    }
}
