//! Tests of `botlab run`'s argument and summary helpers.

#[test]
fn an_earlier_runs_outputs_are_kept_not_replaced() {
    let d = std::env::temp_dir().join(format!("botlab-keep-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    super::keep_earlier_run(&d).unwrap();
    assert_eq!(std::fs::read_dir(&d).unwrap().count(), 0, "nothing to keep");
    std::fs::write(d.join("summary.json"), "first").unwrap();
    std::fs::write(d.join("notes.txt"), "mine").unwrap();
    std::os::unix::fs::symlink("/etc/passwd", d.join("map.png")).unwrap();
    super::keep_earlier_run(&d).unwrap();
    let read = |p: &str| std::fs::read_to_string(d.join(p)).unwrap();
    assert_eq!(read("earlier-1/summary.json"), "first");
    assert!(std::fs::symlink_metadata(d.join("earlier-1/map.png"))
        .unwrap()
        .file_type()
        .is_symlink());
    assert_eq!(read("notes.txt"), "mine");
    std::fs::write(d.join("summary.json"), "second").unwrap();
    super::keep_earlier_run(&d).unwrap();
    assert_eq!(read("earlier-2/summary.json"), "second");
    std::fs::remove_dir_all(&d).unwrap();
}
