//! The on-target check suite (`botlab_firmware::selftest`), run on the host. CI runs the same
//! checks on an emulated Cortex-M0 (`firmware/boards/qemu-m0`).

use botlab_firmware::selftest;

#[test]
fn every_check_passes_on_the_host() {
    let mut failed = Vec::new();
    for (name, check) in selftest::ALL {
        if let Err(f) = check() {
            failed.push(format!("{name}: {} (measured {})", f.what, f.value));
        }
    }
    assert!(failed.is_empty(), "{failed:#?}");
    assert!(selftest::ALL.len() >= 8);
}
