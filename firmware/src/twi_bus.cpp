#include "twi_bus.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "isr_asm.h"

namespace {

volatile uint8_t bus_busy;  // a transaction is in flight (the ISR owns the variables below)
uint8_t events_held;        // the tick runs: TWIE stays off (hold_events)
uint8_t sla;                // address byte with R/W bit
uint8_t *data;
uint8_t data_len, data_i;
twi::DoneFn done_fn;

inline void twi_stop() { TWCR = _BV(TWINT) | _BV(TWEN) | _BV(TWSTO); }  // no TWIE: done
inline void twi_next(uint8_t ack) { TWCR = (uint8_t)(_BV(TWINT) | _BV(TWEN) | _BV(TWIE) | (ack ? _BV(TWEA) : 0)); }

void finish(bool ok)
{
    twi_stop();
    twi::DoneFn fn = done_fn;
    bus_busy = 0;
    fn(ok, data_i);
}

}  // namespace

// The master state machine, one step per bus event (the datasheet's status codes).
void twi::step(uint8_t status)
{
    switch (status) {
    case 0x08:  // START sent
    case 0x10:  // repeated START
        TWDR = sla;
        twi_next(0);
        break;
    case 0x18:  // SLA+W acknowledged
    case 0x28:  // data byte acknowledged
        if (data_i < data_len) {
            TWDR = data[data_i++];
            twi_next(0);
        } else {
            finish(true);
        }
        break;
    case 0x40:  // SLA+R acknowledged: ACK every byte but the last
        twi_next(data_i + 1u < data_len);
        break;
    case 0x50:  // byte received, ACK sent
        data[data_i++] = TWDR;
        twi_next(data_i + 1u < data_len);
        break;
    case 0x58:  // last byte received, NACK sent
        data[data_i++] = TWDR;
        finish(data_i == data_len);
        break;
    default:  // NACK on address or data (absent or booting device), arbitration lost, bus error
        finish(false);
        break;
    }
}

// One interrupt per bus event (9 bit times apart: 22.5 us at 400 kHz, up to 44 in a 1 ms tick
// while the IMU reads), most of them nested in the control tick, so the ISR is hand-written: the
// per-byte cases (START or repeated START -> SLA; SLA+W or data ACKed -> the next byte; SLA+R
// ACKed; byte received with ACK) save SREG, r24, r25, r30 and r31 only: 50-72 cycles CALL to
// RETI, the compiler's 104-122. The rest (the last byte written or read, every error status)
// saves the other call-clobbered registers and RAMPZ and calls step(), which finishes the
// transaction and calls the client's done(): 146-166 cycles with a short done(), the compiler's
// 127-145. tests/test_fw_twi_isr.py: the ISR and step() equal to the datasheet's state machine on
// every status path. Labels: 8 START, 28 SLA+W / data ACKed, 40 SLA+R ACKed, 50 byte received,
// 9 TWCR written, 0 return, 1 step(). A received byte is stored at data_i < data_len: the
// previous step ACKed it only then.
ISR(TWI_vect, ISR_NAKED)
{
    asm volatile(
        FW_ISR_SAVE_R24_R25_Z
        "lds r24, %[twsr]\n\t"
        "andi r24, 0xF8\n\t"  // the status (step's argument on the way to 1)
        "cpi r24, 0x50\n\t"   // the most frequent first: a read's bytes
        "breq 50f\n\t"
        "cpi r24, 0x08\n\t"
        "breq 8f\n\t"
        "cpi r24, 0x40\n\t"
        "breq 40f\n\t"
        "cpi r24, 0x28\n\t"
        "breq 28f\n\t"
        "cpi r24, 0x18\n\t"
        "breq 28f\n\t"
        "cpi r24, 0x10\n\t"
        "breq 8f\n\t"
        "rjmp 1f\n"
        "8:\n\t"  // START or repeated START: TWDR = sla, twi_next(0)
        "lds r24, %[sla]\n\t"
        "sts %[twdr], r24\n\t"
        "ldi r24, %[next_nack]\n\t"
        "rjmp 9f\n"
        "28:\n\t"  // SLA+W or data ACKed: TWDR = data[data_i++], twi_next(0); all written: step()
        "lds r25, %[data_i]\n\t"
        "lds r30, %[data_len]\n\t"
        "cp r25, r30\n\t"
        "brsh 1f\n\t"
        "lds r30, %[data]\n\t"
        "lds r31, %[data]+1\n\t"
        "add r30, r25\n\t"
        "brcc 2f\n\t"
        "inc r31\n"
        "2:\n\t"
        "ld r24, Z\n\t"
        "sts %[twdr], r24\n\t"
        "inc r25\n\t"
        "sts %[data_i], r25\n\t"
        "ldi r24, %[next_nack]\n\t"
        "rjmp 9f\n"
        "50:\n\t"  // byte received, ACK sent: data[data_i++] = TWDR, then as 40
        "lds r25, %[data_i]\n\t"
        "lds r30, %[data]\n\t"
        "lds r31, %[data]+1\n\t"
        "add r30, r25\n\t"
        "brcc 3f\n\t"
        "inc r31\n"
        "3:\n\t"
        "lds r24, %[twdr]\n\t"
        "st Z, r24\n\t"
        "inc r25\n\t"
        "sts %[data_i], r25\n"
        "40:\n\t"  // SLA+R ACKed: twi_next(data_i + 1 < data_len)
        "lds r25, %[data_i]\n\t"
        "inc r25\n\t"
        "lds r30, %[data_len]\n\t"
        "ldi r24, %[next_nack]\n\t"
        "cp r25, r30\n\t"
        "brsh 9f\n\t"
        "ldi r24, %[next_ack]\n"
        "9:\n\t"
        "sts %[twcr], r24\n"
        "0:\n\t"
        FW_ISR_RESTORE_R24_R25_Z_RETI
        "1:\n\t"  // step(status) with the rest of the call-clobbered registers saved
        "push r0\n\t"
        "push r1\n\t"
        "in r0, %[rampz]\n\t"
        "push r0\n\t"
        "clr r1\n\t"
        "push r18\n\t"
        "push r19\n\t"
        "push r20\n\t"
        "push r21\n\t"
        "push r22\n\t"
        "push r23\n\t"
        "push r26\n\t"
        "push r27\n\t"
        "call %x[step]\n\t"
        "pop r27\n\t"
        "pop r26\n\t"
        "pop r23\n\t"
        "pop r22\n\t"
        "pop r21\n\t"
        "pop r20\n\t"
        "pop r19\n\t"
        "pop r18\n\t"
        "pop r0\n\t"
        "out %[rampz], r0\n\t"
        "pop r1\n\t"
        "pop r0\n\t"
        "rjmp 0b\n\t"
        :
        : [twsr] "n"(_SFR_MEM_ADDR(TWSR)), [twdr] "n"(_SFR_MEM_ADDR(TWDR)), [twcr] "n"(_SFR_MEM_ADDR(TWCR)),
          [rampz] "n"(_SFR_IO_ADDR(RAMPZ)), [sla] "i"(&sla), [data] "i"(&data), [data_len] "i"(&data_len),
          [data_i] "i"(&data_i), [step] "i"(twi::step), [next_nack] "n"(_BV(TWINT) | _BV(TWEN) | _BV(TWIE)),
          [next_ack] "n"(_BV(TWINT) | _BV(TWEN) | _BV(TWIE) | _BV(TWEA)));
}

namespace twi {

void init()
{
    TWSR = 0;  // prescaler 1
    TWBR = (uint8_t)((F_CPU / FW_TWI_BITRATE_HZ - 16u) / 2u);
}

bool start(uint8_t address, bool read, uint8_t *buf, uint8_t len, DoneFn done)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        if (bus_busy || (TWCR & _BV(TWSTO)) || len == 0) {
            return false;
        }
        bus_busy = 1;
    }
    sla = (uint8_t)((address << 1) | (read ? 1u : 0u));
    data = buf;
    data_len = len;
    data_i = 0;
    done_fn = done;
    TWCR = (uint8_t)(_BV(TWINT) | _BV(TWSTA) | _BV(TWEN) | (events_held ? 0 : _BV(TWIE)));
    return true;
}

// TWCR rewritten with TWINT 0 (writing 1 would clear the flag: the next bus action) and only
// while a transaction is in flight: then no STOP is pending (finish() writes the STOP and
// clears bus_busy in one ISR), so TWSTO is 0 and rewriting cannot send a second STOP. Interrupts
// off: a TWI ISR between the read and the write would have its TWEA undone.
void hold_events()
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        events_held = 1;
        if (bus_busy) {
            TWCR = (uint8_t)(TWCR & ~(_BV(TWIE) | _BV(TWINT)));
        }
    }
}

// A bus event done while held (TWINT set) is served here, as the ISR would: the real TWI
// interrupts as soon as TWIE is set again, but simavr 1.6 raises the TWI interrupt only when the
// event happens, so one that happened with TWIE off would stall the bus there.
void release_events()
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        events_held = 0;
        if (bus_busy) {
            TWCR = (uint8_t)((TWCR & ~_BV(TWINT)) | _BV(TWIE));
            if (TWCR & _BV(TWINT)) {
                twi::step((uint8_t)(TWSR & 0xF8u));
            }
        }
    }
}

bool busy() { return bus_busy != 0; }

}  // namespace twi
