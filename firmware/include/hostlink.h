// The link layer (docs/protocol.md): frames decoded from the UART0 RX ring, each command run
// once through its handler (commands.h) whatever the host re-sends (reply cache, executed log),
// one reply per command, and flow control (a command starts only when the TX ring has room for
// its reply and the next telemetry frame).
#ifndef TSA_FW_HOSTLINK_H
#define TSA_FW_HOSTLINK_H

#include <stdint.h>

extern "C" {
#include "tsa/messages.h"
}

namespace hostlink {

// Boot: the frame decoder, the line's byte time at `baud` and the receive timeout at the tick period.
void init(uint32_t baud, uint16_t tick_period_us);
// A new tick period: the receive timeout in ticks follows it.
void set_tick_period(uint16_t tick_period_us);

// Main loop: decode the bytes received and run the commands while the TX ring has room.
void service_link();
// Bytes the frame being decoded needs before it can complete (0: none in progress).
uint8_t rx_bytes_needed();
// TX room a command must find free before it starts: a full reply and the telemetry room.
uint16_t reply_room_wanted();

// Replies of the command being handled (a handler sends exactly one).
void reply(uint8_t type, const void *payload, uint8_t len);
void ack();
void nak(uint8_t error, uint8_t field = TSA_NO_FIELD, uint8_t block = TSA_NO_FIELD);

// The payload of a reply, built in place by the handler before reply().
#define FW_REPLY_MEMBER_PAYLOAD(name) tsa_msg_##name##_t name;
#define FW_REPLY_MEMBER_EMPTY(name)
#define FW_REPLY_MEMBER(NAME, name, id, payload, kind, reply) \
    TSA_MSG_IF_DEVICE_##kind(FW_REPLY_MEMBER_##payload(name))
union ReplyPayload {
    TSA_MESSAGES(FW_REPLY_MEMBER)
};
extern ReplyPayload out;  // reply() writes the frame around it into the TX ring

// STATUS: the link's counters (frames_ok, crc_errors, length_errors, truncated, duplicates,
// commands_executed, stale_frames) into *s.
void status_counters(tsa_msg_status_t *s);

}  // namespace hostlink

#endif
