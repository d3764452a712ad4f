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
/// Most instructions a control step may cost at 1 kHz (5 % of 125 MHz): the dearest step, and
/// so the mean.
const STEP_BUDGET: f32 = 5000.0;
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

/// Instructions per loop iteration over a run of a robot driving an arc. An iteration is
/// what the RP2040 board's loop does each control period: the control step, the frame of the
/// previous step's telemetry sample, and a new sample when one is due.
struct StepCost {
    /// The run ended with a fault latched (then the steps measured were the cheap faulted
    /// ones, not the speed loop's).
    faulted: bool,
    mean: f32,
    /// The dearest iteration, and its step, sample and frame.
    max: f32,
    dearest: [f32; 3],
    /// Mean step with and without an odometry update.
    step_odometry: f32,
    step_plain: f32,
    /// Mean cost of a telemetry sample, and of encoding one as a frame.
    sample: f32,
    frame: f32,
}

fn step_cost(steps: u32, control_rate_hz: u16) -> StepCost {
    let (l, r) = (Cell::new(Duty::ZERO), Cell::new(Duty::ZERO));
    let params = Params {
        control_rate_hz,
        ..Params::default()
    };
    let period = 1_000_000 / u64::from(control_rate_hz);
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
    let (mut total, mut max, mut dearest) = (0.0f32, 0.0f32, [0.0f32; 3]);
    // Sums and counts: steps with odometry, steps without, samples, frames.
    let mut sums = [0.0f32; 4];
    let mut counted = [0.0f32; 4];
    let mut pending: Option<botlab_protocol::Telemetry> = None;
    let mut counts = [0i32; 2];
    // The wheels' travel per period at about the commanded speeds, in 1/1000 tick.
    let per = [2_000u64, 2_700u64].map(|x| x * period / 1000);
    for i in 0..steps {
        let t = u64::from(i) * period;
        if t % 100_000 == 0 {
            c.handle(3, &HostMsg::Heartbeat, t);
        }
        for w in 0..2 {
            counts[w] = (u64::from(i) * per[w] / 1000) as i32;
        }
        // Opaque to the optimiser, as a sensor's readings are.
        let imu = core::hint::black_box(Some(ImuSample {
            gyro_z_rad_s: 0.8,
            accel_m_s2: [0.1, 0.0, 9.8],
        }));
        let counts = core::hint::black_box(counts);
        let step = instructions(|| c.step(t, counts, imu, 7400));
        let mut tel = None;
        let sample = instructions(|| tel = c.telemetry(t));
        let enc = match pending.take() {
            Some(tel) => instructions(|| {
                let _ = encode(i as u16, &McuMsg::Telemetry(tel), &mut frame);
            }),
            None => 0.0,
        };
        pending = tel;
        if i == 0 {
            // The first step also starts the clocks and the estimators.
            continue;
        }
        let n = step + sample + enc;
        total += n;
        if n > max {
            max = n;
            dearest = [step, sample, enc];
        }
        let k = if c.odometry_updated() { 0 } else { 1 };
        sums[k] += step;
        counted[k] += 1.0;
        if pending.is_some() {
            sums[2] += sample;
            counted[2] += 1.0;
        }
        if enc > 0.0 {
            sums[3] += enc;
            counted[3] += 1.0;
        }
    }
    core::hint::black_box(&frame);
    let mean = |k: usize| sums[k] / counted[k].max(1.0);
    StepCost {
        faulted: c.fault().is_some(),
        mean: total / (steps - 1) as f32,
        max,
        dearest,
        step_odometry: mean(0),
        step_plain: mean(1),
        sample: mean(2),
        frame: mean(3),
    }
}

/// Mean cost of the pieces of a step, to show where the instructions go.
fn breakdown() {
    use botlab_firmware::odometry::Odometry;
    use botlab_firmware::pid::{PidLimits, SpeedPid};
    use botlab_firmware::speed::SpeedEstimator;
    let p = Params::default();
    let n = 500u32;
    let mut est = SpeedEstimator::new(10_000, 269_383);
    let mut odom = Odometry::new(p.wheel_base_m, 2.694e-4, p.gyro_threshold_rad_s);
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
        o += instructions(|| {
            odom.update([3, 4], Some(0.8), 2000);
            core::hint::black_box(&odom);
        });
        q += instructions(|| {
            core::hint::black_box(pid.update(300_000, 290_000));
        });
        x = core::hint::black_box(x + 0.001);
        trig += instructions(|| {
            core::hint::black_box(libm::sinf(x));
        });
    }
    use core::hint::black_box as bb;
    let (mut add, mut mul, mut div, mut cmp) = (0.0, 0.0, 0.0, 0.0);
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

/// Where a telemetry frame's encoding goes: postcard, the CRC over the body, COBS.
fn encode_breakdown() {
    use core::hint::black_box as bb;
    let (mut body, mut frame) = ([0u8; 64], [0u8; MCU_FRAME_MAX]);
    let (mut ser, mut crc, mut stuff, mut len) = (0.0, 0.0, 0.0, 0);
    let n = 100u32;
    for i in 0..n {
        let msg = McuMsg::Telemetry(botlab_protocol::Telemetry {
            mcu_time_us: 3_500_000 + u64::from(i) * 10_000,
            ticks: [7_000 + i as i32, 9_450 + i as i32],
            delta_ticks: [20, -27],
            wheel_speed_mm_s: [300, -320],
            pose: botlab_protocol::Pose2 {
                x_m: 1.25 + i as f32 * 0.001,
                y_m: -0.5,
                theta_rad: 0.7,
            },
            v_mm_s: 310,
            omega_mrad_s: 800,
            gyro_z_mrad_s: 801,
            accel_mm_s2: [100, -20, 9_800],
            battery_mv: 7_400,
            loop_jitter_us: 12,
            status: botlab_protocol::Status(botlab_protocol::Status::MOTORS_ENABLED),
        });
        ser += instructions(|| {
            len = postcard::to_slice(bb(&msg), &mut body).map_or(0, |b| b.len());
        });
        crc += instructions(|| {
            bb(botlab_protocol::crc32::checksum(bb(&body[..len])));
        });
        stuff += instructions(|| {
            bb(botlab_protocol::cobs::encode(bb(&body[..len]), &mut frame).ok());
        });
    }
    let n = n as f32;
    hprintln!(
        "telemetry frame ({} bytes of postcard): postcard {}, CRC-32 {}, COBS {} instructions",
        len,
        (ser / n) as u32,
        (crc / n) as u32,
        (stuff / n) as u32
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
    encode_breakdown();
    for rate in [500u16, 1000] {
        let s = step_cost(4000, rate);
        hprintln!(
            "{} Hz loop, 100 Hz telemetry: mean {} instructions per step ({}.{} % of a 125 MHz RP2040 at one instruction per cycle); dearest {} (step {} + sample {} + frame {}); mean step {} with odometry, {} without; sample {}, frame {}",
            rate,
            s.mean as u32,
            (s.mean * f32::from(rate) / 1.25e6) as u32,
            ((s.mean * f32::from(rate) / 1.25e5) as u32) % 10,
            s.max as u32,
            s.dearest[0] as u32,
            s.dearest[1] as u32,
            s.dearest[2] as u32,
            s.step_odometry as u32,
            s.step_plain as u32,
            s.sample as u32,
            s.frame as u32
        );
        if s.faulted {
            failed += 1;
            hprintln!("FAIL step cost: the drive latched a fault, so its steps are not the loop's");
        }
        // The budget of issue 3: a 1 kHz loop under 5 % of the RP2040. Instruction counts
        // are exact under -icount, so this is a regression check, not a timing test.
        if rate == 1000 && s.max > STEP_BUDGET {
            failed += 1;
            hprintln!(
                "FAIL step budget: dearest step {} instructions at 1 kHz, over {}",
                s.max as u32,
                STEP_BUDGET as u32
            );
        }
    }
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
