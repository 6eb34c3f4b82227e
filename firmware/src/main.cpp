// Main loop: boot, link (frame decoding, commands, acknowledgements, telemetry), EEPROM saves.
// Everything here runs outside interrupts; the control loop itself runs in the tick ISR.
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <math.h>
#include <stddef.h>
#include <string.h>
#include <util/atomic.h>

#include "config.h"
#include "control.h"
#include "encoder.h"
#include "models.h"
#include "motor.h"
#include "sensors.h"
#include "storage.h"
#include "sysdiag.h"
#include "uart.h"
#include "wake.h"

extern "C" {
#include "tsa/frame.h"
#include "tsa/messages.h"
#include "tsa/params.h"
#include "tsa/status.h"
#include "tsa/tsa_kin.h"
}

#ifndef TSA_FW_BUILD_ID
#define TSA_FW_BUILD_ID 0x00010000UL  // firmware version 1.0.0
#endif

extern "C" {
volatile uint8_t fw_wake_flag;
}

namespace {

// A cached reply holds an ACK or NAK frame (every command with an effect answers with one).
// Longer replies answer queries (STATUS, PARAMS, DIAG, MODELS): their slot keeps len 0 and a
// re-send runs the query again, so 7 slots cost less RAM than 4 full frames did.
const uint8_t REPLY_CACHE_BYTES = sizeof(tsa_msg_ack_t) + TSA_FRAME_OVERHEAD;
static_assert(sizeof(tsa_msg_nak_t) <= sizeof(tsa_msg_ack_t), "a NAK frame fits a reply slot");

struct ReplySlot {  // last replies, re-sent verbatim for a repeated sequence number
    uint8_t used;
    uint8_t seq;
    uint8_t cmd_type;
    uint8_t len;       // 0: a query's reply, not kept (answered afresh)
    uint16_t cmd_crc;  // low half of the command frame's CRC-32: a retransmission is byte-identical
    uint8_t bytes[REPLY_CACHE_BYTES];
};

// The last commands run, by (SEQ, frame CRC; the CRC covers SEQ, TYPE and payload): a copy that
// arrives after its reply left the cache (a copy delayed past 6 newer commands by a transport that
// reorders) is recognised and dropped, not run again. 3 bytes a command instead of a reply slot's 25.
struct ExecutedLog {
    uint8_t used;  // entries filled since boot or the last PING
    uint8_t next;
    uint8_t seq[TSA_LINK_EXECUTED_LOG];
    uint16_t crc[TSA_LINK_EXECUTED_LOG];
};

tsa_frame_decoder_t decoder;
// The decoded frame and the command its payload holds, in one place: handlers read the payload
// in place through `cmd` (union type punning, which GCC defines) instead of a copy of up to 96
// bytes per frame (~500 cycles; at 1 kHz streaming ~100 a tick) into a second buffer.
union Received {
    tsa_frame_t frame;
    struct {
        uint8_t header[offsetof(tsa_frame_t, payload)];
        union {
            tsa_msg_set_params_t set_params;
            tsa_msg_get_params_t get_params;
            tsa_msg_save_params_t save_params;
            tsa_msg_set_setpoint_t set_setpoint;
            tsa_msg_stream_setpoints_t stream;
            tsa_msg_stream_counts_t stream_counts;
            tsa_msg_clear_faults_t clear_faults;
            tsa_msg_set_telemetry_t set_telemetry;
            tsa_msg_zero_encoders_t zero_encoders;
            tsa_msg_model_chunk_t model_chunk;
            tsa_msg_model_commit_t model_commit;
        } cmd;
    } view;
};
static_assert(sizeof(((Received *)0)->view.cmd) <= sizeof(((tsa_frame_t *)0)->payload), "commands fit a payload");
Received received;
tsa_frame_t &frame = received.frame;
auto &cmd = received.view.cmd;
ReplySlot replies[TSA_LINK_REPLY_CACHE];  // 2 W - 1: a re-send is recognised whatever ran since
ExecutedLog executed_log;
uint32_t commands_executed;  // commands run (each once): the host's count of commands sent checks it
uint32_t stale_frames;       // copies of commands run before whose reply was gone: dropped
uint8_t reply_buf[TSA_FRAME_MAX_BYTES];
bool frame_is_resend;  // a query sent again: answer, but do not take another cache slot
uint16_t stream_next_row;  // running index of the next row STREAM_SETPOINTS appends (mod 65536)
uint8_t reply_next;
uint32_t duplicates;
uint32_t last_rx_tick;
uint16_t rx_timeout_ticks = 3;  // FW_RX_IDLE_TIMEOUT_US in ticks (at least 2)
bool starve_watchdog;

tsa_params_global_t params_global;
uint8_t line_baud_code;  // the rate UART0 runs at (params_global.baud_code as booted)
uint16_t line_counts_per_byte = 20;  // timer 1 counts (0.5 us) per byte on the line: 20 at 1 Mbaud, 8N1
tsa_params_channel_t params_channel[TSA_NUM_CHANNELS];
uint16_t boot_counter;
uint8_t param_source;
uint32_t loop_count;
// Low half of the CRC-32 of the command frame being handled: with SEQ (and TYPE) it tells a copy
// from a new command. The full CRC is the decoder's check; 16 bits are kept to save RAM (the SEQ of
// the last 16 commands already differ, the CRC only guards against a host that restarted without PING).
uint16_t frame_crc;

union {
    tsa_msg_ack_t ack;
    tsa_msg_nak_t nak;
    tsa_msg_hello_t hello;
    tsa_msg_status_t status;
    tsa_msg_params_t params;
    tsa_msg_diag_t diag;
    tsa_msg_models_t models;
} out;

// Encode a reply into the reply cache and queue it. PING replies are not cached.
void reply(uint8_t type, const void *payload, uint8_t len, bool cache = true)
{
    size_t n = 0;
    if (tsa_frame_encode(frame.seq, type, (const uint8_t *)payload, len, reply_buf, sizeof(reply_buf), &n) !=
        TSA_OK) {
        return;
    }
    uart::write(reply_buf, (uint8_t)n);  // space was checked before the frame was taken
    if (cache && !frame_is_resend) {
        ReplySlot &slot = replies[reply_next];
        slot.used = 1;
        slot.seq = frame.seq;
        slot.cmd_type = frame.type;
        slot.cmd_crc = frame_crc;
        slot.len = n <= REPLY_CACHE_BYTES ? (uint8_t)n : 0;
        if (slot.len != 0) {
            memcpy(slot.bytes, reply_buf, n);
        }
        reply_next = (uint8_t)((reply_next + 1u) % TSA_LINK_REPLY_CACHE);
    }
}

void nak(uint8_t error, uint8_t field = TSA_NO_FIELD, uint8_t block = TSA_NO_FIELD)
{
    out.nak.cmd_type = frame.type;
    out.nak.error = error;
    out.nak.field = field;
    out.nak.block = block;
    out.nak.next_row = stream_next_row;
    uint32_t tick;
    control::take_effect(&tick, &out.nak.free_slots);
    reply(TSA_MSG_ID_NAK, &out.nak, sizeof(out.nak));
}

void ack()
{
    out.ack.cmd_type = frame.type;
    out.ack.reserved = 0;
    control::take_effect(&out.ack.tick, &out.ack.free_slots);  // when the command took effect
    out.ack.next_row = stream_next_row;
    out.ack.reserved2 = 0;
    reply(TSA_MSG_ID_ACK, &out.ack, sizeof(out.ack));
}

void fill_hello(tsa_msg_hello_t *h)
{
    memset(h, 0, sizeof(*h));
    h->build_id = TSA_FW_BUILD_ID;
    h->protocol_version = TSA_PROTOCOL_VERSION;
    h->boot_counter = boot_counter;
    h->reset_cause = sysdiag::reset_cause();
    h->param_source = param_source;
    h->num_channels = TSA_NUM_CHANNELS;
    h->max_payload = TSA_FRAME_MAX_PAYLOAD;
    h->stream_capacity = FW_STREAM_SLOTS - 1u;
    h->link_window = TSA_LINK_WINDOW;
    h->reply_cache = TSA_LINK_REPLY_CACHE;
}

// Setpoint of channel c in its configured space -> motor turns (TSA inverse for contraction/length).
tsa_status_t to_turns(uint8_t c, float value, float *turns)
{
    const tsa_params_channel_t &p = params_channel[c];
    if (!isfinite(value)) {
        return TSA_ERR_NAN;
    }
    if (p.setpoint_space == TSA_SPACE_TURNS) {
        *turns = value;
        return TSA_OK;
    }
    if (p.setpoint_space == TSA_SPACE_HYSTERETIC || p.setpoint_space == TSA_SPACE_TCS_CONTRACTION) {
        return TSA_ERR_STATE;  // model spaces: converted by the model in the tick, not here
    }
    tsa_kin_params_t kin;
    kin.L0_m = p.tsa_L0_m;
    kin.r0_m = p.tsa_r0_m;
    kin.variable_radius = p.tsa_variable_radius;
    float contraction = p.setpoint_space == TSA_SPACE_LENGTH ? p.tsa_L0_m - value : value;
    return tsa_kin_turns_from_contraction(&kin, contraction, p.tsa_direction, turns);
}

void apply_rx_timeout();

void apply_all_params()
{
    apply_rx_timeout();
    control::apply_global(params_global);
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        control::apply_channel(c, params_channel[c], params_global);
        models::set_space(c, params_channel[c].setpoint_space);
    }
}

void load_defaults()
{
    tsa_params_global_default(&params_global);
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        tsa_params_channel_default(&params_channel[c]);
    }
}

// Telemetry this often fits the line UART0 runs at now (tsa_params_validate checks the block's
// own baud_code, which applies only after a reset; tick period and decimation apply at once).
bool telemetry_fits_line(uint16_t tick_period_us, uint16_t decimation)
{
    return tsa_params_telemetry_fits(tick_period_us, decimation, line_baud_code) == TSA_OK;
}

void cmd_set_params()
{
    const tsa_msg_set_params_t &m = cmd.set_params;
    size_t size = 0;
    if (tsa_params_block_size(m.block, &size) != TSA_OK) {
        nak(TSA_ERR_RANGE, TSA_NO_FIELD, m.block);
        return;
    }
    if (m.block == TSA_PARAM_BLOCK_CHANNEL ? m.channel >= TSA_NUM_CHANNELS : m.channel != 0) {
        nak(TSA_ERR_RANGE, TSA_NO_FIELD, m.block);
        return;
    }
    uint8_t bad = TSA_NO_FIELD;
    tsa_status_t st = tsa_params_validate(m.block, m.data, m.len, &bad);
    if (st != TSA_OK) {
        nak((uint8_t)st, bad, m.block);
        return;
    }
    if (m.block == TSA_PARAM_BLOCK_GLOBAL) {
        tsa_params_global_t g;
        memcpy(&g, m.data, sizeof(g));
        if (!telemetry_fits_line(g.tick_period_us, g.telemetry_decimation)) {
            nak(TSA_ERR_PARAM, TSA_PARAM_GLOBAL_TELEMETRY_DECIMATION, TSA_PARAM_BLOCK_GLOBAL);
            return;
        }
        params_global = g;
        apply_all_params();
    } else {
        memcpy(&params_channel[m.channel], m.data, sizeof(tsa_params_channel_t));
        control::apply_channel(m.channel, params_channel[m.channel], params_global);
        models::set_space(m.channel, params_channel[m.channel].setpoint_space);
    }
    ack();
}

void cmd_get_params()
{
    const tsa_msg_get_params_t &m = cmd.get_params;
    memset(&out.params, 0, sizeof(out.params));
    out.params.block = m.block;
    out.params.channel = m.channel;
    if (m.block == TSA_PARAM_BLOCK_GLOBAL && m.channel == 0) {
        out.params.len = sizeof(params_global);
        memcpy(out.params.data, &params_global, sizeof(params_global));
    } else if (m.block == TSA_PARAM_BLOCK_CHANNEL && m.channel < TSA_NUM_CHANNELS) {
        out.params.len = sizeof(tsa_params_channel_t);
        memcpy(out.params.data, &params_channel[m.channel], sizeof(tsa_params_channel_t));
    } else {
        nak(TSA_ERR_RANGE, TSA_NO_FIELD, m.block);
        return;
    }
    reply(TSA_MSG_ID_PARAMS, &out.params, sizeof(out.params));
}

void cmd_set_setpoint()
{
    const tsa_msg_set_setpoint_t &m = cmd.set_setpoint;
    float turns[TSA_NUM_CHANNELS] = {0.0f, 0.0f, 0.0f, 0.0f};
    uint8_t model_mask = 0;
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        if (m.mask & (1u << c)) {
            uint8_t space = params_channel[c].setpoint_space;
            tsa_status_t st;
            if (space == TSA_SPACE_HYSTERETIC || space == TSA_SPACE_TCS_CONTRACTION) {
                // Converted by the model in the tick; needs a model bound to this channel.
                st = !isfinite(m.value[c]) ? TSA_ERR_NAN : (models::accepts(c, space) ? TSA_OK : TSA_ERR_STATE);
                model_mask |= (uint8_t)(1u << c);
            } else {
                st = to_turns(c, m.value[c], &turns[c]);
            }
            if (st != TSA_OK) {
                nak((uint8_t)st, c);
                return;
            }
        }
    }
    control::set_hold((uint8_t)(m.mask & ~model_mask), turns);
    control::set_model_desired(model_mask, m.value);
    ack();
}

// stream_push's check of a column not in the turns space (control::StreamValueFn).
tsa_status_t stream_value(uint8_t c, float value, float *out)
{
    uint8_t space = params_channel[c].setpoint_space;
    if (space == TSA_SPACE_HYSTERETIC || space == TSA_SPACE_TCS_CONTRACTION) {
        return models::stream_check(c, space, value);  // *out keeps the value
    }
    return to_turns(c, value, out);
}

// Exactly-once, in order, whatever the link reorders: append only at the next row; a frame
// whose rows were all appended already (its reply lost, then re-sent as a new command) is
// acknowledged again; anything else (a gap, a partial overlap) names the row expected. true:
// append these rows (no reply sent yet).
bool stream_rows_are_next(uint16_t first_row, uint8_t rows, uint8_t max_rows)
{
    if (rows == 0 || rows > max_rows) {
        nak(TSA_ERR_SIZE);
        return false;
    }
    uint16_t behind = (uint16_t)(stream_next_row - first_row);
    if (behind != 0) {
        if (behind >= rows && behind <= 0x8000u) {
            ack();
        } else {
            nak(TSA_ERR_SEQUENCE);
        }
        return false;
    }
    return true;
}

void cmd_stream_counts()
{
    const tsa_msg_stream_counts_t &m = cmd.stream_counts;
    if (!stream_rows_are_next(m.first_row, m.rows, TSA_STREAM_COUNTS_MAX_ROWS)) {
        return;
    }
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        if ((m.mask & (1u << c)) && params_channel[c].setpoint_space != TSA_SPACE_TURNS) {
            nak(TSA_ERR_STATE, c);  // counts are turns-space setpoints: STREAM_SETPOINTS for the others
            return;
        }
    }
    tsa_status_t st = control::stream_push_counts(m.mask, m.rows, m.first, m.change);
    if (st != TSA_OK) {
        nak((uint8_t)st, st == TSA_ERR_STATE ? TSA_FIELD_MODEL_STAGED : TSA_NO_FIELD);
        return;
    }
    stream_next_row = (uint16_t)(stream_next_row + m.rows);
    ack();
}

void cmd_stream()
{
    const tsa_msg_stream_setpoints_t &m = cmd.stream;
    if (!stream_rows_are_next(m.first_row, m.rows, TSA_STREAM_MAX_TICKS)) {
        return;
    }
    // Model-space columns keep the desired value (checked against the model now, converted by it
    // in the tick); TSA-space columns are turned into turns by to_turns; turns columns are
    // checked and converted by stream_push itself. Any bad value: NAK naming the channel,
    // nothing appended.
    uint8_t kinds = 0;
    uint8_t slow_mask = 0;
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        uint8_t space = params_channel[c].setpoint_space;
        if (m.mask & (1u << c)) {
            if (space == TSA_SPACE_HYSTERETIC) {
                kinds |= (uint8_t)(control::STREAM_COLUMN_HYSTERETIC << (2u * c));
            } else if (space == TSA_SPACE_TCS_CONTRACTION) {
                kinds |= (uint8_t)(control::STREAM_COLUMN_TCS << (2u * c));
            }
            if (space != TSA_SPACE_TURNS) {
                slow_mask |= (uint8_t)(1u << c);
            }
        }
    }
    uint8_t bad_channel = TSA_NO_FIELD;
    tsa_status_t st = control::stream_push(m.mask, m.rows, m.value, kinds, slow_mask, stream_value, &bad_channel);
    if (st != TSA_OK) {
        nak((uint8_t)st, bad_channel);  // TSA_ERR_SIZE (more rows than free slots): no channel named
        return;
    }
    stream_next_row = (uint16_t)(stream_next_row + m.rows);
    ack();
}

void cmd_status()
{
    tsa_msg_status_t &s = out.status;
    control::Snapshot snap;
    control::snapshot(&snap);
    memset(&s, 0, sizeof(s));
    s.tick = snap.tick;
    s.frames_ok = decoder.stats.frames_ok;
    s.crc_errors = decoder.stats.crc_errors;
    s.length_errors = decoder.stats.length_errors;
    s.truncated = decoder.stats.truncated;
    s.rx_overruns = uart::overruns();
    s.duplicates = duplicates;
    s.underruns = snap.underruns;
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        s.measured_turns[c] = snap.measured[c];
        s.setpoint_turns[c] = snap.setpoint[c];
        s.faults[c] = snap.faults[c];
        s.mode[c] = snap.mode[c];
    }
    s.boot_counter = boot_counter;
    control::stream_state(&s.stream_free, &s.stream_rows);  // one snapshot: no tick between them
    s.reset_cause = sysdiag::reset_cause();
    s.param_source = param_source;
    s.eeprom_busy = storage::busy() ? 1 : 0;
    s.lease_ok = snap.lease_ok;
    s.stream_next_row = stream_next_row;
    s.commands_executed = commands_executed;
    s.stale_frames = stale_frames;
    reply(TSA_MSG_ID_STATUS, &s, sizeof(s));
}

void cmd_diag()
{
    tsa_msg_diag_t &d = out.diag;
    control::Timing t;
    control::take_timing(&t, true);
    memset(&d, 0, sizeof(d));
    d.tick = control::tick_count();
    d.tick_cycles_sum = t.cycles_sum;
    d.tick_count = t.count;
    d.loop_count = loop_count;
    d.tick_cycles_max = t.cycles_max;
    d.stack_free_min = sysdiag::stack_free_min();
    d.tick_period_cycles = t.period_cycles;
    d.tick_overruns = (uint16_t)t.overruns;
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        d.encoder_errors[c] = encoder::errors(c);
    }
    d.ram_static = sysdiag::static_ram();
    d.rx_ring_max = uart::rx_high_water();
    d.sleep_cycles = t.sleep_cycles;
    d.telemetry_dropped = t.telemetry_dropped;
    reply(TSA_MSG_ID_DIAG, &d, sizeof(d));
}

void cmd_models()
{
    tsa_msg_models_t &m = out.models;
    memset(&m, 0, sizeof(m));
    models::report(&m);
    sensors::Raw r;
    sensors::sample(&r);
    m.sensor_adc0 = sensors::adc0_value(r, params_global);
    m.length_mm = sensors::length_mm(r, params_global);
    m.adc0_code = r.adc0_code;
    m.ads_code = r.ads_code;
    m.ads_samples = r.ads_samples;
    m.ads_errors = r.ads_errors;
    reply(TSA_MSG_ID_MODELS, &m, sizeof(m));
}

// Expected payload size of a command, or -1 for an unknown (or device->host) type.
int16_t command_size(uint8_t type)
{
    switch (type) {
    case TSA_MSG_ID_PING:
    case TSA_MSG_ID_GET_STATUS:
    case TSA_MSG_ID_LOAD_DEFAULTS:
    case TSA_MSG_ID_ESTOP:
    case TSA_MSG_ID_GET_DIAG:
    case TSA_MSG_ID_GET_MODELS:
    case TSA_MSG_ID_WATCHDOG_TEST: return 0;
    case TSA_MSG_ID_SET_PARAMS: return sizeof(tsa_msg_set_params_t);
    case TSA_MSG_ID_GET_PARAMS: return sizeof(tsa_msg_get_params_t);
    case TSA_MSG_ID_SAVE_PARAMS: return sizeof(tsa_msg_save_params_t);
    case TSA_MSG_ID_SET_SETPOINT: return sizeof(tsa_msg_set_setpoint_t);
    case TSA_MSG_ID_STREAM_SETPOINTS: return sizeof(tsa_msg_stream_setpoints_t);
    case TSA_MSG_ID_STREAM_COUNTS: return sizeof(tsa_msg_stream_counts_t);
    case TSA_MSG_ID_CLEAR_FAULTS: return sizeof(tsa_msg_clear_faults_t);
    case TSA_MSG_ID_SET_TELEMETRY: return sizeof(tsa_msg_set_telemetry_t);
    case TSA_MSG_ID_ZERO_ENCODERS: return sizeof(tsa_msg_zero_encoders_t);
    case TSA_MSG_ID_MODEL_CHUNK: return sizeof(tsa_msg_model_chunk_t);
    case TSA_MSG_ID_MODEL_COMMIT: return sizeof(tsa_msg_model_commit_t);
    default: return -1;
    }
}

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

// Queries only read: a copy of one is answered afresh whenever it comes.
bool is_query(uint8_t type)
{
    return type == TSA_MSG_ID_GET_STATUS || type == TSA_MSG_ID_GET_PARAMS || type == TSA_MSG_ID_GET_DIAG ||
           type == TSA_MSG_ID_GET_MODELS;
}

void handle_frame()
{
    control::lease_renew();  // any valid frame keeps the lease
    frame_crc = (uint16_t)frame.crc;
    frame_is_resend = false;
    int16_t size = command_size(frame.type);
    if (size < 0) {
        nak(TSA_ERR_RANGE);  // unknown message type
        return;
    }
    if (frame.len != (uint8_t)size) {
        nak(TSA_ERR_SIZE);
        return;
    }
    if (frame.type == TSA_MSG_ID_PING) {
        // A (re)connecting host: forget the reply cache and the commands run (its sequence
        // numbers start again), always answer afresh.
        for (uint8_t i = 0; i < TSA_LINK_REPLY_CACHE; ++i) {
            replies[i].used = 0;
        }
        executed_log.used = 0;
        executed_log.next = 0;
        models::discard_staging();  // an upload the last session left uncommitted
        fill_hello(&out.hello);
        reply(TSA_MSG_ID_HELLO, &out.hello, sizeof(out.hello), false);
        return;
    }
    for (uint8_t i = 0; i < TSA_LINK_REPLY_CACHE; ++i) {
        const ReplySlot &slot = replies[i];
        if (slot.used && slot.seq == frame.seq && slot.cmd_type == frame.type && slot.cmd_crc == frame_crc) {
            duplicates++;
            if (slot.len == 0) {
                frame_is_resend = true;  // a query: run it again below
                break;
            }
            uart::write(slot.bytes, slot.len);  // the same reply again; not executed twice
            return;
        }
    }
    if (!frame_is_resend) {
        if (ran_before(frame.seq, frame_crc)) {
            if (!is_query(frame.type)) {
                stale_frames++;  // run already, its reply is gone: no reply (the host has moved on)
                return;
            }
            duplicates++;
            frame_is_resend = true;
        } else {
            note_run(frame.seq, frame_crc);
        }
    }
    switch (frame.type) {
    case TSA_MSG_ID_STREAM_SETPOINTS: cmd_stream(); break;
    case TSA_MSG_ID_STREAM_COUNTS: cmd_stream_counts(); break;
    case TSA_MSG_ID_GET_STATUS: cmd_status(); break;
    case TSA_MSG_ID_SET_PARAMS: cmd_set_params(); break;
    case TSA_MSG_ID_GET_PARAMS: cmd_get_params(); break;
    case TSA_MSG_ID_SAVE_PARAMS:
        if (!storage::save_start(params_global, params_channel, cmd.save_params.abort_after_bytes)) {
            nak(TSA_ERR_STATE);
        } else {
            ack();
        }
        break;
    case TSA_MSG_ID_LOAD_DEFAULTS:
        load_defaults();
        apply_all_params();
        ack();
        break;
    case TSA_MSG_ID_SET_SETPOINT: cmd_set_setpoint(); break;
    case TSA_MSG_ID_CLEAR_FAULTS:
        control::clear_faults(cmd.clear_faults.mask);
        ack();
        break;
    case TSA_MSG_ID_ESTOP:
        control::estop();
        ack();
        break;
    case TSA_MSG_ID_SET_TELEMETRY:
        if (cmd.set_telemetry.decimation > 10000u) {
            nak(TSA_ERR_RANGE);
        } else if (!telemetry_fits_line(params_global.tick_period_us, cmd.set_telemetry.decimation)) {
            nak(TSA_ERR_PARAM, TSA_PARAM_GLOBAL_TELEMETRY_DECIMATION, TSA_PARAM_BLOCK_GLOBAL);
        } else {
            control::set_telemetry_decimation(cmd.set_telemetry.decimation);
            ack();
        }
        break;
    case TSA_MSG_ID_GET_DIAG: cmd_diag(); break;
    case TSA_MSG_ID_GET_MODELS: cmd_models(); break;
    case TSA_MSG_ID_ZERO_ENCODERS:
        control::zero_encoders(cmd.zero_encoders.mask);
        ack();
        break;
    case TSA_MSG_ID_WATCHDOG_TEST:
        ack();
        starve_watchdog = true;
        break;
    case TSA_MSG_ID_MODEL_CHUNK: {
        uint8_t check = TSA_NO_FIELD;
        tsa_status_t st = models::chunk(cmd.model_chunk.offset, cmd.model_chunk.len, cmd.model_chunk.data, &check);
        if (st != TSA_OK) {
            nak((uint8_t)st, check);
        } else {
            ack();
        }
        break;
    }
    case TSA_MSG_ID_MODEL_COMMIT: {
        uint8_t check = TSA_NO_FIELD;
        wdt_reset();  // a Preisach table build takes ~6 ms at L = 15
        tsa_status_t st =
            models::commit(cmd.model_commit.kind, cmd.model_commit.channel, cmd.model_commit.size, &check);
        if (st != TSA_OK) {
            nak((uint8_t)st, check, cmd.model_commit.kind);
        } else {
            ack();
        }
        break;
    }
    default: nak(TSA_ERR_RANGE); break;
    }
}

// One step of service_link: decode what has arrived, handle a complete frame. false: wait for bytes.
bool service_one()
{
    int ready = 0;
    if (decoder.scan < decoder.n) {
        tsa_frame_decoder_poll(&decoder, &frame, &ready);  // bytes left over after a resync first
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
        if (available == 0) {
            return false;
        }
        size_t used = 0;
        tsa_frame_decoder_feed(&decoder, bytes, available, &used, &frame, &ready);
        uart::rx_consume((uint16_t)used);
        last_rx_tick = control::tick_count();
    }
    if (ready) {
        handle_frame();
    }
    return true;
}

// TX room a command must leave, besides its reply, for the telemetry frame due next: the frame's
// bytes less those the line sends until then (a reply sits in the ring until the line has sent it,
// and at 250 kbaud that takes 4 ms). Without it, a command started on a ring still busy with the
// last reply left the next frame no room, and the frame was dropped: STATUS polled back to back at
// a 1 ms tick and 1 Mbaud lost one frame in about four runs, eight in flight lost 10 to 16 in 1,200.
uint8_t telemetry_room_wanted()
{
    const uint8_t frame_bytes = sizeof(tsa_msg_telemetry_t) + TSA_FRAME_OVERHEAD;
    uint32_t counts = control::counts_to_next_telemetry();
    if (counts >= (uint32_t)frame_bytes * line_counts_per_byte) {
        return 0;  // the usual case, without a division (each main-loop pass asks)
    }
    return (uint8_t)(frame_bytes - (uint16_t)counts / line_counts_per_byte);
}

uint16_t reply_room_wanted() { return TSA_FRAME_MAX_BYTES + telemetry_room_wanted(); }

// Parse received bytes while the TX ring can take a full reply and that telemetry room (flow
// control without blocking: the command waits in the RX ring until the line has sent enough).
void service_link()
{
    for (uint8_t budget = 0; budget < 16; ++budget) {  // bounded: at most 16 frames or chunks per pass
        if (!uart::claim_reply_room(TSA_FRAME_MAX_BYTES, telemetry_room_wanted())) {
            return;
        }
        bool more = service_one();
        uart::release_reply_room();
        if (!more) {
            break;
        }
    }
    if (tsa_frame_decoder_pending(&decoder) != 0 &&
        (uint32_t)(control::tick_count() - last_rx_tick) > rx_timeout_ticks) {
        tsa_frame_decoder_timeout(&decoder);
    }
}

// Sleep until there is work: a tick (periodic work: watchdog, receive timeout, telemetry),
// enough received bytes to complete the frame being decoded, or the TX ring running empty.
// Interrupts set fw_wake_flag for those only, so the main loop does not run once per byte or
// per encoder edge.
void idle()
{
    if (storage::busy()) {
        return;
    }
    fw_wake_flag = 0;
    uint8_t need = tsa_frame_decoder_needed(&decoder);
    uart::set_rx_wake_threshold(need);
    uint16_t tx_free = uart::tx_free();
    bool rx_work = need == 0 || uart::rx_count() >= need;
    if (rx_work && tx_free >= reply_room_wanted()) {
        return;  // work is possible right now (service_link's test; a draining ring wakes us when empty, or the tick does)
    }
    uint32_t t0 = control::now_cycles();
    control::set_sleeping(true);
    for (;;) {
        cli();
        if (fw_wake_flag) {
            sei();
            break;
        }
        sleep_enable();
        sei();
        sleep_cpu();  // the instruction after sei always runs: no wake-up is lost
        sleep_disable();
    }
    control::set_sleeping(false);
    uint32_t t1 = control::now_cycles();
    uint16_t tick_cycles = 0;
    control::tick_ran_while_sleeping(&tick_cycles);
    control::note_sleep((uint32_t)(t1 - t0) - tick_cycles);
}

void apply_rx_timeout()
{
    uint32_t ticks = FW_RX_IDLE_TIMEOUT_US / params_global.tick_period_us;
    rx_timeout_ticks = (uint16_t)(ticks < 2 ? 2 : ticks);
}

}  // namespace

int main()
{
    motor::init();
    encoder::init();
    load_defaults();
    boot_counter = storage::boot_count_increment();
    param_source = storage::load(&params_global, params_channel);
    line_baud_code = params_global.baud_code;
    uart::init(tsa_params_baud(line_baud_code));
    line_counts_per_byte = (uint16_t)(10UL * (F_CPU / FW_TIMER1_CYCLES_PER_COUNT) / tsa_params_baud(line_baud_code));
    tsa_frame_decoder_init(&decoder);
    models::init();
    control::init(params_global, params_channel);
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        models::set_space(c, params_channel[c].setpoint_space);
    }
    apply_rx_timeout();
    set_sleep_mode(SLEEP_MODE_IDLE);
    wdt_enable(FW_WDT_TIMEOUT);
    sei();
    control::start();
    fill_hello(&out.hello);
    uart::write_unsolicited(TSA_MSG_ID_BOOT, (const uint8_t *)&out.hello, sizeof(out.hello), 0);
    for (;;) {
        if (!starve_watchdog) {
            wdt_reset();
        }
        loop_count++;
        service_link();
        storage::save_step();
        idle();
    }
}
