#include "motor.h"

#include <avr/io.h>
#include <util/atomic.h>

#include "pins.h"
#include "tsa/messages.h"
#include "tsa/params.h"

namespace {

// One DRV8871 input on an output-compare pin. COM bits disconnected + PORT level give clean
// constant low (coast) or high (brake/100 %); COM = 2 (non-inverting) gives the PWM, whose duty
// in fast PWM is (OCR + 1) / (TOP + 1).
__attribute__((always_inline)) inline void pin_level(volatile uint8_t &tccra, uint8_t com1_bit, volatile uint8_t &port, uint8_t bit, bool high)
{
    tccra = (uint8_t)(tccra & ~(_BV(com1_bit) | _BV(com1_bit - 1)));
    if (high) {
        port |= _BV(bit);
    } else {
        port &= (uint8_t)~_BV(bit);
    }
}

__attribute__((always_inline)) inline void pin_pwm(volatile uint8_t &tccra, uint8_t com1_bit, volatile uint16_t &ocr, volatile uint8_t &port,
                    uint8_t bit, uint16_t duty)
{
    if (duty == 0) {
        pin_level(tccra, com1_bit, port, bit, false);
    } else if (duty > PWM_TOP) {
        pin_level(tccra, com1_bit, port, bit, true);
    } else {
        ocr = (uint16_t)(duty - 1u);
        tccra = (uint8_t)((tccra & ~_BV(com1_bit - 1)) | _BV(com1_bit));
    }
}

// One channel's two inputs, from the pin table (pins.h): in1/in2 duties in counts 0..PWM_TOP+1.
#define FW_SET_INPUTS(ch, t1, u1, p1, b1, t2, u2, p2, b2)                    \
    case ch:                                                                 \
        pin_pwm(TCCR##t1##A, COM##t1##u1##1, OCR##t1##u1, PORT##p1, b1, in1); \
        pin_pwm(TCCR##t2##A, COM##t2##u2##1, OCR##t2##u2, PORT##p2, b2, in2); \
        break;

uint8_t g2_channels;  // bit c: channel c drives a G2 (PWM on IN1's pin, DIR on IN2's)
uint8_t g2_awake;     // bit c: the G2 of channel c is awake (its SLP line high)
uint8_t g2_awake_seen;  // g2_awake at the previous g2_faults: awake a whole tick

// SLP of a G2 channel (interrupts off): high wakes the driver, low puts it to sleep (coast).
void set_sleep_locked(uint8_t channel, bool awake)
{
    uint8_t bit = (uint8_t)(1u << channel);
    if (awake) {
        PIN_G2_PORT |= (uint8_t)_BV(PIN_G2_SLP(channel));
        g2_awake |= bit;
    } else {
        PIN_G2_PORT &= (uint8_t)~_BV(PIN_G2_SLP(channel));
        g2_awake &= (uint8_t)~bit;
    }
}

void set_inputs(uint8_t channel, uint16_t in1, uint16_t in2)
{
    // A TCCRnA is shared between two channels: keep the read-modify-write uninterrupted.
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        switch (channel) {
            PIN_MOTOR_CHANNELS(FW_SET_INPUTS)
        default:
            break;
        }
    }
}

void timer_fast_pwm14(volatile uint8_t &tccra, volatile uint8_t &tccrb, volatile uint16_t &icr)
{
    tccra = _BV(WGM31);                          // WGMn1 (same bit positions on timers 3/4/5)
    icr = PWM_TOP;
    tccrb = _BV(WGM33) | _BV(WGM32) | _BV(CS30); // WGMn3:2, prescaler 1
}

}  // namespace

namespace motor {

// The bridge inputs start low (coast) and become outputs; then the timers start their PWM.
#define FW_PIN_LOW(ch, t1, u1, p1, b1, t2, u2, p2, b2) \
    PORT##p1 &= (uint8_t)~_BV(b1);                     \
    PORT##p2 &= (uint8_t)~_BV(b2);
#define FW_PIN_OUTPUT(ch, t1, u1, p1, b1, t2, u2, p2, b2) \
    DDR##p1 |= _BV(b1);                                   \
    DDR##p2 |= _BV(b2);
#define FW_PWM_TIMER(t) timer_fast_pwm14(TCCR##t##A, TCCR##t##B, ICR##t);

void init()
{
    PIN_MOTOR_CHANNELS(FW_PIN_LOW)
    PIN_MOTOR_CHANNELS(FW_PIN_OUTPUT)
    PIN_PWM_TIMERS(FW_PWM_TIMER)
}

// A G2 channel: PWM = |duty| on the IN1 pin, DIR on the IN2 pin held as a level (PWM_TOP + 1:
// always high). PWM 0 brakes low while the driver is awake; asleep (SLP low) it coasts.
#define FW_G2_LEVEL(ch, t1, u1, p1, b1, t2, u2, p2, b2)              \
    case ch:                                                         \
        pin_level(TCCR##t2##A, COM##t2##u2##1, PORT##p2, b2, reverse); \
        pin_pwm(TCCR##t1##A, COM##t1##u1##1, OCR##t1##u1, PORT##p1, b1, pwm); \
        break;

void set_g2(uint8_t channel, uint16_t pwm, bool reverse, bool awake)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        switch (channel) {
            PIN_MOTOR_CHANNELS(FW_G2_LEVEL)
        default:
            break;
        }
        set_sleep_locked(channel, awake);  // after PWM and DIR: the driver wakes to their levels
    }
}

void drive(uint8_t channel, int16_t duty)
{
    if (channel < TSA_NUM_CHANNELS && (g2_channels & (1u << channel))) {
        set_g2(channel, (uint16_t)(duty >= 0 ? duty : -duty), duty < 0, true);  // duty 0: brakes low
        return;
    }
    if (duty >= 0) {
        set_inputs(channel, (uint16_t)duty, 0);
    } else {
        set_inputs(channel, 0, (uint16_t)(-duty));
    }
}

void coast(uint8_t channel)
{
    if (channel < TSA_NUM_CHANNELS && (g2_channels & (1u << channel))) {
        set_g2(channel, 0, false, false);  // asleep: its outputs high impedance
        return;
    }
    set_inputs(channel, 0, 0);
}

void brake(uint8_t channel)
{
    if (channel < TSA_NUM_CHANNELS && (g2_channels & (1u << channel))) {
        set_g2(channel, 0, false, true);  // awake, PWM low: the G2 brakes low
        return;
    }
    set_inputs(channel, PWM_TOP + 1u, PWM_TOP + 1u);
}

void set_driver(uint8_t channel, uint8_t driver)
{
    if (channel >= TSA_NUM_CHANNELS) {
        return;
    }
    uint8_t bit = (uint8_t)(1u << channel);
    uint8_t was = g2_channels & bit;
    uint8_t now = driver == TSA_DRIVER_G2 ? bit : 0;
    if (was == now) {
        return;
    }
    set_inputs(channel, 0, 0);  // both lines low before the pins change meaning
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        g2_channels = (uint8_t)((g2_channels & ~bit) | now);
        uint8_t slp = (uint8_t)_BV(PIN_G2_SLP(channel)), flt = (uint8_t)_BV(PIN_G2_FLT(channel));
        g2_awake_seen &= (uint8_t)~bit;
        // a new G2 stays awake with PWM low (braking), as with SLP unconnected: its CS line
        // keeps its offset; another driver's SLP pin is let go
        set_sleep_locked(channel, now != 0);
        if (now) {
            PIN_G2_DDR |= slp;
            PIN_G2_DDR &= (uint8_t)~flt;
            PIN_G2_PORT |= flt;                   // FLT: input with the pull-up (open drain)
        } else {
            PIN_G2_DDR &= (uint8_t)~(slp | flt);  // both lines back to plain inputs
            PIN_G2_PORT &= (uint8_t)~flt;
        }
    }
}

static_assert(PIN_G2_FLT(0) == 4 && PIN_G2_FLT(3) == 7, "FLT of channel c is bit 4 + c: one shift reads all four");

uint8_t g2_faults()
{
    if (g2_channels == 0) {
        return 0;
    }
    uint8_t low = (uint8_t)((uint8_t)~PIN_G2_PIN >> 4);  // bit c: channel c's FLT line low
    // awake now and at the previous tick: a driver just woken gets a tick to settle its FLT line
    uint8_t faulted = (uint8_t)(low & g2_channels & g2_awake & g2_awake_seen);
    g2_awake_seen = g2_awake;
    return faulted;
}

uint8_t g2_awake_mask() { return (uint8_t)(g2_awake & g2_channels); }

void coast_all()
{
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        coast(c);
    }
}

}  // namespace motor
