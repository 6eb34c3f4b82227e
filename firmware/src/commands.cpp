// The command handlers (one cmd_<name> per command of TSA_MESSAGES) and the active parameter
// blocks. Each runs in the main loop when the link layer (hostlink.cpp) hands it a new command,
// or a query sent again, and answers with exactly one reply.
#include "commands.h"

#include <avr/wdt.h>
#include <math.h>
#include <string.h>
#include <util/atomic.h>

#include "adaptive.h"
#include "bend_loop.h"
#include "config.h"
#include "control.h"
#include "current.h"
#include "encoder.h"
#include "bend_space.h"
#include "hostlink.h"
#include "imu.h"
#include "models.h"
#include "sensors.h"
#include "storage.h"
#include "sysdiag.h"
#include "uart.h"

extern "C" {
#include "tsa/frame.h"
#include "tsa/status.h"
#include "tsa/tsa_kin.h"
}

#ifndef TSA_FW_BUILD_ID
#define TSA_FW_BUILD_ID 0x00010000UL  // firmware version 1.0.0
#endif

namespace commands {

tsa_params_global_t params_global;
tsa_params_channel_t params_channel[TSA_NUM_CHANNELS];
uint8_t line_baud_code;
uint16_t stream_next_row;
bool starve_watchdog;

namespace {

using hostlink::ack;
using hostlink::nak;
using hostlink::out;
using hostlink::reply;

uint16_t boot_counter;
uint8_t param_source;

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
    if (p.setpoint_space == TSA_SPACE_HYSTERETIC || p.setpoint_space == TSA_SPACE_TCS_CONTRACTION ||
        p.setpoint_space == TSA_SPACE_BEND || p.setpoint_space == TSA_SPACE_VOLTAGE ||
        p.setpoint_space == TSA_SPACE_ADAPTIVE) {
        // model and adaptive spaces: served in the tick; bend: by bend::to_turns; volts: open loop
        return TSA_ERR_STATE;
    }
    tsa_kin_params_t kin;
    kin.L0_m = p.tsa_L0_m;
    kin.r0_m = p.tsa_r0_m;
    kin.variable_radius = p.tsa_variable_radius;
    float contraction = p.setpoint_space == TSA_SPACE_LENGTH ? p.tsa_L0_m - value : value;
    return tsa_kin_turns_from_contraction(&kin, contraction, p.tsa_direction, turns);
}

void apply_all_params()
{
    hostlink::set_tick_period(params_global.tick_period_us);
    control::apply_global(params_global);
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        control::apply_channel(c, params_channel[c], params_global);
        models::set_space(c, params_channel[c].setpoint_space);
        adaptive::set_channel(c, params_channel[c], params_global);
    }
}

void load_defaults()
{
    tsa_params_global_default(&params_global);
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        tsa_params_channel_default(&params_channel[c]);
    }
#if TSA_FW_ADAPTIVE
    tsa_params_adaptive_t a;
    tsa_params_adaptive_default(&a);
    adaptive::apply(a);
#endif
    tsa_params_bend_t b;
    tsa_params_bend_default(&b);
    bend_loop::apply(b);
}

// Telemetry this often fits the line UART0 runs at now (tsa_params_validate checks the block's
// own baud_code, which applies only after a reset; tick period and decimation apply at once).
bool telemetry_fits_line(uint16_t tick_period_us, uint16_t decimation, uint8_t telemetry_current)
{
    return tsa_params_telemetry_fits(tick_period_us, decimation, line_baud_code, telemetry_current) == TSA_OK;
}

// stream_push's check of a column not in the turns space (control::StreamValueFn).
tsa_status_t stream_value(uint8_t c, float value, float *out)
{
    uint8_t space = params_channel[c].setpoint_space;
    if (space == TSA_SPACE_HYSTERETIC || space == TSA_SPACE_TCS_CONTRACTION) {
        return models::stream_check(c, space, value);  // *out keeps the value
    }
    if (space == TSA_SPACE_VOLTAGE) {
        return isfinite(value) ? TSA_OK : TSA_ERR_NAN;  // stream_push converts it to effort
    }
    if (space == TSA_SPACE_ADAPTIVE) {
        return adaptive::start_check(c, value) == TSA_ADAPTIVE_CHECK_OK ? TSA_OK : TSA_ERR_STATE;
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

// A frame's bending rows: row r's beta_d at beta[r * stride], its alpha_d right after it
// (STREAM_SETPOINTS: channel 0's and 1's columns, stride TSA_NUM_CHANNELS; STREAM_BEND: stride 2).
struct BendRows {
    const float *beta;
    uint8_t stride;
};

// The lowest channel whose bit is set in bits (not 0).
uint8_t lowest_channel(uint8_t bits)
{
    uint8_t c = 0;
    while (!(bits & (1u << c))) {
        ++c;
    }
    return c;
}

// The checks of a stream frame's mask before any row is read: the arm's channels in the bending
// space together (*bend_mask: FW_BEND_MASK, or 0), bend_only (STREAM_BEND) nothing but them, and
// the IMU loop without a latched fault when they stream. false: refused, the NAK sent.
bool stream_mask_accepted(uint8_t mask, bool bend_only, uint8_t *bend_mask)
{
    uint8_t bad = TSA_NO_FIELD;
    tsa_status_t st = bend::mask_of(mask, params_channel, bend_mask, &bad);
    if (st == TSA_OK && bend_only && (*bend_mask == 0 || mask != *bend_mask)) {
        st = TSA_ERR_STATE;  // the first channel outside the arm, or the arm's first (none in the space)
        bad = *bend_mask == 0 ? 0u : lowest_channel((uint8_t)(mask & ~*bend_mask));
    }
    if (st != TSA_OK) {
        nak((uint8_t)st, bad);
        return false;
    }
    if (*bend_mask && bend_loop::latched()) {
        nak(TSA_ERR_STATE, bend_loop::latched(), TSA_NAK_BLOCK_BEND_LOOP);  // the IMU loop lost its IMU
        return false;
    }
    return true;
}

// Appends the rows of a stream frame whose first_row is the device's next row and whose mask
// passed stream_mask_accepted, or refuses them all, and replies. values: the rows, the arm's
// columns in turns when bend_mask is set (bend_clamped: a beta_d was clamped), the other columns
// in each channel's setpoint space: model-space columns keep the desired value (checked against
// the model now, converted by it in the tick); TSA-space columns are turned into turns by
// to_turns; turns columns are checked and converted by stream_push itself. Any bad value: NAK
// naming the channel, nothing appended.
void push_frame(uint8_t mask, uint8_t rows, const float (*values)[TSA_NUM_CHANNELS], uint8_t bend_mask,
                bool bend_clamped)
{
    uint8_t kinds = 0;
    uint8_t slow_mask = 0;
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        uint8_t space = params_channel[c].setpoint_space;
        if ((mask & (1u << c)) && !(bend_mask & (1u << c))) {
            if (space == TSA_SPACE_HYSTERETIC || space == TSA_SPACE_TCS_CONTRACTION) {
                kinds |= (uint8_t)(control::STREAM_COLUMN_MODEL << (2u * c));
            } else if (space == TSA_SPACE_ADAPTIVE) {
                kinds |= (uint8_t)(control::STREAM_COLUMN_MODEL << (2u * c));
                uint8_t check = adaptive::start_check(c, values[0][c]);
                if (check != TSA_ADAPTIVE_CHECK_OK) {
                    nak(TSA_ERR_STATE, check, TSA_NAK_BLOCK_ADAPTIVE);  // why it cannot start
                    return;
                }
            } else if (space == TSA_SPACE_VOLTAGE) {
                kinds |= (uint8_t)(control::STREAM_COLUMN_VOLTS << (2u * c));
            }
            if (space != TSA_SPACE_TURNS) {
                slow_mask |= (uint8_t)(1u << c);
            }
        }
    }
    if (bend_mask) {
        bend_loop::on_bend_command(true);
    }
    uint8_t bad_channel = TSA_NO_FIELD;
    tsa_status_t st = control::stream_push(mask, rows, values, kinds, slow_mask, stream_value, &bad_channel);
    if (st == TSA_ERR_STATE && bad_channel < TSA_NUM_CHANNELS &&
        params_channel[bad_channel].setpoint_space == TSA_SPACE_ADAPTIVE) {
        nak(TSA_ERR_STATE, adaptive::last_check(), TSA_NAK_BLOCK_ADAPTIVE);  // why a row was refused
        return;
    }
    if (st != TSA_OK) {
        nak((uint8_t)st, bad_channel);  // TSA_ERR_SIZE (more rows than free slots): no channel named
        return;
    }
    if (bend_clamped) {
        bend::flag_clamped();
    }
    stream_next_row = (uint16_t)(stream_next_row + rows);
    ack();
}

// The bending rows of a frame into turns rows (channels 0-2; channel 3's column from `value`, 0
// without): the device's inverse, ~5,000 cycles a row. The first bad row's status; *clamped: a
// beta_d was outside the safe range.
tsa_status_t bend_rows_to_turns(uint8_t rows, const BendRows &bend, const float (*value)[TSA_NUM_CHANNELS],
                                float turns[][TSA_NUM_CHANNELS], bool *clamped)
{
    const float *pair = bend.beta;
    for (uint8_t r = 0; r < rows; ++r, pair += bend.stride) {
        bool row_clamped = false;
        tsa_status_t st = bend::to_turns(params_channel, pair[0], pair[1], turns[r], &row_clamped);
        if (st != TSA_OK) {
            return st;
        }
        turns[r][3] = value ? value[r][3] : 0.0f;
        *clamped = *clamped || row_clamped;
    }
    return TSA_OK;
}

const uint8_t BEND_FRAME_MAX_ROWS =
    TSA_STREAM_BEND_MAX_ROWS > TSA_STREAM_MAX_TICKS ? TSA_STREAM_BEND_MAX_ROWS : TSA_STREAM_MAX_TICKS;

// push_frame of a frame of bending rows: all of them into turns first, so a bad row refuses the
// frame whole (NAK naming channel 0). Out of line, with the turns on its own stack frame: a frame
// of other spaces does not carry them.
__attribute__((noinline)) void push_bend_frame(uint8_t mask, uint8_t rows, const float (*value)[TSA_NUM_CHANNELS],
                                               const BendRows &bend)
{
    float turns[BEND_FRAME_MAX_ROWS][TSA_NUM_CHANNELS];
    bool clamped = false;
    tsa_status_t st = bend_rows_to_turns(rows, bend, value, turns, &clamped);
    if (st != TSA_OK) {
        nak((uint8_t)st, 0);
        return;
    }
    push_frame(mask, rows, turns, FW_BEND_MASK, clamped);
}

}  // namespace

void load_params()
{
    load_defaults();
    boot_counter = storage::boot_count_increment();
    param_source = storage::load(&params_global, params_channel);
    line_baud_code = params_global.baud_code;
}

void apply_spaces()
{
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        models::set_space(c, params_channel[c].setpoint_space);
        adaptive::set_channel(c, params_channel[c], params_global);
    }
}

void announce_boot()
{
    fill_hello(&out.hello);
    uart::write_unsolicited(TSA_MSG_ID_BOOT, (const uint8_t *)&out.hello, sizeof(out.hello), 0);
}

// ---- the handlers, in ID order ----

void cmd_ping(const Payload &)
{
    models::discard_staging();  // an upload the last session left uncommitted
    fill_hello(&out.hello);
    reply(TSA_MSG_ID_HELLO, &out.hello, sizeof(out.hello));
}

void cmd_get_status(const Payload &)
{
    tsa_msg_status_t &s = out.status;
    control::Snapshot snap;
    control::snapshot(&snap);
    memset(&s, 0, sizeof(s));
    s.tick = snap.tick;
    hostlink::status_counters(&s);
    s.rx_overruns = uart::overruns();
    s.underruns = snap.underruns;
    uint8_t mode = 0, drive = 0;
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        s.measured_turns[c] = snap.measured[c];
        s.setpoint_turns[c] = snap.setpoint[c];
        s.faults[c] = snap.faults[c];
        mode |= (uint8_t)(snap.mode[c] << (TSA_DRIVE_BITS * c));
        drive |= (uint8_t)(snap.drive[c] << (TSA_DRIVE_BITS * c));
    }
    s.mode = mode;
    s.drive = drive;
    s.boot_counter = boot_counter;
    s.stream_free = snap.stream_free;  // of snap.tick: a tick since would make it look fresher
    s.stream_rows = snap.stream_rows;
    s.reset_cause = sysdiag::reset_cause();
    s.param_source = param_source;
    s.eeprom_busy = storage::busy() ? 1 : 0;
    s.lease_ok = snap.lease_ok;
    s.stream_next_row = stream_next_row;
    reply(TSA_MSG_ID_STATUS, &s, sizeof(s));
}

void cmd_set_params(const Payload &in)
{
    const tsa_msg_set_params_t &m = in.set_params;
    if (storage::busy()) {
        nak(TSA_ERR_STATE);  // a save is writing the live blocks (storage.cpp): wait for eeprom_busy to clear
        return;
    }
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
    if (m.block == TSA_PARAM_BLOCK_ADAPTIVE) {
        if (!TSA_FW_ADAPTIVE) {
            nak(TSA_ERR_STATE, TSA_NO_FIELD, m.block);  // the adaptive space is not in this build
            return;
        }
        tsa_params_adaptive_t a;
        memcpy(&a, m.data, sizeof(a));
        adaptive::apply(a);
        ack();
        return;
    }
    if (m.block == TSA_PARAM_BLOCK_BEND) {
        if (!TSA_FW_IMU) {
            nak(TSA_ERR_STATE, TSA_NO_FIELD, m.block);  // the IMU (and its loop) is not in this build
            return;
        }
        tsa_params_bend_t b;
        memcpy(&b, m.data, sizeof(b));
        bend_loop::apply(b);
        ack();
        return;
    }
    if (m.block == TSA_PARAM_BLOCK_CHANNEL) {
        const tsa_params_channel_t *p = (const tsa_params_channel_t *)(const void *)m.data;
        if (!adaptive::space_allowed(m.channel, p->setpoint_space)) {
            nak(TSA_ERR_STATE, TSA_PARAM_CHANNEL_SETPOINT_SPACE, TSA_PARAM_BLOCK_CHANNEL);  // one adaptive channel
            return;
        }
    }
    if (m.block == TSA_PARAM_BLOCK_GLOBAL) {
        tsa_params_global_t g;
        memcpy(&g, m.data, sizeof(g));
        if (!telemetry_fits_line(g.tick_period_us, g.telemetry_decimation, g.telemetry_current)) {
            nak(TSA_ERR_PARAM, TSA_PARAM_GLOBAL_TELEMETRY_DECIMATION, TSA_PARAM_BLOCK_GLOBAL);
            return;
        }
        params_global = g;
        apply_all_params();
    } else {
        memcpy(&params_channel[m.channel], m.data, sizeof(tsa_params_channel_t));
        control::apply_channel(m.channel, params_channel[m.channel], params_global);
        models::set_space(m.channel, params_channel[m.channel].setpoint_space);
        adaptive::set_channel(m.channel, params_channel[m.channel], params_global);
    }
    ack();
}

void cmd_get_params(const Payload &in)
{
    const tsa_msg_get_params_t &m = in.get_params;
    memset(&out.params, 0, sizeof(out.params));
    out.params.block = m.block;
    out.params.channel = m.channel;
    if (m.block == TSA_PARAM_BLOCK_GLOBAL && m.channel == 0) {
        out.params.len = sizeof(params_global);
        memcpy(out.params.data, &params_global, sizeof(params_global));
    } else if (m.block == TSA_PARAM_BLOCK_CHANNEL && m.channel < TSA_NUM_CHANNELS) {
        out.params.len = sizeof(tsa_params_channel_t);
        memcpy(out.params.data, &params_channel[m.channel], sizeof(tsa_params_channel_t));
    } else if (m.block == TSA_PARAM_BLOCK_ADAPTIVE && m.channel == 0 && TSA_FW_ADAPTIVE) {
        out.params.len = sizeof(tsa_params_adaptive_t);
        memcpy(out.params.data, &adaptive::params(), sizeof(tsa_params_adaptive_t));
    } else if (m.block == TSA_PARAM_BLOCK_BEND && m.channel == 0 && TSA_FW_IMU) {
        out.params.len = sizeof(tsa_params_bend_t);
        memcpy(out.params.data, &bend_loop::params(), sizeof(tsa_params_bend_t));
    } else {
        nak(TSA_ERR_RANGE, TSA_NO_FIELD, m.block);
        return;
    }
    reply(TSA_MSG_ID_PARAMS, &out.params, sizeof(out.params));
}

void cmd_save_params(const Payload &in)
{
    if (!storage::save_start(params_global, params_channel, in.save_params.abort_after_bytes)) {
        nak(TSA_ERR_STATE);
    } else {
        ack();
    }
}

void cmd_load_defaults(const Payload &)
{
    if (storage::busy()) {
        nak(TSA_ERR_STATE);  // as SET_PARAMS while a save runs
        return;
    }
    load_defaults();
    apply_all_params();
    ack();
}

void cmd_set_setpoint(const Payload &in)
{
    const tsa_msg_set_setpoint_t &m = in.set_setpoint;
    uint8_t latched = control::latched_channel(m.mask);
    if (latched != TSA_NO_FIELD) {
        nak(TSA_ERR_STATE, latched);  // out of the host's control until CLEAR_FAULTS
        return;
    }
    float turns[TSA_NUM_CHANNELS] = {0.0f, 0.0f, 0.0f, 0.0f};
    int16_t duty[TSA_NUM_CHANNELS] = {0, 0, 0, 0};
    uint8_t model_mask = 0, volts_mask = 0, volts_clamped = 0;
    uint8_t bend_mask = 0, bad = TSA_NO_FIELD;
    bool clamped = false;
    tsa_status_t bst = bend::mask_of(m.mask, params_channel, &bend_mask, &bad);
    if (bst == TSA_OK && bend_mask && bend_loop::latched()) {
        nak(TSA_ERR_STATE, bend_loop::latched(), TSA_NAK_BLOCK_BEND_LOOP);  // the IMU loop lost its IMU
        return;
    }
    if (bst == TSA_OK && bend_mask) {
        bad = 0;
        bst = bend::to_turns(params_channel, m.value[0], m.value[1], turns, &clamped);
    }
    if (bst != TSA_OK) {
        nak((uint8_t)bst, bad);
        return;
    }
    uint8_t adaptive_channel = TSA_NO_FIELD;
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        if ((m.mask & (1u << c)) && !(bend_mask & (1u << c))) {
            uint8_t space = params_channel[c].setpoint_space;
            tsa_status_t st;
            if (space == TSA_SPACE_ADAPTIVE) {
                uint8_t check = adaptive::start_check(c, m.value[c]);
                if (check != TSA_ADAPTIVE_CHECK_OK) {
                    nak(TSA_ERR_STATE, check, TSA_NAK_BLOCK_ADAPTIVE);  // why it cannot start
                    return;
                }
                adaptive_channel = c;
                model_mask |= (uint8_t)(1u << c);
                st = TSA_OK;
            } else if (space == TSA_SPACE_HYSTERETIC || space == TSA_SPACE_TCS_CONTRACTION) {
                // Converted by the model in the tick; needs a model bound to this channel.
                st = !isfinite(m.value[c]) ? TSA_ERR_NAN : (models::accepts(c, space) ? TSA_OK : TSA_ERR_STATE);
                model_mask |= (uint8_t)(1u << c);
            } else if (space == TSA_SPACE_VOLTAGE) {
                st = isfinite(m.value[c]) ? TSA_OK : TSA_ERR_NAN;
                if (st == TSA_OK) {
                    bool over = false;
                    duty[c] = control::volts_to_duty(c, m.value[c], &over);
                    volts_mask |= (uint8_t)(1u << c);
                    volts_clamped |= over ? (uint8_t)(1u << c) : 0u;
                }
            } else {
                st = to_turns(c, m.value[c], &turns[c]);
            }
            if (st != TSA_OK) {
                nak((uint8_t)st, c);
                return;
            }
        }
    }
    if (bend_mask) {
        bend_loop::on_bend_command(false);
    }
    control::set_hold((uint8_t)(m.mask & ~model_mask & ~volts_mask), turns);
    control::set_model_desired(model_mask, m.value);
    control::set_open_loop(volts_mask, duty, volts_clamped);
    if (adaptive_channel != TSA_NO_FIELD) {
        ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { adaptive::set_desired_locked(adaptive_channel, m.value[adaptive_channel], false); }
    }
    if (clamped) {
        bend::flag_clamped();
    }
    ack();
}

void cmd_stream_setpoints(const Payload &in)
{
    const tsa_msg_stream_setpoints_t &m = in.stream_setpoints;
    uint8_t bend_mask = 0;
    if (!stream_rows_are_next(m.first_row, m.rows, TSA_STREAM_MAX_TICKS) ||
        !stream_mask_accepted(m.mask, false, &bend_mask)) {
        return;
    }
    if (bend_mask) {
        push_bend_frame(m.mask, m.rows, m.value, BendRows{&m.value[0][0], TSA_NUM_CHANNELS});
    } else {
        push_frame(m.mask, m.rows, m.value, 0, false);
    }
}

void cmd_clear_faults(const Payload &in)
{
    bend_loop::clear_faults(in.clear_faults.mask, in.clear_faults.keep);
    control::clear_faults(in.clear_faults.mask, in.clear_faults.keep);
    ack();
}

void cmd_estop(const Payload &)
{
    bend_loop::reset();
    control::estop();
    ack();
}

void cmd_set_telemetry(const Payload &in)
{
    uint16_t decimation = in.set_telemetry.decimation;
    if (decimation > TSA_TELEMETRY_DECIMATION_MAX) {
        nak(TSA_ERR_RANGE);
    } else if (!telemetry_fits_line(params_global.tick_period_us, decimation, params_global.telemetry_current)) {
        nak(TSA_ERR_PARAM, TSA_PARAM_GLOBAL_TELEMETRY_DECIMATION, TSA_PARAM_BLOCK_GLOBAL);
    } else {
        control::set_telemetry_decimation(decimation);
        ack();
    }
}

void cmd_get_diag(const Payload &)
{
    tsa_msg_diag_t &d = out.diag;
    control::Timing t;
    control::take_timing(&t, true);
    memset(&d, 0, sizeof(d));
    d.tick = control::tick_count();
    d.tick_cycles_sum = t.cycles_sum;
    d.tick_count = t.count;
    d.loop_count = sysdiag::loop_passes;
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
    d.loop_gap_max_ticks = t.loop_gap_max;
    reply(TSA_MSG_ID_DIAG, &d, sizeof(d));
}

void cmd_zero_encoders(const Payload &in)
{
    control::zero_encoders(in.zero_encoders.mask);
    ack();
}

void cmd_watchdog_test(const Payload &)
{
    ack();
    starve_watchdog = true;
}

void cmd_model_chunk(const Payload &in)
{
    const tsa_msg_model_chunk_t &m = in.model_chunk;
    uint8_t check = TSA_NO_FIELD;
    tsa_status_t st = models::chunk(m.offset, m.len, m.data, &check);
    if (st != TSA_OK) {
        nak((uint8_t)st, check);
    } else {
        ack();
    }
}

void cmd_model_commit(const Payload &in)
{
    const tsa_msg_model_commit_t &m = in.model_commit;
    uint8_t check = TSA_NO_FIELD;
    wdt_reset();  // a Preisach table build takes ~6 ms at L = 15
    tsa_status_t st = models::commit(m.kind, m.channel, m.size, &check);
    if (st != TSA_OK) {
        nak((uint8_t)st, check, m.kind);
    } else {
        ack();
    }
}

void cmd_get_models(const Payload &)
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
    for (uint8_t k = 0; k < FW_FSR_COUNT; ++k) {
        m.fsr_volts[k] = sensors::fsr_volts(r, k);
        m.fsr_force_n[k] = sensors::fsr_force_n(r, k);
        m.fsr_code[k] = r.fsr_code[k];
    }
    imu::Info imu_info;
    imu::info(&imu_info);
    m.imu_part_number = imu_info.part_number;
    imu::Angles a;
    imu::angles(&a);
    if (!imu::tip(a, &m.imu_bend_centideg, &m.imu_direction_centideg)) {
        m.imu_bend_centideg = m.imu_direction_centideg = (int16_t)TSA_TELEMETRY_NONE;
    }
    m.imu_state = imu_info.state;
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        m.current_ma[c] = current::milliamps(c);
        m.cs_offset_code_q4[c] = current::offset_code_q4(c);
    }
    reply(TSA_MSG_ID_MODELS, &m, sizeof(m));
}

void cmd_stream_counts(const Payload &in)
{
    const tsa_msg_stream_counts_t &m = in.stream_counts;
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

void cmd_flush_setpoints(const Payload &)
{
    bend_loop::reset();
    control::flush_setpoints();
    ack();
}

void cmd_stream_bend(const Payload &in)
{
    const tsa_msg_stream_bend_t &m = in.stream_bend;
    uint8_t bend_mask = 0;
    if (stream_rows_are_next(m.first_row, m.rows, TSA_STREAM_BEND_MAX_ROWS) &&
        stream_mask_accepted(m.mask, true, &bend_mask)) {
        push_bend_frame(m.mask, m.rows, nullptr, BendRows{&m.row[0].beta_rad, 2});
    }
}

}  // namespace commands
