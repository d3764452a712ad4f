//! What the status LED shows, as a function of the controller's state and the time, so every
//! board blinks the same way:
//!
//! | state                                  | LED                         |
//! |----------------------------------------|-----------------------------|
//! | fault latched                          | fast blink, 10 Hz           |
//! | calibrating                            | double blink every second   |
//! | no host yet, or the watchdog tripped   | slow blink, 1 Hz            |
//! | host connected and commanding          | on                          |

use botlab_protocol::Status;

/// Whether the LED is lit at `now_us`.
pub fn lit(status: Status, connected: bool, now_us: u64) -> bool {
    let ms = (now_us / 1000) % 1000;
    if status.contains(Status::FAULT) {
        ms % 100 < 50
    } else if status.contains(Status::CALIBRATING) {
        ms < 100 || (200..300).contains(&ms)
    } else if !connected || status.contains(Status::WATCHDOG_TRIPPED) {
        ms < 500
    } else {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn duty(status: u16, connected: bool) -> (u32, u32) {
        let mut on = 0;
        let mut edges = 0;
        let mut last = false;
        for ms in 0..1000u64 {
            let l = lit(Status(status), connected, ms * 1000);
            on += u32::from(l);
            edges += u32::from(l && !last);
            last = l;
        }
        (on, edges)
    }

    #[test]
    fn patterns_are_distinct() {
        assert_eq!(duty(0, true), (1000, 1));
        assert_eq!(duty(0, false), (500, 1));
        assert_eq!(duty(Status::WATCHDOG_TRIPPED, true), (500, 1));
        assert_eq!(duty(Status::CALIBRATING, true), (200, 2));
        assert_eq!(duty(Status::FAULT | Status::CALIBRATING, true), (500, 10));
    }
}
