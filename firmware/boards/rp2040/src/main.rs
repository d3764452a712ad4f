//! botlab's motor controller on the RP2040: the firmware core wired to the chip.
//!
//! One loop on core 0: poll USB CDC for host frames and answer each, run the control step
//! at `control_rate_hz`, send telemetry when due, show the state on the LED, store changed
//! parameters while the wheels rest, and feed the hardware watchdog. Encoders count in the
//! GPIO interrupt. A hang or a panic leaves the motor driver in standby: the panic handler
//! drops STBY at once, and the hardware watchdog resets the chip within 200 ms, after which
//! every pin is an input again and STBY's pull-down keeps the bridge off.
//!
//! Pins: see README.md (the table there and the constants here are the same).

#![no_std]
#![no_main]

mod encoders;
mod store;

use botlab_firmware::controller::Controller;
use botlab_firmware::controller::ImuSample;
use botlab_firmware::imu::{Mpu6050, DEFAULT_ADDRESS};
use botlab_firmware::motor::{DualInputMotor, Motor, MotorConfig};
use botlab_firmware::params::ParamStore;
use botlab_protocol::{encode, HostDecoder, McuMsg, MCU_FRAME_MAX};
use embedded_hal::digital::OutputPin;
use embedded_hal_0_2::adc::OneShot;
use fugit::{ExtU32, RateExtU32};
use hal::gpio::{FunctionI2C, FunctionSioOutput, Pin, PullDown, PullUp};
use hal::pac;
use rp2040_hal as hal;
use usb_device::class_prelude::UsbBusAllocator;
use usb_device::prelude::{StringDescriptors, UsbDeviceBuilder, UsbVidPid};
use usbd_serial::SerialPort;

/// The second-stage bootloader for the Pico's W25Q080 flash.
#[link_section = ".boot2"]
#[used]
pub static BOOT2: [u8; 256] = rp2040_boot2::BOOT_LOADER_W25Q080;

/// The Pico's crystal.
const XTAL_FREQ_HZ: u32 = 12_000_000;
/// PWM at 20 kHz (inaudible, within the TB6612's 100 kHz): 125 MHz / 6250.
const PWM_TOP: u16 = 6249;
/// Battery sense: the divider's ratio (20 k over 10 k: 3:1) on GP26 / ADC0, 3.3 V reference.
const BATTERY_DIVIDER: u32 = 3;
/// Board name sent in `Hello`.
const BOARD: &str = "rp2040-pico";
/// The standby pin of the TB6612 (GP12), driven low by the panic handler through SIO.
const STBY_PIN: u32 = 12;

type Out<I> = Pin<I, FunctionSioOutput, PullDown>;
type Pwm3 = hal::pwm::Slice<hal::pwm::Pwm3, hal::pwm::FreeRunning>;
type LeftMotor = DualInputMotor<
    hal::pwm::Channel<Pwm3, hal::pwm::A>,
    Out<hal::gpio::bank0::Gpio8>,
    Out<hal::gpio::bank0::Gpio9>,
>;
type RightMotor = DualInputMotor<
    hal::pwm::Channel<Pwm3, hal::pwm::B>,
    Out<hal::gpio::bank0::Gpio10>,
    Out<hal::gpio::bank0::Gpio11>,
>;

#[hal::entry]
fn main() -> ! {
    let mut pac = pac::Peripherals::take().unwrap();
    let mut watchdog = hal::Watchdog::new(pac.WATCHDOG);
    let clocks = hal::clocks::init_clocks_and_plls(
        XTAL_FREQ_HZ,
        pac.XOSC,
        pac.CLOCKS,
        pac.PLL_SYS,
        pac.PLL_USB,
        &mut pac.RESETS,
        &mut watchdog,
    )
    .ok()
    .unwrap();
    let sio = hal::Sio::new(pac.SIO);
    let pins = hal::gpio::Pins::new(
        pac.IO_BANK0,
        pac.PADS_BANK0,
        sio.gpio_bank0,
        &mut pac.RESETS,
    );
    let mut timer = hal::Timer::new(pac.TIMER, &mut pac.RESETS, &clocks);

    // A random boot id, so the host notices a reset even when the firmware is the same.
    let rosc = hal::rosc::RingOscillator::new(pac.ROSC).initialize();
    let boot_id = (0..32).fold(0u32, |id, _| (id << 1) | u32::from(rosc.get_random_bit()));

    // Motors: TB6612, PWMA/PWMB on GP6/GP7 (PWM slice 3), AIN1/AIN2 GP8/GP9, BIN1/BIN2
    // GP10/GP11, STBY GP12.
    let slices = hal::pwm::Slices::new(pac.PWM, &mut pac.RESETS);
    let mut pwm = slices.pwm3;
    pwm.set_div_int(1);
    pwm.set_top(PWM_TOP);
    pwm.enable();
    let mut ch_a = pwm.channel_a;
    let mut ch_b = pwm.channel_b;
    ch_a.output_to(pins.gpio6);
    ch_b.output_to(pins.gpio7);
    let left: LeftMotor = DualInputMotor::new(
        ch_a,
        pins.gpio8.into_push_pull_output(),
        pins.gpio9.into_push_pull_output(),
        MotorConfig::default(),
    );
    let right: RightMotor = DualInputMotor::new(
        ch_b,
        pins.gpio10.into_push_pull_output(),
        pins.gpio11.into_push_pull_output(),
        MotorConfig::default(),
    );
    let mut standby = pins.gpio12.into_push_pull_output();

    // Encoders: left A/B on GP14/GP15, right A/B on GP16/GP17, counted in the GPIO IRQ.
    encoders::start([
        pins.gpio14.into_pull_up_input().into_dyn_pin(),
        pins.gpio15.into_pull_up_input().into_dyn_pin(),
        pins.gpio16.into_pull_up_input().into_dyn_pin(),
        pins.gpio17.into_pull_up_input().into_dyn_pin(),
    ]);

    // IMU: MPU-6050 family on I2C0, SDA GP4, SCL GP5, 400 kHz. Missing is not fatal: the
    // status says IMU_MISSING and odometry runs on the wheels alone.
    let sda: Pin<_, FunctionI2C, PullUp> = pins.gpio4.reconfigure();
    let scl: Pin<_, FunctionI2C, PullUp> = pins.gpio5.reconfigure();
    let i2c = hal::I2C::i2c0(
        pac.I2C0,
        sda,
        scl,
        400.kHz(),
        &mut pac.RESETS,
        &clocks.system_clock,
    );
    let mut imu = Mpu6050::new(i2c, DEFAULT_ADDRESS);
    let mut imu_ok = imu.init(&mut timer).is_ok();
    if imu_ok {
        // The robot rests at power-up: take the gyro's bias over half a second.
        imu_ok = imu.estimate_bias(&mut timer, 500).is_ok();
    }

    // Battery on GP26 (ADC0).
    let mut adc = hal::Adc::new(pac.ADC, &mut pac.RESETS);
    let mut battery_pin = hal::adc::AdcPin::new(pins.gpio26.into_floating_input()).unwrap();

    let mut led = pins.gpio25.into_push_pull_output();

    // USB CDC to the Pi.
    let usb_bus = UsbBusAllocator::new(hal::usb::UsbBus::new(
        pac.USBCTRL_REGS,
        pac.USBCTRL_DPRAM,
        clocks.usb_clock,
        true,
        &mut pac.RESETS,
    ));
    let mut serial = SerialPort::new(&usb_bus);
    let mut usb = UsbDeviceBuilder::new(&usb_bus, UsbVidPid(0x16c0, 0x27dd))
        .strings(&[StringDescriptors::default()
            .manufacturer("botlab")
            .product("botlab motor controller")
            .serial_number("rp2040")])
        .unwrap()
        // 64-byte control packets, as the Pico SDK's TinyUSB has them: fewer transactions
        // than usb-device's default of 8, and what rp2040js's host side needs (it takes the
        // configuration descriptor's 9-byte header in one packet).
        .max_packet_size_0(64)
        .unwrap()
        .device_class(usbd_serial::USB_CLASS_CDC)
        .build();

    let mut flash = store::FlashStore;
    let mut controller = Controller::new(left, right, flash.load(), boot_id, BOARD);
    let _ = standby.set_high();

    let mut decoder = HostDecoder::new();
    let mut rx = [0u8; 64];
    let mut frame = [0u8; MCU_FRAME_MAX];
    let mut tx_seq: u16 = 0;
    let mut next_step_us = timer.get_counter().ticks();
    let mut battery_mv: u16 = 0;
    let mut pending: Option<botlab_protocol::Telemetry> = None;

    watchdog.start(200_000.micros());
    loop {
        watchdog.feed();
        let now = timer.get_counter().ticks();

        // Host frames: each gets its reply at once.
        if usb.poll(&mut [&mut serial]) {
            if let Ok(n) = serial.read(&mut rx) {
                let mut replies: heapless::Vec<McuMsg, 8> = heapless::Vec::new();
                decoder.feed(&rx[..n], |f| {
                    if let Ok(f) = f {
                        let _ = replies.push(controller.handle(f.seq, &f.msg, now));
                    }
                });
                for reply in &replies {
                    tx_seq = tx_seq.wrapping_add(1);
                    if let Ok(len) = encode(tx_seq, reply, &mut frame) {
                        write_all(&mut usb, &mut serial, &frame[..len]);
                    }
                }
            }
        }

        if now >= next_step_us {
            let period = 1_000_000 / u64::from(controller.params().control_rate_hz.max(1));
            next_step_us = if now - next_step_us > period {
                now + period
            } else {
                next_step_us + period
            };
            let (counts, _illegal) = encoders::counts();
            let sample = if imu_ok { imu.read().ok() } else { None };
            control_step(&mut controller, now, counts, sample, battery_mv);
            // A test build only (the RP2040 bench's): a panic while the wheels are driven,
            // to show STBY dropping and the hardware watchdog's reset. Never in the image.
            #[cfg(feature = "bench-panic")]
            if now > 2_000_000
                && controller
                    .status()
                    .contains(botlab_protocol::Status::MOTORS_ENABLED)
            {
                panic!("bench-panic");
            }
            // The frame of the last step's sample goes out in this step, so that no step both
            // samples and encodes (see `Controller::telemetry`).
            if let Some(t) = pending.take() {
                // Telemetry goes only to a host that said Hello; a full buffer drops it.
                if controller.connected() {
                    tx_seq = tx_seq.wrapping_add(1);
                    if let Ok(len) = encode(tx_seq, &McuMsg::Telemetry(t), &mut frame) {
                        write_all(&mut usb, &mut serial, &frame[..len]);
                    }
                }
            }
            pending = controller.telemetry(now);
            if pending.is_some() {
                let raw: nb::Result<u16, _> = adc.read(&mut battery_pin);
                if let Ok(raw) = raw {
                    battery_mv = (u32::from(raw) * 3300 * BATTERY_DIVIDER / 4095) as u16;
                }
            }
            let _ = led.set_state(
                botlab_firmware::led::lit(controller.status(), controller.connected(), now).into(),
            );
            // Flash writes stall the CPU for tens of ms: only while the wheels rest.
            let _ = controller.persist(&mut flash);
        }
    }
}

/// One control step, kept out of line so that the RP2040 bench can count its cycles on the
/// real image (`--profile control_step`).
#[inline(never)]
fn control_step<L: Motor, R: Motor>(
    controller: &mut Controller<L, R>,
    now: u64,
    counts: [i32; 2],
    sample: Option<ImuSample>,
    battery_mv: u16,
) {
    controller.step(now, counts, sample, battery_mv);
}

/// Writes a frame, polling USB while the endpoint is busy; gives up after a few tries so a
/// host that stopped reading never stalls the control loop.
fn write_all<B: usb_device::bus::UsbBus>(
    usb: &mut usb_device::device::UsbDevice<'_, B>,
    serial: &mut SerialPort<'_, B>,
    mut bytes: &[u8],
) {
    for _ in 0..8 {
        match serial.write(bytes) {
            Ok(n) if n == bytes.len() => return,
            Ok(n) => bytes = &bytes[n..],
            Err(_) => {}
        }
        usb.poll(&mut [serial]);
    }
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    // Motor driver to standby straight through SIO's GPIO_OUT_CLR, whatever state the
    // program was in; the hardware watchdog then resets the chip.
    // SAFETY: a single write to a set/clear register has no effect beyond that pin.
    unsafe { core::ptr::write_volatile(0xd000_0018 as *mut u32, 1 << STBY_PIN) };
    loop {
        cortex_m::asm::nop();
    }
}
