//! Prints the golden frames of SPEC.md: `cargo run -p botlab-protocol --example golden`.

#[path = "../tests/samples/mod.rs"]
mod samples;

use botlab_protocol::Message;

fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn row<M: Message>(dir: &str, name: &str, msg: &M) {
    let f = samples::frame(1, msg);
    println!(
        "| {dir} | `{name}` | {} | {} | `{}` |",
        f.len(),
        M::MAX_FRAME_LEN,
        hex(&f)
    );
}

fn main() {
    println!("| dir | message | bytes | max frame | frame (seq 1) |");
    println!("|---|---|---|---|---|");
    for (name, m) in samples::mcu() {
        row("MCU→host", name, &m);
    }
    for (name, m) in samples::host() {
        row("host→MCU", name, &m);
    }
}
