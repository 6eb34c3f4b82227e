// The firmware's TWI ISR (firmware/src/twi_bus.cpp: hand-written assembly for the per-byte
// events, twi::step for the rest) against its C state machine (twi::step) on the ATmega2560 under
// simavr (bench/c/simavr_cycles.c), run by tests/test_fw_twi_isr.py.
//
// Every scenario below is a transaction (twi::start) and the bus events that follow, each event
// a status code put in TWSR through GPIOR1 (the runner's TWI hook; a received byte is written to
// TWDR first). The scenarios run twice: the ISR entered with CALL for each event (the instruction
// after the call is CLI, so the simulated TWI module's own interrupt, raised when its bus finds no
// device, is never taken), then twi::step called for each event. The runner prints the TWDR and
// TWCR writes of both; the test compares them, and the callbacks and buffers below, with each
// other and with its own model of the datasheet's master state machine.
//
// Cycles (GPIOR0 marks, CALL to RETI and the CLI): id 2 START or repeated START, 3 SLA+W or data
// ACKed with a byte left, 4 SLA+R ACKed, 5 byte received with ACK, 6 all written (finish),
// 7 last byte received (finish), 8 an error status (finish). The finishes include done() below.
// GPIOR2 bytes, per run: per scenario start()'s result, then per event 0xD0 | calls of done() so
// far (bit 3: busy()), the last done()'s ok and n, then the scenario's buffer.
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <stdint.h>

#include "twi_bus.h"

#define MARK(id) (GPIOR0 = (uint8_t)(id))

namespace {

struct Event {
    uint8_t status;
    uint8_t rx;    // the byte the device sends (0x50, 0x58)
    uint8_t mark;  // the cycle id of the ISR's path
};

struct Scenario {
    uint8_t address;
    bool read;
    uint8_t len;
    uint8_t buf_offset;  // into an aligned pool: 0xFE puts the buffer across a 256-byte boundary
    Event events[8];     // up to the first with mark 0
};

#define E(s, m) {s, 0, m}
#define RX(s, b, m) {s, b, m}

const Scenario scenarios[] = {
    // three bytes written: START, SLA+W ACK, three data ACKs, the last one ending it
    {0x48, false, 3, 0x10, {E(0x08, 2), E(0x18, 3), E(0x28, 3), E(0x28, 3), E(0x28, 6)}},
    // a repeated START (0x10) as the first event; two bytes
    {0x4B, false, 2, 0x20, {E(0x10, 2), E(0x18, 3), E(0x28, 3), E(0x28, 6)}},
    // SLA+W NACKed (absent or booting device)
    {0x4B, false, 6, 0x30, {E(0x08, 2), E(0x20, 8)}},
    // data NACKed after one byte
    {0x48, false, 3, 0x40, {E(0x08, 2), E(0x18, 3), E(0x28, 3), E(0x30, 8)}},
    // arbitration lost after SLA+W
    {0x48, false, 2, 0x50, {E(0x08, 2), E(0x18, 3), E(0x38, 8)}},
    // bus error straight after START
    {0x48, false, 1, 0x60, {E(0x08, 2), E(0x00, 8)}},
    // no relevant state information (0xF8)
    {0x48, false, 1, 0x60, {E(0x08, 2), E(0xF8, 8)}},
    // a header read of four bytes: ACK, ACK, ACK, NACK
    {0x4B, true, 4, 0x70,
     {E(0x08, 2), E(0x40, 4), RX(0x50, 0x11, 5), RX(0x50, 0x22, 5), RX(0x50, 0x33, 5), RX(0x58, 0x44, 7)}},
    // one byte read: NACKed at once
    {0x48, true, 1, 0x80, {E(0x08, 2), E(0x40, 4), RX(0x58, 0x5A, 7)}},
    // SLA+R NACKed
    {0x4B, true, 4, 0x90, {E(0x08, 2), E(0x48, 8)}},
    // arbitration lost (0x38) during a read
    {0x4B, true, 4, 0x90, {E(0x08, 2), E(0x40, 4), RX(0x50, 0x66, 5), E(0x38, 8)}},
    // the last byte before the buffer is full: done(false, 2)
    {0x48, true, 3, 0xA0, {E(0x08, 2), E(0x40, 4), RX(0x50, 0x77, 5), RX(0x58, 0x88, 7)}},
    // across a 256-byte boundary of the buffer: written, then read
    {0x48, false, 4, 0xFE, {E(0x08, 2), E(0x18, 3), E(0x28, 3), E(0x28, 3), E(0x28, 3), E(0x28, 6)}},
    {0x4B, true, 4, 0xFE,
     {E(0x08, 2), E(0x40, 4), RX(0x50, 0x91, 5), RX(0x50, 0x92, 5), RX(0x50, 0x93, 5), RX(0x58, 0x94, 7)}},
};
const uint8_t n_scenarios = sizeof(scenarios) / sizeof(scenarios[0]);
const uint8_t cargo_len = 28;  // the IMU's longest read, the last scenario: bytes 0xC1, 0xC2, ...

uint8_t pool[512] __attribute__((aligned(256)));
uint8_t done_calls, done_ok, done_n;

void put(uint8_t b) { GPIOR2 = b; }

// Lets the simulated TWI module finish what the last TWCR write started on its own bus (a byte
// is 360 cycles at 400 kHz) before the next event's TWDR and TWSR are set.
void settle()
{
    for (volatile uint16_t k = 0; k < 400u; ++k) {
    }
}

void on_done(bool ok, uint8_t n)
{
    done_calls++;
    done_ok = ok;
    done_n = n;
}

// One bus event: the ISR entered with CALL (isr), else twi::step; then what done() and busy() say.
void event(bool isr, const Event &ev)
{
    if (ev.status == 0x50 || ev.status == 0x58) {
        TWDR = ev.rx;
    }
    GPIOR1 = ev.status;
    if (isr) {
        MARK(ev.mark);
        __asm__ __volatile__("call __vector_39\n\tcli" ::: "memory");
        MARK(0);
    } else {
        twi::step(ev.status);
    }
    settle();
    put((uint8_t)(0xD0 | (twi::busy() ? 0x08 : 0) | done_calls));
}

void transaction(bool isr, uint8_t address, bool read, uint8_t len, uint8_t buf_offset, const Event *events,
                 uint8_t n_events)
{
    uint8_t *buf = pool + buf_offset;
    for (uint16_t k = 0; k < sizeof(pool); ++k) {
        pool[k] = (uint8_t)(0xE0 ^ k);  // a write's bytes; what a read leaves alone
    }
    done_calls = 0;
    done_ok = 0xFF;
    done_n = 0xFF;
    put(twi::start(address, read, buf, len, on_done));
    for (uint8_t e = 0; e < n_events; ++e) {
        event(isr, events[e]);
    }
    put(done_ok);
    put(done_n);
    for (uint8_t k = 0; k < len; ++k) {
        put(buf[k]);
    }
}

void run(bool isr)
{
    for (uint8_t s = 0; s < n_scenarios; ++s) {
        const Scenario &sc = scenarios[s];
        uint8_t n = 0;
        while (n < sizeof(sc.events) / sizeof(sc.events[0]) && sc.events[n].mark != 0) {
            n++;
        }
        transaction(isr, sc.address, sc.read, sc.len, sc.buf_offset, sc.events, n);
    }
    Event cargo[cargo_len + 2];
    cargo[0] = Event{0x08, 0, 2};
    cargo[1] = Event{0x40, 0, 4};
    for (uint8_t k = 0; k < cargo_len; ++k) {
        bool last = k + 1u == cargo_len;
        cargo[k + 2] = Event{(uint8_t)(last ? 0x58 : 0x50), (uint8_t)(0xC1 + k), (uint8_t)(last ? 7 : 5)};
    }
    transaction(isr, 0x4B, true, cargo_len, 0x00, cargo, cargo_len + 2);
    GPIOR1 = 0x01;  // the runs' boundary in the runner's TWI record (no status code has bit 0)
}

}  // namespace

int main()
{
    MARK(1);  // the marker overhead
    MARK(0);
    twi::init();
    run(true);
    run(false);
    cli();
    sleep_cpu();
    return 0;
}
