//! Maps and the planner's inputs: bad files named with their line, sizes refused before
//! they are allocated.

use super::*;

/// A BotLab `.map` of free cells with the given header values.
fn map_text(ox: &str, oy: &str, w: usize, h: usize, res: &str) -> String {
    let mut t = format!("{ox} {oy} {w} {h} {res}\n");
    for _ in 0..h {
        t.push_str(&vec!["-100"; w].join(" "));
        t.push('\n');
    }
    t
}

#[test]
fn map_with_tiny_resolution_or_huge_origin_is_refused_with_its_line() {
    let d = scratch("maps");
    for (name, text) in [
        ("res.map", map_text("0", "0", 4, 4, "1e-300")),
        ("origin.map", map_text("1e300", "0", 4, 4, "0.05")),
    ] {
        let m = file(&d, name, &text);
        fails_with(
            &["plan", "--map", &m, "--from", "0.1,0.1", "--to", "0.1,0.1"],
            &format!("{name}:1: header"),
        );
        fails_with(&["sim", "explore", "--world", &m, "--no-record"], name);
    }
}

#[test]
fn map_yaml_with_a_nan_origin_is_refused_with_its_line() {
    let d = scratch("yaml");
    file(&d, "m.pgm", "P2\n2 2\n255\n255 255\n255 255\n");
    let y = file(
        &d,
        "m.yaml",
        "image: m.pgm\nresolution: 0.05\norigin: [nan, 0.0, 0.0]\n",
    );
    fails_with(&["sim", "explore", "--world", &y], "m.yaml:3: origin");
}

#[test]
fn pgm_declaring_10e8_by_10e8_pixels_is_refused_before_allocating() {
    let d = scratch("pgm");
    file(&d, "big.pgm", "P5\n100000000 100000000\n255\n");
    let y = file(
        &d,
        "big.yaml",
        "image: big.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n",
    );
    fails_with(&["sim", "explore", "--world", &y], "BOTLAB_MAX_CELLS");
}

#[test]
fn plan_map_dev_zero_stops_at_the_file_limit() {
    let out = botlab()
        .args(["plan", "--map", "/dev/zero", "--from", "0,0", "--to", "1,1"])
        .env("BOTLAB_MAX_FILE_BYTES", "1000000")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("limit of 1000000 bytes"), "{err}");
}

#[test]
fn plan_radius_negative_and_weight_infinite_are_refused() {
    let d = scratch("plan-args");
    let m = file(&d, "m.map", &map_text("0", "0", 10, 10, "0.05"));
    let base = ["plan", "--map", &m, "--from", "0.1,0.1", "--to", "0.4,0.4"];
    for (flag, needle) in [
        ("--radius=-1", "--radius"),
        ("--weight=inf", "--weight"),
        ("--weight=0.5", "--weight"),
        ("--planner=all", "--planner"),
    ] {
        let mut args = base.to_vec();
        args.push(flag);
        fails_with(&args, needle);
    }
}

#[test]
fn plan_test_names_the_bad_file_when_no_pair_loads() {
    let d = scratch("plan-test");
    file(&d, "m.map", &map_text("0", "0", 10, 10, "0.05"));
    file(&d, "m_poses.txt", "99999999999999\n0.1 0.1 0.2 0.2 1\n");
    fails_with(&["plan-test", "--dir", d.to_str().unwrap()], "m_poses.txt:");
}
