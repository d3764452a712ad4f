//! Quadrature counting by GPIO edge interrupts: every edge of either channel of a wheel runs
//! the core's [`Quadrature`] state machine on both channels' levels, which also counts the
//! illegal transitions that noise or a missed edge produce.

use core::cell::RefCell;

use botlab_firmware::encoder::{CountSource, Quadrature};
use critical_section::Mutex;
use embedded_hal::digital::InputPin;
use rp2040_hal::gpio::{DynPinId, FunctionSioInput, Interrupt, Pin, PullUp};
use rp2040_hal::pac::interrupt;

/// An encoder input pin.
pub type EncoderPin = Pin<DynPinId, FunctionSioInput, PullUp>;

struct Wheel {
    a: EncoderPin,
    b: EncoderPin,
    quad: Quadrature,
}

static WHEELS: Mutex<RefCell<Option<[Wheel; 2]>>> = Mutex::new(RefCell::new(None));

/// Takes the four pins (left A, left B, right A, right B), enables their edge interrupts and
/// unmasks IO_IRQ_BANK0.
pub fn start(pins: [EncoderPin; 4]) {
    let [la, lb, ra, rb] = pins;
    let mut wheels = [(la, lb), (ra, rb)].map(|(a, b)| Wheel {
        a,
        b,
        quad: Quadrature::new(),
    });
    for w in &mut wheels {
        let (a, b) = (
            w.a.is_high().unwrap_or(false),
            w.b.is_high().unwrap_or(false),
        );
        w.quad.update(a, b);
        for p in [&w.a, &w.b] {
            p.set_interrupt_enabled(Interrupt::EdgeHigh, true);
            p.set_interrupt_enabled(Interrupt::EdgeLow, true);
        }
    }
    critical_section::with(|cs| WHEELS.borrow_ref_mut(cs).replace(wheels));
    // SAFETY: the handler below only touches WHEELS inside a critical section.
    unsafe { cortex_m::peripheral::NVIC::unmask(rp2040_hal::pac::Interrupt::IO_IRQ_BANK0) };
}

/// Cumulative counts (left, right) and illegal transitions seen (left, right).
pub fn counts() -> ([i32; 2], [u32; 2]) {
    critical_section::with(|cs| match WHEELS.borrow_ref_mut(cs).as_mut() {
        Some(w) => (
            [w[0].quad.count(), w[1].quad.count()],
            [w[0].quad.illegal(), w[1].quad.illegal()],
        ),
        None => ([0; 2], [0; 2]),
    })
}

#[interrupt]
fn IO_IRQ_BANK0() {
    critical_section::with(|cs| {
        let mut wheels = WHEELS.borrow_ref_mut(cs);
        let Some(wheels) = wheels.as_mut() else {
            return;
        };
        for w in wheels.iter_mut() {
            let mut edge = false;
            for p in [&mut w.a, &mut w.b] {
                for irq in [Interrupt::EdgeHigh, Interrupt::EdgeLow] {
                    if p.interrupt_status(irq) {
                        p.clear_interrupt(irq);
                        edge = true;
                    }
                }
            }
            if edge {
                let (a, b) = (
                    w.a.is_high().unwrap_or(false),
                    w.b.is_high().unwrap_or(false),
                );
                w.quad.update(a, b);
            }
        }
    });
}
