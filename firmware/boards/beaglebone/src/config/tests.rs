//! Tests of the module this directory is named after.

use super::*;

fn shipped() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/beaglebone.toml")).unwrap()
}

#[test]
fn the_shipped_file_reads() {
    let c = BoardConfig::parse(&shipped(), "beaglebone.toml").unwrap();
    assert_eq!(c.link.baud, 921_600);
    assert_eq!(c.motors.driver, Driver::In1In2);
    assert!(c.imu.is_some());
}

#[test]
fn a_key_in_two_sections_is_reported_at_its_own_section() {
    // The right motor's in2 is wrong; the left's comes first in the file.
    let bad = "in2 = { chip = \"/dev/gpiochip2\", line = 17, sysfs = \"/x\" }";
    let text = shipped().replace("in2 = { chip = \"/dev/gpiochip2\", line = 17 }", bad);
    let e = BoardConfig::parse(&text, "b.toml").unwrap_err();
    assert!(e.what.starts_with("in2:"), "{e}");
    assert_eq!(text.lines().nth(e.line - 1).unwrap().trim(), bad, "{e}");
    // The same PWM channel on both: reported at the right motor's.
    let text = shipped().replace("channel = 1", "channel = 0");
    let e = BoardConfig::parse(&text, "b.toml").unwrap_err();
    assert!(
        text.lines()
            .nth(e.line - 1)
            .unwrap()
            .contains("channel = 0")
            && e.line
                > text
                    .find("[motors.right]")
                    .map_or(0, |i| text[..i].lines().count()),
        "{e}"
    );
    assert_eq!(line_of("[a]\nk = 1\n[b]\nk = 2\n", "b", "k"), 4);
    assert_eq!(line_of("[a]\nk = 1\n[b]\nk = 2\n", "a", "k"), 2);
}

#[test]
fn off_reads_the_outputs_through_typos_and_bad_values() {
    let d = std::env::temp_dir().join(format!("botlab-bb-outputs-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let p = d.join("b.toml");
    let text = shipped()
        .replace("mv_per_count = 4.835", "mv_per_count = 0")
        .replace("[link]\n", "[link]\nspeed = 3\nbroken = = =\n");
    std::fs::write(&p, &text).unwrap();
    assert!(BoardConfig::read(&p).is_err());
    let o = Outputs::read(&p).unwrap();
    assert_eq!(
        o.pwm,
        vec![
            ("/sys/class/pwm/pwmchip3".into(), 0),
            ("/sys/class/pwm/pwmchip3".into(), 1)
        ]
    );
    assert_eq!(o.standby.unwrap().line, Some(20));
    assert_eq!(o.skipped.len(), 1, "{:?}", o.skipped);
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_config_that_is_not_a_regular_file_or_too_big_is_refused() {
    for p in ["/dev/zero", "/dev/null", "/tmp"] {
        let e = read_capped(Path::new(p)).unwrap_err();
        assert!(e.what.contains("regular file"), "{p}: {e}");
    }
}

/// Mutations of the shipped file (bits flipped, tokens replaced by values that broke
/// parsers before, cuts and repeats), `BOTLAB_FUZZ_CASES` of them (2,000 by default):
/// `parse` and the lenient `off` reader never panic, an error is named and short, and a
/// file that passes has its numbers in range.
#[test]
fn fuzz_the_board_config() {
    const NASTY: &[&str] = &[
        "nan",
        "inf",
        "-1",
        "0",
        "1e300",
        "4294967296",
        "\"\"",
        "[]",
        "=",
    ];
    let cases = std::env::var("BOTLAB_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2_000usize);
    let seed = shipped().into_bytes();
    let mut x: u64 = 0x5EED_B0A2D;
    let mut next = move |n: usize| {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x % n.max(1) as u64) as usize
    };
    let d = std::env::temp_dir().join(format!("botlab-bb-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let file = d.join("b.toml");
    for case in 0..cases {
        let mut v = seed.clone();
        for _ in 0..1 + next(3) {
            if v.is_empty() {
                // Cut to nothing by an earlier mutation: that was the case.
                break;
            }
            let at = next(v.len());
            match next(4) {
                0 => v[at] ^= 1 << next(8),
                1 => v.truncate(at),
                2 => {
                    let end = (at + next(200)).min(v.len());
                    let chunk = v[at..end].to_vec();
                    v.splice(at..at, chunk);
                }
                _ => {
                    let end = (at + next(8)).min(v.len());
                    v.splice(at..end, NASTY[next(NASTY.len())].bytes());
                }
            }
        }
        let text = String::from_utf8_lossy(&v).into_owned();
        match BoardConfig::parse(&text, "b.toml") {
            Ok(c) => {
                assert!((1_200..=4_000_000).contains(&c.link.baud), "case {case}");
                assert!(
                    c.battery.is_none_or(|b| b.mv_per_count.is_finite()),
                    "case {case}"
                );
            }
            Err(e) => assert!(e.to_string().len() < 500, "case {case}: {e}"),
        }
        if case % 20 == 0 {
            std::fs::write(&file, &v).unwrap();
            let _ = Outputs::read(&file);
        }
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_long_bad_value_is_cut_in_the_error() {
    let long = "x".repeat(100_000);
    let text = shipped().replace("[link]\n", &format!("[link]\nspeed = \"{long}\"\n"));
    let e = BoardConfig::parse(&text, "b.toml").unwrap_err();
    assert!(e.to_string().len() < 500, "{} bytes", e.to_string().len());
}

#[test]
fn a_bad_value_or_key_names_file_line_and_key() {
    let text = shipped().replace("baud = 921600", "baud = 7");
    let e = BoardConfig::parse(&text, "b.toml").unwrap_err();
    assert!(e.what.starts_with("baud:"), "{e}");
    assert_eq!(
        text.lines().nth(e.line - 1).unwrap().trim(),
        "baud = 7",
        "{e}"
    );

    let text = shipped().replace("[link]\n", "[link]\nspeed = 3\n");
    let e = BoardConfig::parse(&text, "b.toml").unwrap_err();
    assert!(e.to_string().starts_with("b.toml:"), "{e}");
    assert!(e.what.contains("speed"), "{e}");
    assert!(e.line > 0, "{e}");

    let text = shipped().replace("line = 20 }", "line = 20, sysfs = \"/x\" }");
    let e = BoardConfig::parse(&text, "b.toml").unwrap_err();
    assert!(e.what.contains("either chip and line"), "{e}");
}
