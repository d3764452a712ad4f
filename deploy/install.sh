#!/usr/bin/env bash
# Installs botlab on a Raspberry Pi (or any Debian-like robot computer) as a systemd
# service: the binary, a system user of its own, the udev names, the configuration (kept if
# one is there) and the unit. Run from the project root as root, after building:
#   cargo build --release --target aarch64-unknown-linux-gnu -p botlab --no-default-features --features viz,pi,ros2,fleet   (on a laptop)
#   sudo deploy/install.sh target/aarch64-unknown-linux-gnu/release/botlab
set -euo pipefail
bin="${1:-target/release/botlab}"
here="$(cd "$(dirname "$0")" && pwd)"
[ "$(id -u)" -eq 0 ] || { echo "install.sh: run as root (sudo)" >&2; exit 1; }
[ -x "$bin" ] || { echo "install.sh: $bin is not an executable; build it first" >&2; exit 1; }

install -m 0755 "$bin" /usr/local/bin/botlab
# Without its line tables (most of the file): a panic's backtrace still names its functions.
if command -v strip >/dev/null; then strip --strip-debug /usr/local/bin/botlab; fi
id botlab >/dev/null 2>&1 || useradd --system --home-dir /var/lib/botlab --shell /usr/sbin/nologin --groups dialout botlab
install -d -m 0755 /etc/botlab
if [ ! -e /etc/botlab/botlab.toml ]; then
    install -m 0644 "$here/botlab.toml" /etc/botlab/botlab.toml
else
    echo "install.sh: keeping /etc/botlab/botlab.toml (the new example is $here/botlab.toml)"
fi
install -m 0644 "$here/99-botlab.rules" /etc/udev/rules.d/99-botlab.rules
udevadm control --reload-rules && udevadm trigger --subsystem-match=tty || true
install -m 0644 "$here/botlab.service" /etc/systemd/system/botlab.service
systemctl daemon-reload
/usr/local/bin/botlab run --check --config /etc/botlab/botlab.toml || echo "install.sh: the check above failed; fix the configuration, then: systemctl restart botlab"
systemctl enable --now botlab.service
echo "install.sh: botlab is running; logs: journalctl -u botlab -f"
