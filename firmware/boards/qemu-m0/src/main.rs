//! The firmware core on an emulated Cortex-M0: runs every check of
//! `botlab_firmware::selftest`, then counts the instructions of one control step, and exits
//! through semihosting with the checks' status (QEMU's exit code).
//!
//! Counting: QEMU runs with `-icount shift=0`, so virtual time advances exactly 1 ns per
//! instruction, and the nRF51's TIMER0 counts that time at 16 MHz (62.5 instructions per
//! tick). A loop of known length is measured first to show the conversion holds.

#![no_std]
#![no_main]

use core::cell::Cell;
use core::ptr::{read_volatile, write_volatile};

use botlab_firmware::controller::{Controller, ImuSample};
use botlab_firmware::motor::Duty;
use botlab_firmware::selftest::{self, CellMotor};
use botlab_protocol::{encode, HostMsg, McuMsg, Params, Twist, MCU_FRAME_MAX};
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};

const TIMER0: usize = 0x4000_8000;
const TASKS_START: usize = TIMER0;
const TASKS_CLEAR: usize = TIMER0 + 0x00C;
const TASKS_CAPTURE0: usize = TIMER0 + 0x040;
const MODE: usize = TIMER0 + 0x504;
const BITMODE: usize = TIMER0 + 0x508;
const PRESCALER: usize = TIMER0 + 0x510;
const CC0: usize = TIMER0 + 0x540;
/// Instructions per timer tick: 1 ns per instruction, 16 MHz timer.
const INSN_PER_TICK: f32 = 62.5;

fn reg(addr: usize) -> *mut u32 {
    addr as *mut u32
}

fn timer_start() {
    // SAFETY: TIMER0's registers on the nRF51 (QEMU microbit); nothing else uses TIMER0.
    unsafe {
        write_volatile(reg(MODE), 0); // timer
        write_volatile(reg(BITMODE), 3); // 32 bit
        write_volatile(reg(PRESCALER), 0); // 16 MHz
        write_volatile(reg(TASKS_CLEAR), 1);
        write_volatile(reg(TASKS_START), 1);
    }
}

fn timer_now() -> u32 {
    // SAFETY: as in `timer_start`.
    unsafe {
        write_volatile(reg(TASKS_CAPTURE0), 1);
        read_volatile(reg(CC0))
    }
}

/// Instructions spent in `f`, from the timer.
fn instructions(f: impl FnOnce()) -> f32 {
    let t0 = timer_now();
    f();
    timer_now().wrapping_sub(t0) as f32 * INSN_PER_TICK
}

/// A loop of exactly two instructions per turn (`subs`, `bne`).
fn known_loop(turns: u32) {
    // SAFETY: register-only arithmetic.
    unsafe {
        core::arch::asm!("2:", "subs {0}, #1", "bne 2b", inout(reg) turns => _, options(nomem, nostack));
    }
}

/// Mean instructions per control step over `steps` steps of a robot driving an arc, with
/// or without building and encoding a telemetry frame in every step.
fn step_cost(steps: u32, with_telemetry: bool) -> f32 {
    let (l, r) = (Cell::new(Duty::ZERO), Cell::new(Duty::ZERO));
    let mut params = Params::default();
    params.telemetry_rate_hz = params.control_rate_hz;
    let mut c = Controller::new(CellMotor(&l), CellMotor(&r), Some(params), 1, "qemu-m0");
    c.handle(
        1,
        &HostMsg::Hello(botlab_protocol::handshake::host_hello()),
        0,
    );
    c.handle(
        2,
        &HostMsg::Twist(Twist {
            v_m_s: 0.3,
            omega_rad_s: 0.8,
        }),
        0,
    );
    let mut frame = [0u8; MCU_FRAME_MAX];
    let mut total = 0.0f32;
    let mut counts = [0i32; 2];
    for i in 0..steps {
        let t = u64::from(i) * 2000;
        if i % 50 == 0 {
            c.handle(3, &HostMsg::Heartbeat, t);
        }
        // Wheels turning at about the commanded speeds: 3 and 4 ticks per 2 ms.
        counts[0] += 3 + (i % 3 == 0) as i32;
        counts[1] += 4 + (i % 2 == 0) as i32;
        let imu = Some(ImuSample {
            gyro_z_rad_s: 0.8,
            accel_m_s2: [0.1, 0.0, 9.8],
        });
        total += instructions(|| {
            c.step(t, counts, imu, 7400);
            if with_telemetry {
                if let Some(tel) = c.telemetry(t) {
                    let _ = encode(i as u16, &McuMsg::Telemetry(tel), &mut frame);
                }
            }
        });
    }
    core::hint::black_box(&frame);
    total / steps as f32
}

/// Mean cost of the pieces of a step, to show where the instructions go.
fn breakdown() {
    use botlab_firmware::odometry::Odometry;
    use botlab_firmware::pid::{PidLimits, SpeedPid};
    use botlab_firmware::speed::SpeedEstimator;
    let p = Params::default();
    let n = 500u32;
    let mut est = SpeedEstimator::new(10_000, 269_383);
    let mut odom = Odometry::new(p.wheel_base_m, p.gyro_threshold_rad_s);
    let mut pid = SpeedPid::new(
        p.pid[0],
        p.feedforward[0],
        PidLimits {
            max_duty: 1.0,
            max_accel_m_s2: 2.0,
        },
        2000,
    );
    let (mut e, mut o, mut q, mut trig) = (0.0, 0.0, 0.0, 0.0);
    let mut x = 0.1f32;
    for i in 0..n {
        let t = u64::from(i) * 2000;
        e += instructions(|| {
            core::hint::black_box(est.update(t, (i * 3) as i32));
        });
        o += instructions(|| odom.update(0.0008, 0.0011, Some(0.8), 0.002));
        q += instructions(|| {
            core::hint::black_box(pid.update(300_000, 290_000));
        });
        x = core::hint::black_box(x + 0.001);
        trig += instructions(|| {
            core::hint::black_box(libm::sinf(x));
        });
    }
    let (mut add, mut mul, mut div, mut cmp) = (0.0, 0.0, 0.0, 0.0);
    use core::hint::black_box as bb;
    for i in 0..n {
        let (a, b) = (bb(1.2345f32 + i as f32), bb(0.789f32));
        add += instructions(|| {
            bb(bb(a) + bb(b));
        });
        mul += instructions(|| {
            bb(bb(a) * bb(b));
        });
        div += instructions(|| {
            bb(bb(a) / bb(b));
        });
        cmp += instructions(|| {
            bb(bb(a) < bb(b));
        });
    }
    let empty = instructions(|| {});
    let n = n as f32;
    hprintln!(
        "soft float per operation (measurement overhead {} subtracted): add {}, mul {}, div {}, compare {}",
        empty as u32,
        (add / n - empty) as u32,
        (mul / n - empty) as u32,
        (div / n - empty) as u32,
        (cmp / n - empty) as u32
    );
    hprintln!(
        "per call: speed estimate {}, odometry {}, PID {}, libm::sinf {}",
        (e / n) as u32,
        (o / n) as u32,
        (q / n) as u32,
        (trig / n) as u32
    );
}

#[entry]
fn main() -> ! {
    timer_start();
    let mut failed = 0;
    for (name, check) in selftest::ALL {
        match check() {
            Ok(()) => hprintln!("ok   {}", name),
            Err(f) => {
                failed += 1;
                hprintln!("FAIL {}: {} (measured {})", name, f.what, f.value);
            }
        }
    }
    hprintln!(
        "m0 checks: {} passed, {} failed",
        selftest::ALL.len() - failed,
        failed
    );

    let known = instructions(|| known_loop(100_000));
    hprintln!(
        "timer check: a 200000-instruction loop measured {} instructions",
        known as u32
    );
    breakdown();
    let step = step_cost(2000, false);
    let step_tel = step_cost(2000, true);
    hprintln!(
        "control step (both PIDs, odometry): {} instructions; with telemetry built and encoded: {} instructions",
        step as u32,
        step_tel as u32
    );
    // A 1 kHz loop with telemetry at 100 Hz encodes a frame every tenth step.
    let mean = step + (step_tel - step) / 10.0;
    hprintln!(
        "1 kHz loop with 100 Hz telemetry: {} instructions per step on average, {}.{} % of a 125 MHz RP2040 at one instruction per cycle",
        mean as u32,
        (mean / 1250.0) as u32,
        ((mean / 125.0) as u32) % 10
    );
    if failed == 0 {
        debug::exit(debug::EXIT_SUCCESS);
    } else {
        debug::exit(debug::EXIT_FAILURE);
    }
    loop {
        cortex_m::asm::wfi();
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    hprintln!("PANIC {}", info);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}
