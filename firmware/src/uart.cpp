#include "uart.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <string.h>
#include <util/atomic.h>

#include "config.h"
#include "isr_asm.h"
#include "wake.h"

extern "C" {
#include "tsa/crc32.h"
#include "tsa/frame.h"
}

extern "C" {
// The TX ring, named for the UDRE ISR's assembly below. 256 bytes: uint8_t indices wrap by themselves.
uint8_t fw_tx_buf[FW_TX_RING_BYTES];
volatile uint8_t fw_tx_head;  // written by the main loop
volatile uint8_t fw_tx_tail;  // written by the UDRE ISR
}
static_assert(FW_TX_RING_BYTES == 256u, "the TX ring's indices are uint8_t and wrap by themselves");

namespace {
uint8_t rx_buf[FW_RX_RING_BYTES];
volatile uint16_t rx_head;  // written by the RX ISR
volatile uint16_t rx_tail;  // written by the main loop
volatile uint16_t rx_lost;  // widened by overruns() (the ISR stays short)
uint16_t rx_max;
volatile uint8_t rx_wake_at = 1;  // wake the main loop once this many bytes wait
// Writers (the main loop's replies, the tick's telemetry) reserve ring bytes, fill them, then
// commit; fw_tx_head (what the UDRE ISR sends up to) moves once no reservation is unfilled.
volatile uint8_t tx_reserved;  // end of the reserved bytes
volatile uint8_t tx_writers;   // reservations not yet committed (the tick can nest in one)
// Room the main loop holds for the reply of the command it is handling (claim_reply_room): the
// tick's telemetry leaves it free; the main loop's own writers take it.
volatile uint8_t reply_claim;
uint8_t unsolicited_seq;       // SEQ of BOOT and telemetry frames
}  // namespace

// One interrupt per received byte (~20,000 a second while streaming at 1 kHz). Hand-written
// (72 cycles with entry and reti; the compiler's would save 13 registers): it nests in the control
// tick, so every cycle here stretches a tick that a frame arrives in. Four registers; the byte is
// stored at head before the ring-full test (the slot at head is the one a full ring keeps free, so
// a dropped byte overwrites nothing unread), and Z's post-increment gives head + 1. The logic:
//   status = UCSR0A; byte = UDR0; DOR0: rx_lost++; rx_buf[head] = byte;
//   next = (head + 1) & (RING - 1); next == tail: rx_lost++ (ring full, byte dropped); else
//   head = next, and wake the main loop once (next - tail) & (RING - 1) >= rx_wake_at.
static_assert(FW_RX_RING_BYTES == 512u, "the RX ISR's index mask is 0x1FF");
ISR(USART0_RX_vect, ISR_NAKED)
{
    asm volatile(
        FW_ISR_SAVE_R24_R25_Z
        "lds r24, %[ucsra]\n\t"
        "lds r25, %[udr]\n\t"
        "sbrc r24, %[dor]\n\t"
        "rjmp 5f\n"
        "1:\n\t"
        "lds r30, %[head]\n\t"
        "lds r31, %[head]+1\n\t"
        "subi r30, lo8(-(%[buf]))\n\t"
        "sbci r31, hi8(-(%[buf]))\n\t"
        "st Z+, r25\n\t"
        "subi r30, lo8(%[buf])\n\t"  // Z = head + 1
        "sbci r31, hi8(%[buf])\n\t"
        "andi r31, 0x01\n\t"  // Z = next
        "lds r24, %[tail]\n\t"
        "lds r25, %[tail]+1\n\t"
        "cp r30, r24\n\t"
        "cpc r31, r25\n\t"
        "breq 3f\n\t"
        "sts %[head]+1, r31\n\t"
        "sts %[head], r30\n\t"
        "sub r30, r24\n\t"  // waiting = next - tail
        "sbc r31, r25\n\t"
        "andi r31, 0x01\n\t"
        "brne 2f\n\t"  // 256 or more waiting: above any (8-bit) threshold
        "lds r24, %[wake_at]\n\t"
        "cp r30, r24\n\t"
        "brlo 4f\n"
        "2:\n\t"
        "ldi r24, 1\n\t"
        "sts fw_wake_flag, r24\n\t"
        "rjmp 4f\n"
        "5:\n\t"  // data overrun: rx_lost++, then store the byte
        "lds r30, %[lost]\n\t"
        "lds r31, %[lost]+1\n\t"
        "adiw r30, 1\n\t"
        "sts %[lost]+1, r31\n\t"
        "sts %[lost], r30\n\t"
        "rjmp 1b\n"
        "3:\n\t"  // ring full: the byte is lost
        "lds r30, %[lost]\n\t"
        "lds r31, %[lost]+1\n\t"
        "adiw r30, 1\n\t"
        "sts %[lost]+1, r31\n\t"
        "sts %[lost], r30\n"
        "4:\n\t"
        FW_ISR_RESTORE_R24_R25_Z_RETI
        :
        : [ucsra] "n"(_SFR_MEM_ADDR(UCSR0A)), [udr] "n"(_SFR_MEM_ADDR(UDR0)), [dor] "n"(DOR0),
          [lost] "i"(&rx_lost), [head] "i"(&rx_head), [tail] "i"(&rx_tail), [buf] "i"(rx_buf),
          [wake_at] "i"(&rx_wake_at));
}

// One interrupt per byte sent (the USART buffers one byte): at 1 kHz telemetry that is ~65,000
// a second, so the ISR is hand-written: 43 cycles with entry and reti. It saves only SREG, r30,
// r31 (the compiler's would also save r0, r1, RAMPZ, r24, r25 and recompute the tail);
// Z = fw_tx_buf + tail, and tail + 1 is recovered from Z's low byte.
ISR(USART0_UDRE_vect, ISR_NAKED)
{
    asm volatile(
        "push r30\n\t"
        "in r30, __SREG__\n\t"
        "push r30\n\t"
        "push r31\n\t"
        "lds r30, fw_tx_tail\n\t"
        "lds r31, fw_tx_head\n\t"
        "cp r30, r31\n\t"
        "breq 1f\n\t"
        "ldi r31, 0\n\t"
        "subi r30, lo8(-(fw_tx_buf))\n\t"
        "sbci r31, hi8(-(fw_tx_buf))\n\t"
        "ld r31, Z\n\t"
        "sts %[udr], r31\n\t"
        "subi r30, lo8(fw_tx_buf - 1)\n\t"  // = tail + 1 (mod 256)
        "sts fw_tx_tail, r30\n\t"
        "rjmp 2f\n"
        "1:\n\t"  // the ring ran empty: stop the interrupt, wake the main loop (room again)
        "lds r30, %[ucsrb]\n\t"
        "andi r30, %[no_udrie]\n\t"
        "sts %[ucsrb], r30\n\t"
        "ldi r30, 1\n\t"
        "sts fw_wake_flag, r30\n"
        "2:\n\t"
        "pop r31\n\t"
        "pop r30\n\t"
        "out __SREG__, r30\n\t"
        "pop r30\n\t"
        "reti\n\t"
        :
        : [udr] "n"(_SFR_MEM_ADDR(UDR0)), [ucsrb] "n"(_SFR_MEM_ADDR(UCSR0B)),
          [no_udrie] "n"(0xFF & ~_BV(UDRIE0)));
}

namespace uart {

void init(uint32_t baud)
{
    // U2X: UBRR = F_CPU / (8 baud) - 1, exact for 1 M (1), 500 k (3) and 250 k (7) at 16 MHz.
    uint16_t ubrr = (uint16_t)(F_CPU / (8UL * baud) - 1UL);
    UBRR0H = (uint8_t)(ubrr >> 8);
    UBRR0L = (uint8_t)ubrr;
    UCSR0A = _BV(U2X0);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);  // 8N1
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

bool read(uint8_t *byte)
{
    uint16_t tail = rx_tail;
    if (tail == rx_head) {  // 16-bit read of rx_head: see the atomic read below
        return false;
    }
    uint16_t head;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { head = rx_head; }
    if (tail == head) {
        return false;
    }
    uint16_t used = (uint16_t)((head - tail) & (FW_RX_RING_BYTES - 1u));
    if (used > rx_max) {
        rx_max = used;  // high-water mark seen by the reader (the ISR stays short)
    }
    *byte = rx_buf[tail];
    rx_tail = (uint16_t)((tail + 1u) & (FW_RX_RING_BYTES - 1u));
    return true;
}

uint16_t rx_count()
{
    uint16_t head;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { head = rx_head; }
    return (uint16_t)((head - rx_tail) & (FW_RX_RING_BYTES - 1u));
}

void set_rx_wake_threshold(uint8_t bytes) { rx_wake_at = bytes == 0 ? 1 : bytes; }

uint16_t rx_peek(const uint8_t **data)
{
    uint16_t head;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { head = rx_head; }
    uint16_t tail = rx_tail;
    uint16_t used = (uint16_t)((head - tail) & (FW_RX_RING_BYTES - 1u));
    if (used > rx_max) {
        rx_max = used;  // high-water mark seen by the reader (the ISR stays short)
    }
    uint16_t to_end = (uint16_t)(FW_RX_RING_BYTES - tail);
    *data = &rx_buf[tail];
    return used < to_end ? used : to_end;
}

void rx_consume(uint16_t n)
{
    rx_tail = (uint16_t)((rx_tail + n) & (FW_RX_RING_BYTES - 1u));  // only the main loop writes rx_tail
}

bool available()
{
    uint16_t head;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { head = rx_head; }
    return head != rx_tail;
}

bool tx_empty() { return fw_tx_head == fw_tx_tail && tx_writers == 0; }

uint16_t tx_free() { return (uint16_t)((FW_TX_RING_BYTES - 1u) - (uint8_t)(tx_reserved - fw_tx_tail)); }

namespace {
// Interrupts off. Reserve n bytes of the ring, keeping `keep_free` more free; false: no room.
inline bool reserve_locked(uint8_t n, uint16_t keep_free, uint8_t *start)
{
    uint16_t free_bytes = (uint16_t)((FW_TX_RING_BYTES - 1u) - (uint8_t)(tx_reserved - fw_tx_tail));
    if (free_bytes < (uint16_t)(n + keep_free)) {
        return false;
    }
    *start = tx_reserved;
    tx_reserved = (uint8_t)(tx_reserved + n);
    tx_writers++;
    return true;
}

// The bytes of a reservation are written: once no writer is left, publish everything reserved
// (a writer interrupted by the tick's telemetry is never overtaken: its bytes come first).
inline void commit()
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        if (--tx_writers == 0) {
            fw_tx_head = tx_reserved;
            UCSR0B |= _BV(UDRIE0);  // read-modify-write shared with the UDRE ISR
        }
    }
}

// n bytes into the ring from `head` on, in at most two contiguous pieces (memcpy: ~7 cycles a
// byte, where a byte loop with the wrapping index takes 16). Returns the index after them.
uint8_t copy_in(uint8_t head, const uint8_t *data, uint8_t n)
{
    uint8_t to_end = (uint8_t)(FW_TX_RING_BYTES - head);  // 0 means 256
    if (to_end == 0 || n <= to_end) {
        memcpy(&fw_tx_buf[head], data, n);
    } else {
        memcpy(&fw_tx_buf[head], data, to_end);
        memcpy(fw_tx_buf, data + to_end, (uint8_t)(n - to_end));
    }
    return (uint8_t)(head + n);
}

// Frame bytes (tsa/frame.h, as tsa_frame_encode lays them out) from `head` on; the CRC runs over
// the caller's contiguous payload, so there is no frame buffer and no second copy.
inline uint32_t frame_crc(uint8_t seq, uint8_t type, const uint8_t *payload, uint8_t len)
{
    const uint8_t header[3] = {len, seq, type};
    return tsa_crc32(tsa_crc32(0, header, sizeof(header)), payload, len);
}

// The header and payload from `head` on; returns the index of the CRC's first byte.
inline uint8_t put_body(uint8_t head, uint8_t seq, uint8_t type, const uint8_t *payload, uint8_t len)
{
    fw_tx_buf[head++] = TSA_FRAME_SYNC0;
    fw_tx_buf[head++] = TSA_FRAME_SYNC1;
    fw_tx_buf[head++] = len;
    fw_tx_buf[head++] = seq;
    fw_tx_buf[head++] = type;
    return copy_in(head, payload, len);
}

inline void put_crc(uint8_t head, uint32_t crc)
{
    static_assert(TSA_FRAME_CRC_BYTES == 4, "CRC-32, least significant byte first");
    fw_tx_buf[head++] = (uint8_t)crc;  // byte by byte: the ring index wraps
    fw_tx_buf[head++] = (uint8_t)(crc >> 8);
    fw_tx_buf[head++] = (uint8_t)(crc >> 16);
    fw_tx_buf[head] = (uint8_t)(crc >> 24);
}

inline void put_frame(uint8_t head, uint8_t seq, uint8_t type, const uint8_t *payload, uint8_t len, uint32_t crc)
{
    put_crc(put_body(head, seq, type, payload, len), crc);
}
}  // namespace

bool claim_reply_room(uint8_t n, uint8_t also_free)
{
    bool ok;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        ok = (uint16_t)((FW_TX_RING_BYTES - 1u) - (uint8_t)(tx_reserved - fw_tx_tail)) >= (uint16_t)(n + also_free);
        reply_claim = ok ? n : 0;
    }
    return ok;
}

void release_reply_room() { reply_claim = 0; }  // one byte: atomic

bool write_frame(uint8_t seq, uint8_t type, const uint8_t *payload, uint8_t len)
{
    if (len > TSA_FRAME_MAX_PAYLOAD) {
        return false;
    }
    uint32_t crc = frame_crc(seq, type, payload, len);  // before the reservation: it holds telemetry back
    uint8_t head;
    bool ok;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        ok = reserve_locked((uint8_t)(len + TSA_FRAME_OVERHEAD), 0, &head);
        reply_claim = 0;  // the main loop's reply takes the room it claimed
    }
    if (!ok) {
        return false;
    }
    put_frame(head, seq, type, payload, len, crc);
    commit();
    return true;
}

bool write_unsolicited(uint8_t type, const uint8_t *payload, uint8_t len, uint16_t keep_free)
{
    if (len > TSA_FRAME_MAX_PAYLOAD) {
        return false;
    }
    uint8_t head, seq = 0;
    bool ok;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        ok = reserve_locked((uint8_t)(len + TSA_FRAME_OVERHEAD), (uint16_t)(keep_free + reply_claim), &head);
        if (ok) {
            seq = unsolicited_seq++;  // BOOT (main loop) and telemetry (tick) share the counter
        }
    }
    if (!ok) {
        return false;
    }
    uint8_t crc_at = put_body(head, seq, type, payload, len);
    // The only writer: the line may start on the header and payload while the CRC is computed
    // (~25 cycles a byte, where the line takes 160 a byte at 1 Mbaud: the CRC's bytes are there
    // long before it needs them; should it get there first, the UDRE ISR stops at fw_tx_head and
    // commit() restarts it). The tick's telemetry frame leaves earlier, less of it in the next tick.
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        if (tx_writers == 1) {
            fw_tx_head = crc_at;
            UCSR0B |= _BV(UDRIE0);
        }
    }
    put_crc(crc_at, frame_crc(seq, type, payload, len));
    commit();
    return true;
}

uint32_t overruns()
{
    static uint32_t total;
    static uint16_t seen;
    uint16_t v;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { v = rx_lost; }
    total += (uint16_t)(v - seen);
    seen = v;
    return total;
}

uint16_t rx_high_water() { return rx_max; }

}  // namespace uart
