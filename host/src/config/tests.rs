use super::*;

const GOOD: &str = "[mcu]\nport = \"/dev/botlab-mcu\"\n[lidar]\nport = \"/dev/rplidar\"\nmodel = \"a2\"\nmount = [0.0, 0.0, 3.14]\n[task]\nkind = \"explore\"\n[log]\ndir = \"runs\"\n";

#[test]
fn a_good_file_with_defaults_and_relative_paths() {
    let c = RunConfig::parse(GOOD, "b.toml", Path::new("/etc/botlab")).unwrap();
    assert_eq!(c.mcu.port, Path::new("/dev/botlab-mcu"));
    assert_eq!(c.log.dir, Path::new("/etc/botlab/runs"));
    assert_eq!(c.lidar_model(), Model::A2);
    assert_eq!(c.task(), Ok(Task::Explore));
    assert_eq!(c.robot, RobotSection::default());
    assert_eq!(c.viz.bind, "127.0.0.1:8765");
}

#[test]
fn an_unknown_key_or_a_bad_value_names_file_line_and_key() {
    let bad = GOOD.replace("model = \"a2\"", "modle = \"a2\"");
    let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
    assert_eq!(e.line, 5, "{e}");
    assert!(
        e.to_string()
            .starts_with("b.toml:5: lidar.modle: unknown field"),
        "{e}"
    );
    let bad = GOOD.replace("model = \"a2\"", "model = \"a9\"");
    let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
    assert_eq!(
        (e.line, e.what.starts_with("lidar.model:")),
        (5, true),
        "{e}"
    );
    let bad = GOOD.replace("mount = [0.0, 0.0, 3.14]", "mount = [0.0, nan, 3.14]");
    let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
    assert_eq!(e.line, 6, "{e}");
    let bad = format!("{GOOD}[robot]\nmax_v_m_s = -1\n");
    let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
    assert!(e.to_string().contains("b.toml:12: robot.max_v_m_s"), "{e}");
    let bad = GOOD.replace("[mcu]\nport = \"/dev/botlab-mcu\"\n", "");
    let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
    assert!(e.what.contains("mcu"), "{e}");
    let bad = GOOD.replace("kind = \"explore\"", "kind = \"goto\"");
    let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
    assert!(e.what.contains("goal"), "{e}");
}

const ZONE: Zone = Zone {
    x: -0.5,
    y: 0.0,
    radius_m: 0.15,
};

#[test]
fn a_goal_belongs_to_goto_and_blocks_to_a_drop_zone() {
    let goto = GOOD.replace(
        "kind = \"explore\"",
        "kind = \"goto\"\ngoal = [1.0, 2.0, 0.5]",
    );
    let c = RunConfig::parse(&goto, "b.toml", Path::new(".")).unwrap();
    assert_eq!(
        c.task(),
        Ok(Task::Goto(crate::slam::Pose::new(1.0, 2.0, 0.5)))
    );
    for (extra, key) in [
        (
            "goal = [1.0, 2.0, 0.5]",
            "task.goal: only goto takes a goal, not explore",
        ),
        ("blocks = 3", "task.blocks: blocks without a drop_zone"),
    ] {
        let bad = GOOD.replace(
            "kind = \"explore\"",
            &format!("kind = \"explore\"\n{extra}"),
        );
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert!(e.what.starts_with(key), "{e}");
        assert_eq!(e.line, 9, "{e}");
    }
    // A drop zone with another task: for a block task the operator may switch to.
    let ok = GOOD.replace(
        "kind = \"explore\"",
        "kind = \"explore\"\ndrop_zone = [0.0, 0.0, 0.2]",
    );
    let c = RunConfig::parse(&ok, "b.toml", Path::new(".")).unwrap();
    assert_eq!(c.task(), Ok(Task::Explore));
    assert!(c.operator.enabled);
}

const ARM: &str = "[arm]\nport = \"arm\"\nids = [1, 2, 3, 4, 5]\n[camera]\ncommand = [\"rpicam-vid\", \"-o\", \"-\"]\nformat = \"yuv420\"\nfocal_px = [510.0, 505.0]\n";

#[test]
fn the_block_tasks_take_an_arm_a_camera_and_a_drop_zone() {
    let good = GOOD.replace(
        "kind = \"explore\"",
        "kind = \"pickup\"\ndrop_zone = [-0.5, 0.0, 0.15]\nblocks = 6",
    ) + ARM;
    let c = RunConfig::parse(&good, "b.toml", Path::new("/etc/botlab")).unwrap();
    assert_eq!(c.task(), Ok(Task::Pickup(ZONE)));
    assert_eq!(c.arm.as_ref().unwrap().port, Path::new("/etc/botlab/arm"));
    assert_eq!(c.arm.as_ref().unwrap().baud, 1_000_000);
    let k = c.intrinsics().unwrap();
    assert_eq!(
        (k.width, k.fx, k.fy, k.cx, k.cy),
        (640, 510.0, 505.0, 319.5, 239.5)
    );
    assert_eq!(c.arm_model().unwrap().geometry.wrist_to_grip_m, 0.112);
    assert_eq!(c.camera_mount().camera_in_arm_m, [0.023, 0.0, 0.0]);
    // Without the arm, without the zone, or with bad values: the key and its line.
    let e = RunConfig::parse(&good.replace(ARM, ""), "b.toml", Path::new(".")).unwrap_err();
    assert!(e.what.contains("needs an [arm]"), "{e}");
    let e = RunConfig::parse(
        &good.replace("drop_zone = [-0.5, 0.0, 0.15]\n", ""),
        "b.toml",
        Path::new("."),
    )
    .unwrap_err();
    assert!(e.what.contains("drop_zone"), "{e}");
    for (from, to, key) in [
        ("[-0.5, 0.0, 0.15]", "[-0.5, 0.0, -1.0]", "task.drop_zone"),
        ("ids = [1, 2, 3, 4, 5]", "ids = [1, 2, 3, 4, 4]", "arm.ids"),
        ("format = \"yuv420\"", "format = \"mjpeg\"", "camera.format"),
        (
            "focal_px = [510.0, 505.0]",
            "focal_px = [510.0, -1.0]",
            "camera.focal_px",
        ),
        (
            "command = [\"rpicam-vid\", \"-o\", \"-\"]",
            "command = []",
            "camera.command",
        ),
    ] {
        let bad = good.replace(from, to);
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        let line = bad.lines().position(|l| l.contains(to)).unwrap() + 1;
        assert_eq!(e.line, line, "{e}");
        assert!(e.what.starts_with(key), "{e}");
    }
}

#[test]
fn a_fixed_length_array_with_extra_values_is_refused() {
    let good = GOOD.replace(
        "kind = \"explore\"",
        "kind = \"pickup\"\ndrop_zone = [-0.5, 0.0, 0.15]",
    ) + ARM;
    RunConfig::parse(&good, "b.toml", Path::new(".")).unwrap();
    for (from, to) in [
        ("ids = [1, 2, 3, 4, 5]", "ids = [1, 2, 3, 4, 5, 6, 7]"),
        (
            "mount = [0.0, 0.0, 3.14]",
            "mount = [0.0, 0.0, 3.14, \"x\"]",
        ),
        ("[-0.5, 0.0, 0.15]", "[-0.5, 0.0, 0.15, 1.0, nan]"),
        ("focal_px = [510.0, 505.0]", "focal_px = [510.0]"),
    ] {
        let bad = good.replace(from, to);
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert!(e.what.contains("expected"), "{to}: {e}");
        let line = bad.lines().position(|l| l.contains(to)).unwrap() + 1;
        assert_eq!(e.line, line, "{to}: {e}");
    }
}

#[test]
fn a_key_in_the_wrong_section_or_an_unknown_choice_names_section_key_and_line() {
    let bad = GOOD.replace(
        "port = \"/dev/botlab-mcu\"\n",
        "port = \"/dev/botlab-mcu\"\nservo = \"xl320\"\n",
    );
    let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("b.toml:3: mcu.servo: unknown field `servo`"),
        "{e}"
    );
    let bad = format!("{GOOD}[slam]\nmode = \"fast\"\n");
    let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("b.toml:12: slam.mode: unknown variant `fast`")
            && e.what.contains("`localize`"),
        "{e}"
    );
    let bad = GOOD.replace("kind = \"explore\"", "kind = \"patrol\"");
    let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
    assert!(
        e.what.starts_with("task.kind: unknown variant `patrol`")
            && e.what.contains("`drive-square`"),
        "{e}"
    );
    // The lidar's model in any case, as before.
    let ok = GOOD.replace("model = \"a2\"", "model = \"A2M12\"");
    let c = RunConfig::parse(&ok, "b.toml", Path::new(".")).unwrap();
    assert_eq!(c.lidar_model(), Model::A2);
}

#[test]
fn an_mcu_baud_of_zero_is_refused_at_its_own_line() {
    let bad = GOOD.replace(
        "port = \"/dev/botlab-mcu\"\n",
        "port = \"/dev/botlab-mcu\"\nbaud = 0\n",
    );
    let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
    assert_eq!((e.line, e.what.starts_with("mcu.baud:")), (3, true), "{e}");
}

#[test]
fn a_key_in_two_sections_is_reported_at_its_own_section() {
    // `baud` is set in [mcu] first; the bad one is [arm]'s.
    let good = GOOD.replace(
        "port = \"/dev/botlab-mcu\"\n",
        "port = \"/dev/botlab-mcu\"\nbaud = 115200\n",
    ) + ARM;
    let bad = good.replace(
        "[arm]\nport = \"arm\"\n",
        "[arm]\nport = \"arm\"\nbaud = 7\n",
    );
    let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
    assert_eq!(bad.lines().nth(e.line - 1), Some("baud = 7"), "{e}");
    // The lidar's mount, not the arm's (which comes after it here).
    let bad = good
        .replace("mount = [0.0, 0.0, 3.14]", "mount = [0.0, 0.0, 99.0]")
        .replace(
            "[arm]\nport = \"arm\"\n",
            "[arm]\nport = \"arm\"\nmount = [0.0, 0.0, 0.1]\n",
        );
    let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
    assert_eq!(
        bad.lines().nth(e.line - 1),
        Some("mount = [0.0, 0.0, 99.0]"),
        "{e}"
    );
    let bad = good.replace(
        "[arm]\nport = \"arm\"\n",
        "[arm]\nport = \"arm\"\nmount = [0.0, 0.0, 9.0]\n",
    );
    let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
    assert_eq!(
        bad.lines().nth(e.line - 1),
        Some("mount = [0.0, 0.0, 9.0]"),
        "{e}"
    );
}

#[test]
fn an_error_never_echoes_a_huge_value() {
    let long = "y".repeat(1 << 19);
    let bad = GOOD.replace("model = \"a2\"", &format!("model = \"{long}\""));
    let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
    assert!(e.to_string().len() < 800, "{} bytes", e.to_string().len());
    let bad = GOOD.replace("model = \"a2\"", &format!("model = {long}"));
    let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
    assert!(e.to_string().len() < 800, "{} bytes", e.to_string().len());
}

#[test]
fn a_config_that_is_a_device_is_refused_without_reading_it() {
    let e = RunConfig::read(Path::new("/dev/zero")).unwrap_err();
    assert!(e.what.contains("regular file"), "{e}");
}

#[test]
fn the_shipped_file_parses_as_it_is_and_with_its_arm_uncommented() {
    let shipped = include_str!("../../../deploy/botlab.toml");
    RunConfig::parse(shipped, "botlab.toml", Path::new("/etc/botlab")).unwrap();
    // Every commented `key = value` line and [section] in the arm's part, live.
    let live: String = shipped
        .lines()
        .map(|l| match l.strip_prefix("# ") {
            Some(r) if r.starts_with('[') || r.split_once(" = ").is_some() => r,
            _ => l,
        })
        .map(|l| format!("{l}\n"))
        .collect::<String>()
        .replace("kind = \"idle\"", "kind = \"treasure\"");
    let c = RunConfig::parse(&live, "botlab.toml", Path::new("/etc/botlab")).unwrap();
    assert_eq!(
        c.task(),
        Ok(Task::Treasure {
            zone: ZONE,
            with_map: false
        })
    );
    assert_eq!(c.camera.unwrap().latency_ms, 60.0);
    assert_eq!(c.arm.unwrap().port, Path::new("/dev/botlab-arm"));
}

#[test]
fn a_fleet_section_is_checked_key_by_key() {
    for (extra, key) in [
        ("name = \"mbot-7\"", "fleet.name: `mbot-7`"),
        ("name = \"\"", "fleet.name: ``"),
        (
            "name = \"a\"\ndomain_id = 300",
            "fleet.domain_id: 300 is outside 0..=232",
        ),
        (
            "name = \"a\"\nconnect = [\"udp/1.2.3.4:7447\"]",
            "fleet.connect: `udp/1.2.3.4:7447`",
        ),
        (
            "name = \"a\"\nuser = \"a\"",
            "fleet.user: a user and a password_file",
        ),
        (
            "name = \"a\"\non_base_lost = \"panic\"",
            "fleet.on_base_lost",
        ),
    ] {
        let bad = format!("{GOOD}[fleet]\nenabled = true\n{extra}\n");
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert!(e.what.starts_with(key), "{extra}: {e}");
    }
    let ok = format!("{GOOD}[fleet]\nenabled = true\nname = \"mbot07\"\nconnect = [\"tcp/10.0.0.1:7447\"]\nuser = \"mbot07\"\npassword_file = \"pw\"\non_base_lost = \"stop\"\n");
    let c = RunConfig::parse(&ok, "b.toml", Path::new("/etc/botlab")).unwrap();
    assert_eq!(c.fleet.name, "mbot07");
    assert_eq!(c.fleet.on_base_lost, OnBaseLost::Stop);
    assert_eq!(
        c.fleet.password_file.as_deref(),
        Some(Path::new("/etc/botlab/pw"))
    );
}

#[test]
fn a_ros2_domain_or_namespace_out_of_range_names_its_key_and_line() {
    for (extra, key) in [
        ("domain_id = 233", "ros2.domain_id: 233 is outside 0..=232"),
        ("namespace = \"robot 1\"", "ros2.namespace: `robot 1`"),
        ("namespace = \"/robot/\"", "ros2.namespace: `/robot/`"),
    ] {
        let bad = format!("{GOOD}[ros2]\nenabled = true\n{extra}\n");
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert!(e.what.starts_with(key), "{e}");
        assert_eq!(e.line, 13, "{e}");
    }
    let ok = format!("{GOOD}[ros2]\nenabled = true\ndomain_id = 42\nnamespace = \"/lab/bot_2\"\n");
    let c = RunConfig::parse(&ok, "b.toml", Path::new(".")).unwrap();
    assert_eq!(
        (c.ros2.domain_id, c.ros2.namespace.as_str()),
        (42, "/lab/bot_2")
    );
}
