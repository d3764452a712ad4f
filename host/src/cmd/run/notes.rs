//! `botlab run`'s journal lines about its devices.

use botlab::runtime::robot_loop;

/// The journal's lines about devices: each loss, return and fault, at most one line a
/// device every 5 s (a flapping cable says how often it flapped, not every flap).
#[derive(Default)]
pub(super) struct DeviceNotes {
    /// Per device: when it was last said, and the changes not said since.
    said: std::collections::HashMap<&'static str, (u64, u64)>,
    /// Changes seen in all.
    pub changes: u64,
}

impl DeviceNotes {
    const EVERY_US: u64 = 5_000_000;

    /// The line to print for `change` at `now_us`, if it is not held back.
    pub(super) fn note(
        &mut self,
        now_us: u64,
        change: &robot_loop::DeviceChange,
    ) -> Option<String> {
        use robot_loop::DeviceChange as C;
        self.changes += 1;
        let (device, line, always) = match change {
            C::Lost { device, detail } => (*device, format!("{device} lost: {detail}"), false),
            C::Back { device } => (*device, format!("{device} is back"), false),
            C::Fault { reason } => (
                "fault",
                format!(
                    "the motor controller latched a fault: {reason}; its outputs are off until \
                     the cause is fixed and `botlab link clear-fault` clears it"
                ),
                true,
            ),
            C::Halted { reason } => (
                "fault",
                format!("fault: {reason}; the robot stopped its task"),
                true,
            ),
            C::FaultCleared => (
                "fault",
                "the motor controller's fault was cleared".into(),
                true,
            ),
        };
        let entry = self.said.entry(device).or_insert((0, 0));
        let held = entry.0 > 0 && now_us.saturating_sub(entry.0) < Self::EVERY_US;
        if held && !always {
            entry.1 += 1;
            return None;
        }
        let more = std::mem::take(&mut entry.1);
        entry.0 = now_us.max(1);
        Some(if more > 0 {
            format!("{line} ({more} changes of it not shown in the last 5 s)")
        } else {
            line
        })
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_flapping_device_is_said_once_per_5_s_and_a_fault_always() {
        use botlab::runtime::robot_loop::DeviceChange as C;
        let mut n = super::DeviceNotes::default();
        let lost = C::Lost {
            device: "lidar",
            detail: "gone".into(),
        };
        let back = C::Back { device: "lidar" };
        let mut lines = Vec::new();
        // A thousand flaps in 2.3 s, then one more at 6 s.
        for k in 0..1000u64 {
            let t = 1_000 + k * 2_300;
            lines.extend(n.note(t, if k % 2 == 0 { &lost } else { &back }));
        }
        lines.extend(n.note(6_000_000, &lost));
        assert_eq!(lines.len(), 2, "{lines:?}");
        assert!(
            lines[1].contains("999 changes of it not shown"),
            "{lines:?}"
        );
        let fault = C::Fault {
            reason: "stall".into(),
        };
        assert!(n.note(6_000_001, &fault).is_some());
        assert!(n.note(6_000_002, &C::FaultCleared).is_some());
        assert_eq!(n.changes, 1003);
    }
}
