// The link layer: frame decoding, the command table, the reply cache and executed log that make
// every command run exactly once, and flow control. Runs in the main loop, outside interrupts.
#include "hostlink.h"

#include <avr/pgmspace.h>
#include <stddef.h>
#include <string.h>

#include "commands.h"
#include "config.h"
#include "control.h"
#include "uart.h"

extern "C" {
#include "tsa/frame.h"
#include "tsa/status.h"
}

namespace hostlink {

// The reply payload: handlers build it in place, and reply() writes the frame around it straight
// into the TX ring (uart::write_frame).
static_assert(sizeof(ReplyPayload) <= TSA_FRAME_MAX_PAYLOAD, "a reply payload fits a frame");
ReplyPayload out;

namespace {

// A cached reply is an ACK or NAK (every command with an effect answers with one), kept as its
// type and payload: a re-send encodes the frame again (the same SEQ, so the same bytes). Longer
// replies answer queries (STATUS, PARAMS, DIAG, MODELS): their slot keeps len 0 and a re-send
// runs the query again, so a slot needs only an ACK's payload.
const uint8_t REPLY_CACHE_PAYLOAD = sizeof(tsa_msg_ack_t);
static_assert(sizeof(tsa_msg_nak_t) <= sizeof(tsa_msg_ack_t), "a NAK fits a reply slot");

struct ReplySlot {  // last replies, re-sent for a repeated sequence number
    uint8_t reply_type;  // 0: slot unused
    uint8_t seq;
    uint8_t cmd_type;
    uint8_t len;         // payload bytes; 0: a query's reply, not kept (answered afresh)
    uint16_t cmd_crc;    // low half of the command frame's CRC-32: a retransmission is byte-identical
    uint8_t payload[REPLY_CACHE_PAYLOAD];
};

// The last commands run, by (SEQ, frame CRC; the CRC covers SEQ, TYPE and payload): a copy that
// arrives after its reply left the cache (a copy delayed past TSA_LINK_REPLY_CACHE - 1 newer
// commands by a transport that reorders) is recognised and dropped, not run again. 3 bytes a
// command instead of a reply slot's 25.
struct ExecutedLog {
    uint8_t used;  // entries filled since boot or the last PING
    uint8_t next;
    uint8_t seq[TSA_LINK_EXECUTED_LOG];
    uint16_t crc[TSA_LINK_EXECUTED_LOG];
};

// One row per command, indexed by ID - 1 (tsa/messages.h keeps the command IDs dense), in flash.
struct Command {
    commands::Handler handler;
    uint8_t size;  // payload bytes
    uint8_t kind;  // TSA_MSG_KIND_SESSION / QUERY / EFFECT
};
#define FW_COMMAND_ROW(NAME, name, id, payload, kind, reply) \
    TSA_MSG_IF_COMMAND_##kind({commands::cmd_##name, TSA_MSG_SIZE_##payload(name), TSA_MSG_KIND_##kind},)
const Command COMMANDS[TSA_MSG_COMMAND_COUNT] PROGMEM = {TSA_MESSAGES(FW_COMMAND_ROW)};

// The decoder and the command it holds, in one place: a complete frame stays in the decoder's
// buffer (tsa_frame_decoder_feed_held) until it is handled, and handlers read the payload there
// (union type punning, which GCC defines), with no copy of up to 96 bytes per frame (~500 cycles;
// at 1 kHz streaming ~100 a tick) and no second frame buffer.
union Link {
    tsa_frame_decoder_t decoder;
    struct {
        uint8_t header[TSA_FRAME_HEADER_BYTES];  // SYNC0 SYNC1 LEN SEQ TYPE
        commands::Payload cmd;
    } view;
};
static_assert(offsetof(tsa_frame_decoder_t, buf) == 0, "the held frame starts the decoder");
static_assert(sizeof(((Link *)0)->view.cmd) <= TSA_FRAME_MAX_PAYLOAD, "commands fit a payload");
Link link;
tsa_frame_decoder_t &decoder = link.decoder;
// The held frame's fields (tsa/frame.h layout), valid while it is handled.
inline uint8_t frame_len() { return decoder.buf[2]; }
inline uint8_t frame_seq() { return decoder.buf[3]; }
inline uint8_t frame_type() { return decoder.buf[4]; }
ReplySlot replies[TSA_LINK_REPLY_CACHE];  // 2 W - 1: a re-send is recognised whatever ran since
ExecutedLog executed_log;
uint32_t commands_executed;  // commands run (each once): the host's count of commands sent checks it
uint32_t stale_frames;       // copies of commands run before whose reply was gone: dropped
bool reply_not_cached;  // a query sent again, or PING: answer, but do not take a cache slot
uint8_t reply_next;
uint32_t duplicates;
uint32_t last_rx_tick;
uint16_t rx_timeout_ticks = 3;       // FW_RX_IDLE_TIMEOUT_US in ticks (at least 2)
uint16_t line_counts_per_byte = 20;  // timer 1 counts (0.5 us) per byte on the line: 20 at 1 Mbaud, 8N1
// Low half of the CRC-32 of the command frame being handled: with SEQ (and TYPE) it tells a copy
// from a new command. The full CRC is the decoder's check; 16 bits are kept to save RAM (the SEQ of
// the last 16 commands already differ, the CRC only guards against a host that restarted without PING).
uint16_t frame_crc;

bool ran_before(uint8_t seq, uint16_t crc)
{
    for (uint8_t i = 0; i < executed_log.used; ++i) {
        if (executed_log.seq[i] == seq && executed_log.crc[i] == crc) {
            return true;
        }
    }
    return false;
}

void note_run(uint8_t seq, uint16_t crc)
{
    executed_log.seq[executed_log.next] = seq;
    executed_log.crc[executed_log.next] = crc;
    executed_log.next = (uint8_t)((executed_log.next + 1u) % TSA_LINK_EXECUTED_LOG);
    if (executed_log.used < TSA_LINK_EXECUTED_LOG) {
        executed_log.used++;
    }
    commands_executed++;
}

// A (re)connecting host (PING): its sequence numbers start again, so the reply cache and the
// commands run are forgotten.
void forget_session()
{
    for (uint8_t i = 0; i < TSA_LINK_REPLY_CACHE; ++i) {
        replies[i].reply_type = 0;
    }
    executed_log.used = 0;
    executed_log.next = 0;
}

void handle_frame()
{
    control::lease_renew();  // any valid frame keeps the lease
    const uint8_t *crc = &decoder.buf[TSA_FRAME_HEADER_BYTES + frame_len()];  // least significant byte first
    frame_crc = (uint16_t)(crc[0] | (uint16_t)crc[1] << 8);
    reply_not_cached = false;
    uint8_t index = (uint8_t)(frame_type() - 1u);
    if (index >= TSA_MSG_COMMAND_COUNT) {
        nak(TSA_ERR_RANGE);  // unknown message type
        return;
    }
    const Command *command = &COMMANDS[index];
    if (frame_len() != pgm_read_byte(&command->size)) {
        nak(TSA_ERR_SIZE);
        return;
    }
    uint8_t kind = pgm_read_byte(&command->kind);
    if (kind == TSA_MSG_KIND_SESSION) {
        forget_session();
        reply_not_cached = true;  // always answered afresh
    } else {
        for (uint8_t i = 0; i < TSA_LINK_REPLY_CACHE; ++i) {
            const ReplySlot &slot = replies[i];
            if (slot.reply_type != 0 && slot.seq == frame_seq() && slot.cmd_type == frame_type() &&
                slot.cmd_crc == frame_crc) {
                duplicates++;
                if (slot.len == 0) {
                    reply_not_cached = true;  // a query: run it again below
                    break;
                }
                uart::write_frame(slot.seq, slot.reply_type, slot.payload, slot.len);  // the same reply again; not executed twice
                return;
            }
        }
        if (!reply_not_cached) {
            if (ran_before(frame_seq(), frame_crc)) {
                if (kind != TSA_MSG_KIND_QUERY) {
                    stale_frames++;  // run already, its reply is gone: no reply (the host has moved on)
                    return;
                }
                duplicates++;
                reply_not_cached = true;
            } else {
                note_run(frame_seq(), frame_crc);
            }
        }
    }
    commands::Handler handler = (commands::Handler)pgm_read_word(&command->handler);
    handler(link.view.cmd);
}

// One step of service_link: decode what has arrived (at most *budget bytes, taken off it),
// handle a complete frame. false: wait for bytes, or the budget is spent.
bool service_one(uint16_t *budget)
{
    int ready = 0;
    if (decoder.scan < decoder.n) {
        tsa_frame_decoder_poll_held(&decoder, &ready);  // bytes left over after a resync first
    }
    if (!ready) {
        // Feed only once the bytes that can complete the frame in progress are all here:
        // chasing bytes as they trickle in would keep the CPU awake for the whole frame.
        // (The RX ISR wakes the main loop when that many bytes are waiting.)
        uint8_t need = tsa_frame_decoder_needed(&decoder);
        if (uart::rx_count() < (need == 0 ? 1u : need)) {
            return false;
        }
        const uint8_t *bytes;
        uint16_t available = uart::rx_peek(&bytes);
        if (available > *budget) {
            available = *budget;
        }
        if (available > FW_RX_DECODE_CHUNK) {
            available = FW_RX_DECODE_CHUNK;
        }
        if (available == 0) {
            return false;
        }
        size_t used = 0;
        tsa_frame_decoder_feed_held(&decoder, bytes, available, &used, &ready);
        uart::rx_consume((uint16_t)used);
        *budget = (uint16_t)(*budget - used);
        last_rx_tick = control::tick_count();
    }
    if (ready) {
        handle_frame();
        tsa_frame_decoder_release(&decoder);  // handled: the bytes after it are the next frame's
    }
    return true;
}

// TX room a command must leave, besides its reply, for the telemetry frame due next: the frame's
// bytes less those the line sends until then (a reply sits in the ring until the line has sent it,
// and at 250 kbaud that takes 4 ms). Without it a command started on a ring still busy with the
// last reply could leave the next frame no room, and that frame would be dropped.
uint8_t telemetry_room_wanted()
{
    const uint8_t frame_bytes = sizeof(tsa_msg_telemetry_t) + TSA_FRAME_OVERHEAD;
    uint32_t counts = control::counts_to_next_telemetry();
    if (counts >= (uint32_t)frame_bytes * line_counts_per_byte) {
        return 0;  // the usual case, without a division (each main-loop pass asks)
    }
    return (uint8_t)(frame_bytes - (uint16_t)counts / line_counts_per_byte);
}

}  // namespace

void init(uint32_t baud, uint16_t tick_period_us)
{
    line_counts_per_byte = (uint16_t)(10UL * (F_CPU / FW_TIMER1_CYCLES_PER_COUNT) / baud);
    tsa_frame_decoder_init(&decoder);
    set_tick_period(tick_period_us);
}

void set_tick_period(uint16_t tick_period_us)
{
    uint32_t ticks = FW_RX_IDLE_TIMEOUT_US / tick_period_us;
    rx_timeout_ticks = (uint16_t)(ticks < 2 ? 2 : ticks);
}

// Encode a reply, queue it and keep it in the reply cache (unless reply_not_cached).
void reply(uint8_t type, const void *payload, uint8_t len)
{
    if (!uart::write_frame(frame_seq(), type, (const uint8_t *)payload, len)) {
        return;  // (space was checked before the frame was taken; only a payload over 96 B fails)
    }
    if (!reply_not_cached) {
        ReplySlot &slot = replies[reply_next];
        slot.reply_type = type;
        slot.seq = frame_seq();
        slot.cmd_type = frame_type();
        slot.cmd_crc = frame_crc;
        slot.len = len <= REPLY_CACHE_PAYLOAD ? len : 0;
        if (slot.len != 0) {
            memcpy(slot.payload, payload, len);
        }
        reply_next = (uint8_t)((reply_next + 1u) % TSA_LINK_REPLY_CACHE);
    }
}

void nak(uint8_t error, uint8_t field, uint8_t block)
{
    out.nak.cmd_type = frame_type();
    out.nak.error = error;
    out.nak.field = field;
    out.nak.block = block;
    out.nak.next_row = commands::stream_next_row;
    uint32_t tick;
    control::take_effect(&tick, &out.nak.free_slots);
    reply(TSA_MSG_ID_NAK, &out.nak, sizeof(out.nak));
}

void ack()
{
    out.ack.cmd_type = frame_type();
    out.ack.reserved = 0;
    control::take_effect(&out.ack.tick, &out.ack.free_slots);  // when the command took effect
    out.ack.next_row = commands::stream_next_row;
    out.ack.reserved2 = 0;
    reply(TSA_MSG_ID_ACK, &out.ack, sizeof(out.ack));
}

uint8_t rx_bytes_needed() { return tsa_frame_decoder_needed(&decoder); }

uint16_t reply_room_wanted() { return TSA_FRAME_MAX_BYTES + telemetry_room_wanted(); }

// Parse received bytes while the TX ring can take a full reply and that telemetry room (flow
// control without blocking: the command waits in the RX ring until the line has sent enough).
// Bounded: at most 16 frames and FW_RX_DECODE_BYTES_PER_PASS bytes per pass, and no further piece
// once a tick period has passed, so the watchdog is fed and the EEPROM save advances whatever the
// line brings; the rest waits for the next pass.
void service_link()
{
    uint16_t bytes_left = FW_RX_DECODE_BYTES_PER_PASS;
    for (uint8_t frames = 0; frames < 16; ++frames) {
        if (!uart::claim_reply_room(TSA_FRAME_MAX_BYTES, telemetry_room_wanted())) {
            return;
        }
        bool more = service_one(&bytes_left);
        uart::release_reply_room();
        if (!more || control::pass_spanned_a_tick()) {
            break;
        }
    }
    if (tsa_frame_decoder_pending(&decoder) != 0 &&
        (uint32_t)(control::tick_count() - last_rx_tick) > rx_timeout_ticks) {
        tsa_frame_decoder_timeout(&decoder);
    }
}

void status_counters(tsa_msg_status_t *s)
{
    s->frames_ok = decoder.stats.frames_ok;
    s->crc_errors = decoder.stats.crc_errors;
    s->length_errors = decoder.stats.length_errors;
    s->truncated = decoder.stats.truncated;
    s->duplicates = duplicates;
    s->commands_executed = commands_executed;
    s->stale_frames = stale_frames;
}

}  // namespace hostlink
