/* The message table for the host (tsa_msg_desc_get), the model-check texts, and compile-time checks
 * that the wire structs have the same layout on the AVR and the host. */
#include "tsa/messages.h"

#include <stddef.h>

#include "port/progmem.h"
#include "tsa/frame.h"

#define TSA_CHECK_SIZE(type, size) _Static_assert(sizeof(type) == (size), #type " size")
#define TSA_CHECK_FITS(type) _Static_assert(sizeof(type) <= TSA_FRAME_MAX_PAYLOAD, #type " fits a frame")

TSA_CHECK_SIZE(tsa_msg_ack_t, 12);
TSA_CHECK_SIZE(tsa_msg_nak_t, 8);
TSA_CHECK_SIZE(tsa_msg_hello_t, 16);
TSA_CHECK_SIZE(tsa_msg_status_t, 96);
TSA_CHECK_SIZE(tsa_msg_set_params_t, 4 + TSA_PARAM_MAX_BYTES);
TSA_CHECK_SIZE(tsa_msg_get_params_t, 2);
TSA_CHECK_SIZE(tsa_msg_save_params_t, 2);
TSA_CHECK_SIZE(tsa_msg_set_setpoint_t, 20);
TSA_CHECK_SIZE(tsa_msg_stream_setpoints_t, 4 + 4 * TSA_STREAM_MAX_TICKS * TSA_NUM_CHANNELS);
TSA_CHECK_SIZE(tsa_msg_stream_counts_t, 4 + 16 + 8 * (TSA_STREAM_COUNTS_MAX_ROWS - 1));
TSA_CHECK_FITS(tsa_msg_stream_counts_t);
TSA_CHECK_SIZE(tsa_msg_stream_bend_t, 4 + 8 * TSA_STREAM_BEND_MAX_ROWS);
TSA_CHECK_FITS(tsa_msg_stream_bend_t);
_Static_assert(sizeof(((tsa_msg_stream_bend_t *)0)->row) == 8 * TSA_STREAM_BEND_MAX_ROWS, "stream bend rows");
_Static_assert(sizeof(((tsa_msg_stream_counts_t *)0)->change) ==
                   2 * TSA_NUM_CHANNELS * (TSA_STREAM_COUNTS_MAX_ROWS - 1), "stream counts rows");
TSA_CHECK_SIZE(tsa_msg_clear_faults_t, 2);
TSA_CHECK_SIZE(tsa_msg_set_telemetry_t, 2);
TSA_CHECK_SIZE(tsa_msg_zero_encoders_t, 1);
TSA_CHECK_SIZE(tsa_msg_telemetry_t, 68);
TSA_CHECK_SIZE(tsa_msg_telemetry_current_t, TSA_TELEMETRY_CURRENT_BYTES);
TSA_CHECK_SIZE(tsa_msg_models_t, 96);
TSA_CHECK_SIZE(tsa_msg_bend_loop_t, 12);
TSA_CHECK_SIZE(tsa_msg_model_chunk_t, 4 + TSA_MODEL_CHUNK_MAX_BYTES);
TSA_CHECK_SIZE(tsa_msg_model_commit_t, 4);
TSA_CHECK_FITS(tsa_msg_model_chunk_t);
TSA_CHECK_FITS(tsa_msg_telemetry_t);
_Static_assert(sizeof(tsa_msg_telemetry_t) + sizeof(tsa_msg_telemetry_current_t) <= TSA_FRAME_MAX_PAYLOAD, "telemetry with its current tail fits a frame");
_Static_assert(sizeof(((tsa_msg_model_chunk_t *)0)->data) == TSA_MODEL_CHUNK_MAX_BYTES, "chunk data");
_Static_assert(offsetof(tsa_msg_telemetry_t, sensor_adc0_centi) % 2 == 0, "telemetry alignment");
TSA_CHECK_SIZE(tsa_msg_diag_t, 60);

TSA_CHECK_FITS(tsa_msg_status_t);
TSA_CHECK_FITS(tsa_msg_set_params_t);
TSA_CHECK_FITS(tsa_msg_stream_setpoints_t);
TSA_CHECK_FITS(tsa_msg_diag_t);

_Static_assert(sizeof(((tsa_msg_set_params_t *)0)->data) == TSA_PARAM_MAX_BYTES, "param data");
_Static_assert(sizeof(((tsa_msg_set_setpoint_t *)0)->value) == 4 * TSA_NUM_CHANNELS, "setpoint");
_Static_assert(sizeof(((tsa_msg_stream_setpoints_t *)0)->value) ==
                   4 * TSA_STREAM_MAX_TICKS * TSA_NUM_CHANNELS, "stream rows");
_Static_assert(sizeof(((tsa_msg_telemetry_t *)0)->faults) == TSA_NUM_CHANNELS, "telemetry");
_Static_assert(offsetof(tsa_msg_status_t, measured_turns) % 4 == 0, "status float alignment");
_Static_assert(offsetof(tsa_msg_status_t, commands_executed) % 4 == 0, "status counter alignment");
_Static_assert(offsetof(tsa_msg_telemetry_t, effort_mv) % 2 == 0, "telemetry alignment");
_Static_assert(offsetof(tsa_msg_telemetry_t, setpoint_counts) % 4 == 0 &&
                   offsetof(tsa_msg_telemetry_t, measured_counts) % 4 == 0, "telemetry alignment");
_Static_assert(offsetof(tsa_msg_diag_t, encoder_errors) % 4 == 0, "diag alignment");
_Static_assert(offsetof(tsa_msg_models_t, imu_part_number) % 4 == 0, "models alignment");
_Static_assert(TSA_DRIVE_BITS * TSA_NUM_CHANNELS == 8 * sizeof(((tsa_msg_telemetry_t *)0)->drive), "telemetry drive: 2 bits per channel");
_Static_assert(TSA_LINK_WINDOW >= 1 && TSA_LINK_WINDOW <= 8, "link window");
_Static_assert(TSA_LINK_REPLY_CACHE >= 2 * TSA_LINK_WINDOW - 1, "reply cache: exactly-once needs 2 W - 1");
_Static_assert(TSA_LINK_EXECUTED_LOG >= TSA_LINK_REPLY_CACHE && TSA_LINK_EXECUTED_LOG <= 255, "executed log");

/* ---- the message table ---- */

/* Commands first, IDs 1..TSA_MSG_COMMAND_COUNT in table order; commands below 0x80, device
 * messages from 0x80; every payload fits a frame and a byte of tsa_msg_desc_t. */
#define TSA_CHECK_ROW_(NAME, name, id, payload, kind, reply)                                              \
    TSA_MSG_IF_COMMAND_##kind(_Static_assert(TSA_MSG_ID_##NAME == TSA_MSG_COMMAND_INDEX_##NAME + 1,         \
                                             #NAME ": commands have IDs 1, 2, 3... in table order");)     \
    _Static_assert((TSA_MSG_DIR_##kind == TSA_MSG_TO_DEVICE) == ((id) < 0x80), #NAME ": ID and direction"); \
    _Static_assert(TSA_MSG_SIZE_##payload(name) <= TSA_FRAME_MAX_PAYLOAD && TSA_FRAME_MAX_PAYLOAD <= 255,    \
                   #NAME ": payload fits a frame");
TSA_MESSAGES(TSA_CHECK_ROW_)

#define TSA_DESC_ROW_(NAME, name, id, payload, kind, reply)                                               \
    {#name, (uint8_t)(id), TSA_MSG_DIR_##kind, TSA_MSG_KIND_##kind, (uint8_t)TSA_MSG_ID_##reply,            \
     (uint8_t)TSA_MSG_SIZE_##payload(name), {0, 0, 0}},

/* Not in flash: only the host reads it (the firmware's command table comes from TSA_MESSAGES). */
static const tsa_msg_desc_t MESSAGES[] = {TSA_MESSAGES(TSA_DESC_ROW_)};

uint8_t tsa_msg_count(void) { return (uint8_t)(sizeof(MESSAGES) / sizeof(MESSAGES[0])); }

tsa_status_t tsa_msg_desc_get(uint8_t index, tsa_msg_desc_t *out)
{
    if (out == NULL) {
        return TSA_ERR_NULL;
    }
    if (index >= tsa_msg_count()) {
        return TSA_ERR_RANGE;
    }
    *out = MESSAGES[index];
    return TSA_OK;
}

/* ---- fault bits and drive states ---- */

#define TSA_TEXT_(text) TSA_HOST_TEXT(text)

#define TSA_FAULT_DESC_ROW_(NAME, name, bit, kind, text) {#name, TSA_TEXT_(text), (bit), TSA_FAULT_KIND_##kind, 0},
#define TSA_FAULT_CHECK_ROW_(NAME, name, bit, kind, text) \
    _Static_assert((bit) != 0 && ((bit) & ((bit) - 1)) == 0 && (bit) <= 0x8000, #NAME ": one bit of 16");
TSA_FAULTS(TSA_FAULT_CHECK_ROW_)
#define TSA_DRIVE_DESC_ROW_(NAME, name, value, text) {#name, TSA_TEXT_(text), (value), 0, 0},
#define TSA_DRIVE_INDEX_ROW_(NAME, name, value, text) TSA_DRIVE_INDEX_##NAME,
enum { TSA_DRIVE_STATES(TSA_DRIVE_INDEX_ROW_) TSA_DRIVE_COUNT_ };
#define TSA_DRIVE_CHECK_ROW_(NAME, name, value, text) \
    _Static_assert((int)TSA_DRIVE_##NAME == (int)TSA_DRIVE_INDEX_##NAME, #NAME ": drive states are 0, 1, 2... in table order");
TSA_DRIVE_STATES(TSA_DRIVE_CHECK_ROW_)

/* Only the host reads these (the firmware uses the TSA_FAULT_* and TSA_DRIVE_* constants). */
static const tsa_code_desc_t FAULTS[] = {TSA_FAULTS(TSA_FAULT_DESC_ROW_)};
static const tsa_code_desc_t DRIVE_STATES[] = {TSA_DRIVE_STATES(TSA_DRIVE_DESC_ROW_)};

uint8_t tsa_fault_count(void) { return (uint8_t)(sizeof(FAULTS) / sizeof(FAULTS[0])); }

tsa_status_t tsa_fault_desc_get(uint8_t index, tsa_code_desc_t *out)
{
    if (out == NULL) {
        return TSA_ERR_NULL;
    }
    if (index >= tsa_fault_count()) {
        return TSA_ERR_RANGE;
    }
    *out = FAULTS[index];
    return TSA_OK;
}

uint8_t tsa_drive_count(void) { return (uint8_t)(sizeof(DRIVE_STATES) / sizeof(DRIVE_STATES[0])); }

tsa_status_t tsa_drive_desc_get(uint8_t index, tsa_code_desc_t *out)
{
    if (out == NULL) {
        return TSA_ERR_NULL;
    }
    if (index >= tsa_drive_count()) {
        return TSA_ERR_RANGE;
    }
    *out = DRIVE_STATES[index];
    return TSA_OK;
}

const char *tsa_model_check_text(uint8_t check)
{
#ifdef __AVR__
    (void)check;
    return NULL;
#else
    switch (check) {
    case TSA_MODEL_CHECK_KIND: return "unknown model kind";
    case TSA_MODEL_CHECK_CHANNEL: return "channel out of range";
    case TSA_MODEL_CHECK_SIZE: return "size differs from the kind's (or L above the device's maximum)";
    case TSA_MODEL_CHECK_STAGED: return "fewer bytes staged than the size since the last commit";
    case TSA_MODEL_CHECK_CONTENT: return "the model's own validation failed";
    case TSA_MODEL_CHECK_STREAMING:
        return "stream rows are still queued, and the staging area is the stream ring's memory: upload once "
               "the ring has drained";
    case TSA_FIELD_MODEL_STAGED:
        return "a model upload is staged but not committed, in the stream ring's memory: commit it, or "
               "reconnect (PING) to discard it";
    default: return NULL;
    }
#endif
}

const char *tsa_adaptive_check_text(uint8_t check)
{
#ifdef __AVR__
    (void)check;
    return NULL;
#else
    switch (check) {
    case TSA_ADAPTIVE_CHECK_OK: return "ok";
    case TSA_ADAPTIVE_CHECK_NO_LENGTH:
        return "no string length reading: the adaptive space starts only with the SPS-L225 answering through the "
               "ADS1115 (sensors_enabled bit 1) within sensor_timeout_ms";
    case TSA_ADAPTIVE_CHECK_NO_FORCE:
        return "no string force reading: the adaptive space starts only with the HX711 load cell answering "
               "within sensor_timeout_ms";
    case TSA_ADAPTIVE_CHECK_LENGTH_LOST: return "the length sensor stopped answering while running: braked";
    case TSA_ADAPTIVE_CHECK_FORCE_LOST: return "the HX711 load cell stopped answering while running: braked";
    case TSA_ADAPTIVE_CHECK_CONFIG:
        return "the adaptive block with this channel's tsa_L0_m, tsa_r0_m and max_effort_v gives no valid "
               "controller";
    case TSA_ADAPTIVE_CHECK_DOMAIN:
        return "desired length outside (0, tsa_L0_m), or the estimator or controller left its domain";
    case TSA_ADAPTIVE_CHECK_FAULTED: return "the adaptive channel is stopped (latched): CLEAR_FAULTS first";
    case TSA_ADAPTIVE_CHECK_MEMORY:
        return "a TCS model is committed: the adaptive state uses the TCS table's memory (one or the other)";
    default: return NULL;
    }
#endif
}
