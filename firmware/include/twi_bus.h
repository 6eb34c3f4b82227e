// The TWI (I2C) master shared by the bus's devices (ADS1115, BNO080: tsa/rig.h): one
// interrupt-driven transaction at a time, each a whole write or a whole read (START, address,
// bytes, STOP), never blocking. A client claims the idle bus with start(); the TWI ISR runs the
// transaction byte by byte and calls the client's done() from the ISR when it ends (keep it short).
// Who may start when (sensors.cpp: the ADS1115 from the tick, due reads retried each tick;
// imu.cpp: the BNO080 from the main loop) decides how the bus is shared.
#ifndef TSA_FW_TWI_BUS_H
#define TSA_FW_TWI_BUS_H

#include <stdint.h>

namespace twi {

#define FW_TWI_BITRATE_HZ 400000UL  // fast mode (ADS1115 and BNO080 both allow 400 kHz)

// ok: every byte acknowledged as expected; n: bytes transferred (a read's bytes are in buf).
typedef void (*DoneFn)(bool ok, uint8_t n);

void init();  // bit rate (idempotent)
// Claims the bus and starts the transaction if it is idle (and the previous STOP has gone out).
// address: 7-bit; read: read len bytes into buf, else write len bytes from buf. buf must stay
// valid until done() runs. False: the bus is busy, nothing started.
bool start(uint8_t address, bool read, uint8_t *buf, uint8_t len, DoneFn done);
bool busy();

// The control tick holds the bus's events while it runs its control work (hold_events at its
// start, release_events after its timing stamp): between two bus events the master keeps SCL
// low, so a byte done meanwhile waits for the tick's end instead of nesting its interrupt in the
// tick (the bus runs slower by the tick's share of the time; the devices do not mind a held
// clock). A transaction started while held (the tick's ADS1115 read) starts with its interrupt
// held too.
void hold_events();
void release_events();

// One bus event of the transaction in flight, in C (status: TWSR's status bits): the state machine
// the TWI ISR's assembly runs case for case. The ISR calls it for the last byte and the error
// statuses; tests/c/avr_twi_isr.cpp runs it beside the ISR.
void step(uint8_t status);

}  // namespace twi

#endif
