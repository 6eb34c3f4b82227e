// UART0 link: RX ISR fills a ring that the main loop parses; TX ring drained by the UDRE ISR.
#ifndef TSA_FW_UART_H
#define TSA_FW_UART_H

#include <stdint.h>

namespace uart {
void init(uint32_t baud);
// Next received byte; false when none.
bool read(uint8_t *byte);
// Contiguous received bytes (up to the ring's end): *data points at them; then rx_consume(n).
uint16_t rx_peek(const uint8_t **data);
void rx_consume(uint16_t n);
bool available();  // a received byte is waiting
uint16_t rx_count();  // bytes waiting
// The RX ISR wakes the main loop once this many bytes wait (1 = every byte).
void set_rx_wake_threshold(uint8_t bytes);
// Queue a whole frame (tsa/frame.h layout, as tsa_frame_encode makes it) without a frame buffer:
// all or nothing, false when the ring lacks len + TSA_FRAME_OVERHEAD bytes. Never blocks.
bool write_frame(uint8_t seq, uint8_t type, const uint8_t *payload, uint8_t len);
// Main loop: hold n bytes of the TX ring for the reply of the command about to be handled (false:
// not n + also_free bytes free; nothing is held then). write_frame() takes the held room;
// release_reply_room() returns it when no reply was written. The tick's telemetry never takes
// held room, so a checked reply always fits, and telemetry needs only its own bytes when no
// command is being handled. also_free: room the tick may need meanwhile (a telemetry frame).
bool claim_reply_room(uint8_t n, uint8_t also_free);
void release_reply_room();
// The same for an unsolicited frame (BOOT, telemetry) with the device's own sequence counter,
// queued only if `keep_free` bytes (plus any room held for a reply) stay free after it. Safe from the tick ISR: writers reserve
// their bytes atomically and the UART sends them once every writer has committed.
bool write_unsolicited(uint8_t type, const uint8_t *payload, uint8_t len, uint16_t keep_free);
uint16_t tx_free();
bool tx_empty();  // every queued byte has been handed to the UART (UDR0 / shift register)
uint32_t overruns();        // bytes lost: RX ring full or hardware data overrun
uint16_t rx_high_water();   // most bytes ever waiting in the RX ring
}  // namespace uart

#endif
