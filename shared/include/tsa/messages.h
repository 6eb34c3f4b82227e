/* Message types and payload layouts of the link (frames: tsa/frame.h). Declared once, here:
 * the firmware includes this header and the host reads it through cffi (tsactl.device.protocol).
 *
 * Every message is a row of TSA_MESSAGES below: its ID, name, payload, kind and reply. Message
 * TSA_MSG_ID_<NAME> carries the payload struct tsa_msg_<name>_t (lower case), or nothing.
 * Host->device commands have IDs below 0x80, device->host messages 0x80 and above.
 * Every command is answered by exactly one frame with the command's SEQ: either its reply (the
 * table's reply column) or TSA_MSG_ID_NAK. Telemetry and BOOT frames carry the device's own
 * telemetry sequence counter instead.
 *
 * Layout rules: natural alignment (every field offset a multiple of its size), explicit
 * padding, little-endian, sizes checked by _Static_assert in src/messages.c. Array lengths are
 * literals (cffi needs them) equal to the named constants, checked there too. */
#ifndef TSA_MESSAGES_H
#define TSA_MESSAGES_H

#include <stdint.h>

#include "tsa/status.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TSA_PROTOCOL_VERSION 16 /* what changed in each version: docs/protocol.md "Versions" */
#define TSA_NUM_CHANNELS 4
#define TSA_STREAM_MAX_TICKS 5   /* setpoint rows per STREAM_SETPOINTS frame */
/* The setpoint ring holds 8-byte slots. A row takes one ("narrow": per channel the change in
 * counts from the row before, int16) when it and the row appended before it hold counts in every
 * column (turns-space channels and columns outside the mask) and no column changes by more than
 * this many counts; otherwise two (four int32: counts, or the float bits of a model-space value).
 * HELLO stream_capacity, ACK / NAK free_slots and STATUS stream_free count slots. */
#define TSA_STREAM_NARROW_MAX_DELTA 32767
#define TSA_STREAM_COUNTS_MAX_ROWS 10 /* rows per STREAM_COUNTS frame */
#define TSA_STREAM_BEND_MAX_ROWS 10   /* rows per STREAM_BEND frame */
#define TSA_PARAM_MAX_BYTES 88   /* largest parameter block carried by SET_PARAMS / PARAMS */
#define TSA_LINK_WINDOW 4        /* commands the host may have in flight without a reply */
#define TSA_LINK_REPLY_CACHE 7   /* replies the device keeps for re-sends: 2 W - 1 makes W exactly-once */
#define TSA_LINK_EXECUTED_LOG 16 /* commands the device remembers as run (SEQ, frame CRC): a later copy is not run again */
#define TSA_NO_FIELD 0xFF        /* nak.field when the error names no parameter field */

/* Message directions and kinds (tsa_msg_desc_t). */
#define TSA_MSG_TO_DEVICE 0
#define TSA_MSG_TO_HOST 1
#define TSA_MSG_KIND_SESSION 0 /* PING: starts a session (reply cache and executed log cleared), never cached */
#define TSA_MSG_KIND_QUERY 1   /* only reads: a repeated SEQ runs it again (its reply is not cached) */
#define TSA_MSG_KIND_EFFECT 2  /* changes state: runs once; a repeated SEQ gets the cached reply */
#define TSA_MSG_KIND_REPLY 3   /* device -> host: the answer to a command, with the command's SEQ */
#define TSA_MSG_KIND_EVENT 4   /* device -> host, unsolicited: the device's telemetry sequence counter */

/* cffi-skip-begin */
/* Every message, once: X(NAME, name, id, payload, kind, reply)
 *   NAME, name  the ID is TSA_MSG_ID_<NAME>; the firmware's handler of a command is cmd_<name>
 *   payload     PAYLOAD: the struct tsa_msg_<name>_t; EMPTY: no payload
 *   kind        SESSION, QUERY, EFFECT (host -> device, IDs below 0x80), REPLY, EVENT (device ->
 *               host, IDs 0x80 and above): TSA_MSG_KIND_*
 *   reply       a command's answer (or TSA_MSG_ID_NAK when refused); NONE for device messages
 * Commands come first, with IDs 1, 2, 3... in table order: the firmware indexes its handler table
 * by ID - 1 (checked in src/messages.c). The host reads the table through tsa_msg_desc_get. */
#define TSA_MESSAGES(X) \
    X(PING,             ping,             0x01, EMPTY,   SESSION, HELLO)  \
    X(GET_STATUS,       get_status,       0x02, EMPTY,   QUERY,   STATUS) \
    X(SET_PARAMS,       set_params,       0x03, PAYLOAD, EFFECT,  ACK)    /* or NAK naming the field */ \
    X(GET_PARAMS,       get_params,       0x04, PAYLOAD, QUERY,   PARAMS) \
    X(SAVE_PARAMS,      save_params,      0x05, PAYLOAD, EFFECT,  ACK)    /* when the save is queued; STATUS.eeprom_busy */ \
    X(LOAD_DEFAULTS,    load_defaults,    0x06, EMPTY,   EFFECT,  ACK)    /* all blocks back to defaults (not saved) */ \
    X(SET_SETPOINT,     set_setpoint,     0x07, PAYLOAD, EFFECT,  ACK)    /* channels in mask hold the given setpoint; NAK STATE on a latched fault */ \
    X(STREAM_SETPOINTS, stream_setpoints, 0x08, PAYLOAD, EFFECT,  ACK)    /* free_slots, next_row: row index rules below */ \
    X(CLEAR_FAULTS,     clear_faults,     0x09, PAYLOAD, EFFECT,  ACK)    /* the channels' faults but those in keep */ \
    X(ESTOP,            estop,            0x0A, EMPTY,   EFFECT,  ACK)    /* all channels brake, ESTOP latched, the ring emptied */ \
    X(SET_TELEMETRY,    set_telemetry,    0x0B, PAYLOAD, EFFECT,  ACK)    \
    X(GET_DIAG,         get_diag,         0x0C, EMPTY,   QUERY,   DIAG)   \
    X(ZERO_ENCODERS,    zero_encoders,    0x0D, PAYLOAD, EFFECT,  ACK)    /* channels in mask read 0 turns here */ \
    X(WATCHDOG_TEST,    watchdog_test,    0x0E, EMPTY,   EFFECT,  ACK)    /* then the device stops feeding the watchdog */ \
    X(MODEL_CHUNK,      model_chunk,      0x0F, PAYLOAD, EFFECT,  ACK)    /* bytes into the model staging area */ \
    X(MODEL_COMMIT,     model_commit,     0x10, PAYLOAD, EFFECT,  ACK)    /* or NAK (field TSA_MODEL_CHECK_*): old model kept */ \
    X(GET_MODELS,       get_models,       0x11, EMPTY,   QUERY,   MODELS) /* sensors and model spaces in full precision */ \
    X(STREAM_COUNTS,    stream_counts,    0x12, PAYLOAD, EFFECT,  ACK)    /* STREAM_SETPOINTS in encoder counts, 10 rows */ \
    X(FLUSH_SETPOINTS,  flush_setpoints,  0x13, EMPTY,   EFFECT,  ACK)    /* empty the ring; streaming channels hold where they are */ \
    X(GET_ADAPTIVE,     get_adaptive,     0x14, EMPTY,   QUERY,   ADAPTIVE) /* the adaptive space: estimates, state, tick cost */ \
    X(GET_BEND_LOOP,    get_bend_loop,    0x15, EMPTY,   QUERY,   BEND_LOOP) /* the bending space's IMU loop: state, correction */ \
    X(STREAM_BEND,      stream_bend,      0x16, PAYLOAD, EFFECT,  ACK)    /* STREAM_SETPOINTS of the arm's bending space, 10 (beta_d, alpha_d) rows */ \
    X(ACK,              ack,              0x80, PAYLOAD, REPLY,   NONE)   \
    X(NAK,              nak,              0x81, PAYLOAD, REPLY,   NONE)   \
    X(HELLO,            hello,            0x82, PAYLOAD, REPLY,   NONE)   \
    X(STATUS,           status,           0x83, PAYLOAD, REPLY,   NONE)   \
    X(PARAMS,           params,           0x84, PAYLOAD, REPLY,   NONE)   \
    X(TELEMETRY,        telemetry,        0x85, PAYLOAD, EVENT,   NONE)   \
    X(DIAG,             diag,             0x86, PAYLOAD, REPLY,   NONE)   \
    X(BOOT,             boot,             0x87, PAYLOAD, EVENT,   NONE)   /* once after every reset; hello layout */ \
    X(MODELS,           models,           0x88, PAYLOAD, REPLY,   NONE)   \
    X(ADAPTIVE,         adaptive,         0x89, PAYLOAD, REPLY,   NONE)   \
    X(BEND_LOOP,        bend_loop,        0x8A, PAYLOAD, REPLY,   NONE)
/* STREAM_SETPOINTS, STREAM_COUNTS and STREAM_BEND append their rows when first_row is the device's next row;
 * a frame whose rows were all appended already is acknowledged again; a gap: NAK TSA_ERR_SEQUENCE
 * naming next_row. */

/* The IDs: TSA_MSG_ID_PING = 0x01, ...; TSA_MSG_ID_NONE (0) is no message. */
#define TSA_MSG_ID_ROW_(NAME, name, id, payload, kind, reply) TSA_MSG_ID_##NAME = id,
enum { TSA_MSG_ID_NONE = 0, TSA_MESSAGES(TSA_MSG_ID_ROW_) };

/* Helpers for expanding rows: TSA_MSG_SIZE_##payload(name) is the payload's byte size;
 * TSA_MSG_IF_COMMAND_##kind(...) keeps its arguments for a command, drops them otherwise, and
 * TSA_MSG_IF_DEVICE_##kind(...) for a device message;
 * TSA_MSG_DIR_##kind is its TSA_MSG_TO_* direction. */
#define TSA_MSG_SIZE_PAYLOAD(name) sizeof(tsa_msg_##name##_t)
#define TSA_MSG_SIZE_EMPTY(name) 0
#define TSA_MSG_IF_COMMAND_SESSION(...) __VA_ARGS__
#define TSA_MSG_IF_COMMAND_QUERY(...) __VA_ARGS__
#define TSA_MSG_IF_COMMAND_EFFECT(...) __VA_ARGS__
#define TSA_MSG_IF_COMMAND_REPLY(...)
#define TSA_MSG_IF_COMMAND_EVENT(...)
#define TSA_MSG_IF_DEVICE_SESSION(...)
#define TSA_MSG_IF_DEVICE_QUERY(...)
#define TSA_MSG_IF_DEVICE_EFFECT(...)
#define TSA_MSG_IF_DEVICE_REPLY(...) __VA_ARGS__
#define TSA_MSG_IF_DEVICE_EVENT(...) __VA_ARGS__
#define TSA_MSG_DIR_SESSION TSA_MSG_TO_DEVICE
#define TSA_MSG_DIR_QUERY TSA_MSG_TO_DEVICE
#define TSA_MSG_DIR_EFFECT TSA_MSG_TO_DEVICE
#define TSA_MSG_DIR_REPLY TSA_MSG_TO_HOST
#define TSA_MSG_DIR_EVENT TSA_MSG_TO_HOST

/* TSA_MSG_COMMAND_COUNT: the number of commands (their IDs are 1..TSA_MSG_COMMAND_COUNT). */
#define TSA_MSG_COMMAND_INDEX_ROW_(NAME, name, id, payload, kind, reply) \
    TSA_MSG_IF_COMMAND_##kind(TSA_MSG_COMMAND_INDEX_##NAME,)
enum { TSA_MESSAGES(TSA_MSG_COMMAND_INDEX_ROW_) TSA_MSG_COMMAND_COUNT };
/* cffi-skip-end */

/* One message as the host reads it (tsa_msg_desc_get); the firmware builds its own command table
 * (handlers, sizes, kinds, in flash) from TSA_MESSAGES. */
typedef struct {
    const char *name;     /* lower case: "set_params" (TSA_MSG_ID_SET_PARAMS, tsa_msg_set_params_t) */
    uint8_t id;
    uint8_t direction;    /* TSA_MSG_TO_DEVICE / TSA_MSG_TO_HOST */
    uint8_t kind;         /* TSA_MSG_KIND_* */
    uint8_t reply_id;     /* a command's answer besides NAK; 0 for device messages */
    uint8_t payload_size; /* bytes (0: empty payload) */
    uint8_t reserved[3];
} tsa_msg_desc_t;

/* Messages in the table (commands first). */
uint8_t tsa_msg_count(void);
/* Row `index` of the table into *out; TSA_ERR_RANGE beyond the last. */
tsa_status_t tsa_msg_desc_get(uint8_t index, tsa_msg_desc_t *out);

/* Telemetry's compact sensor/model fields: hundredths of the unit in int16 (uint16 for the
 * length), TSA_TELEMETRY_NONE (-32768) / TSA_TELEMETRY_NONE_U (65535) when not available. */
#define TSA_TELEMETRY_NONE (-32768)
#define TSA_TELEMETRY_NONE_U 65535

/* Reset cause bits (AVR MCUSR). */
#define TSA_RESET_POWER_ON 0x01
#define TSA_RESET_EXTERNAL 0x02
#define TSA_RESET_BROWN_OUT 0x04
#define TSA_RESET_WATCHDOG 0x08
#define TSA_RESET_JTAG 0x10

/* Where the active parameters came from at boot. */
#define TSA_PARAM_SOURCE_DEFAULTS 0      /* EEPROM empty (never saved) */
#define TSA_PARAM_SOURCE_SLOT_A 1
#define TSA_PARAM_SOURCE_SLOT_B 2
#define TSA_PARAM_SOURCE_DEFAULTS_CORRUPT 3 /* EEPROM held data but no valid copy */

/* Fault kinds (tsa_code_desc_t.kind, the kind column of TSA_FAULTS). */
#define TSA_FAULT_KIND_FLAG 0
#define TSA_FAULT_KIND_LATCHED 1

/* TELEMETRY and STATUS pack the four channels' drive states into one byte, TSA_DRIVE_BITS per
 * channel (STATUS its setpoint modes too). */
#define TSA_DRIVE_BITS 2

/* cffi-skip-begin */
/* Channel fault bits (STATUS faults, 16 bits; TELEMETRY faults: bits 0-7), once: X(NAME, name, bit, kind, text). The bit is
 * TSA_FAULT_<NAME>; kind LATCHED: the fault takes the channel out of the host's control until
 * CLEAR_FAULTS (what it does: text), FLAG: a report, the channel carries on. Every bit stays set
 * until CLEAR_FAULTS. The host reads names and texts through tsa_fault_desc_get. */
#define TSA_FAULTS(X) \
    X(SP_CLAMPED, sp_clamped, 0x01, FLAG,    "a setpoint beyond the soft limits was clamped") \
    X(UNDERRUN,   underrun,   0x02, FLAG,    "the stream ran dry: holding the last setpoint") \
    X(LIMIT,      limit,      0x04, LATCHED, "measured position beyond a soft limit: braked (a heater channel: its heating estimate beyond heater_cutoff_v, switched off)") \
    X(STALL,      stall,      0x08, LATCHED, "saturated effort without encoder movement: coasting (a heater channel: on without a new strain reading for heater_strain_timeout_ms, switched off)") \
    X(LEASE,      lease,      0x10, LATCHED, "no valid frame within lease_timeout_ms: the channel's lease_action (hold, then brake; brake; coast)") \
    X(ESTOP,      estop,      0x20, LATCHED, "e-stop command: braked") \
    X(ENCODER,    encoder,    0x40, FLAG,    "an impossible quadrature transition: encoder counts were lost") \
    X(MODEL,      model,      0x80, FLAG,    "the model could not serve the setpoint (no model, or outside it): holding the last turns target") \
    X(DRIVER,     driver,     0x100, LATCHED, "a Pololu G2's FLT line reported a driver fault (short circuit or over-current, under-voltage, over-temperature): braked; only CLEAR_FAULTS with keep 0 clears it (STATUS; TELEMETRY's one-byte faults carry bits 0-7, the channel shows braked)")
#define TSA_FAULT_ROW_(NAME, name, bit, kind, text) TSA_FAULT_##NAME = (bit),
enum { TSA_FAULTS(TSA_FAULT_ROW_) };
#define TSA_FAULT_LATCHED_ROW_(NAME, name, bit, kind, text) | (TSA_FAULT_KIND_##kind ? (bit) : 0)
/* The latched faults: LIMIT | STALL | LEASE | ESTOP | DRIVER. */
enum { TSA_FAULTS_LATCHED = 0 TSA_FAULTS(TSA_FAULT_LATCHED_ROW_) };

/* What drives a channel's bridge (STATUS / TELEMETRY drive), once: X(NAME, name, value, text). */
#define TSA_DRIVE_STATES(X) \
    X(RUNNING,  running,  0, "the position loop drives the channel to its setpoint (host lease valid, or off)") \
    X(HOLDING,  holding,  1, "the host lease expired: the position loop holds on its own for lease_hold_ms, then brakes") \
    X(BRAKED,   braked,   2, "output braked, both bridge inputs high (LIMIT, ESTOP, the lease action)") \
    X(COASTING, coasting, 3, "output off, both bridge inputs low (STALL, the lease action, channel disabled)")
#define TSA_DRIVE_ROW_(NAME, name, value, text) TSA_DRIVE_##NAME = (value),
enum { TSA_DRIVE_STATES(TSA_DRIVE_ROW_) };
/* cffi-skip-end */

/* One fault bit or drive state as the host reads it (tsa_fault_desc_get, tsa_drive_desc_get). */
typedef struct {
    const char *name;  /* lower case: "sp_clamped", "holding" */
    const char *text;  /* what it means (NULL on the AVR) */
    uint16_t value;    /* the bit (faults) or the value (drive states) */
    uint8_t kind;      /* faults: TSA_FAULT_KIND_*; drive states: 0 */
    uint8_t reserved;
} tsa_code_desc_t;

uint8_t tsa_fault_count(void);
/* Fault `index` (bit order) into *out; TSA_ERR_RANGE beyond the last. */
tsa_status_t tsa_fault_desc_get(uint8_t index, tsa_code_desc_t *out);
uint8_t tsa_drive_count(void);
/* Drive state `index` (= its value) into *out; TSA_ERR_RANGE beyond the last. */
tsa_status_t tsa_drive_desc_get(uint8_t index, tsa_code_desc_t *out);

/* Model upload (MODEL_CHUNK / MODEL_COMMIT). One staging area is shared by both kinds; the
 * device holds one Preisach model (one hysteretic channel) and one TCS lookup table (one TCS
 * channel). Staged bytes: a Preisach model is the first 16 + 4 L (L + 1) / 2 bytes of a
 * tsa_preisach_params_t (header and the used densities); a TCS table is a whole tsa_coil_lut_t. */
#define TSA_MODEL_KIND_PREISACH 1
#define TSA_MODEL_KIND_TCS_LUT 2
#define TSA_MODEL_STAGING_BYTES 1176     /* = sizeof(tsa_coil_lut_t) */
#define TSA_MODEL_PREISACH_MAX_LEVELS 15 /* device maximum L: params + table fit the staging area */
#define TSA_MODEL_CHUNK_MAX_BYTES 80
/* What a MODEL_CHUNK / MODEL_COMMIT NAK's field names (the error in brackets); the text the host
 * shows for each is tsa_model_check_text. */
#define TSA_MODEL_CHECK_KIND 0      /* unknown kind (RANGE) */
#define TSA_MODEL_CHECK_CHANNEL 1   /* channel out of range (RANGE) */
#define TSA_MODEL_CHECK_SIZE 2      /* size or L (SIZE) */
#define TSA_MODEL_CHECK_STAGED 3    /* staged bytes (STATE) */
#define TSA_MODEL_CHECK_CONTENT 4   /* the model's own validation (its status: NAN, PARAM, FORMAT...) */
#define TSA_MODEL_CHECK_STREAMING 5 /* MODEL_CHUNK while stream rows are queued (STATE) */
/* STREAM_SETPOINTS / STREAM_COUNTS / STREAM_BEND NAK field (error STATE): a model upload is staged but not
 * committed (text: tsa_model_check_text). */
#define TSA_FIELD_MODEL_STAGED 0xFE
/* What a TSA_MODEL_CHECK_* or TSA_FIELD_MODEL_STAGED means, in English; NULL for other values
 * (and on the AVR, which keeps no texts). */
const char *tsa_model_check_text(uint8_t check);

/* tsa_msg_models_t.imu_state bits (the BNO080 driver, firmware/src/imu.cpp). */
#define TSA_IMU_ENABLED 0x01      /* TSA_SENSOR_IMU set: the driver runs */
#define TSA_IMU_PRESENT 0x02      /* the part acknowledged its address in the last 500 ms */
#define TSA_IMU_IDENTIFIED 0x04   /* its product ID response was read since its last reset */
#define TSA_IMU_STREAMING 0x08    /* a rotation vector report arrived in the last 200 ms */
#define TSA_IMU_FAULT_ABSENT 0x10 /* enabled, and no acknowledge for 500 ms: missing or unpowered */
#define TSA_IMU_FAULT_SILENT 0x20 /* present, but no report for 500 ms after asking for them */

/* The adaptive space (TSA_SPACE_ADAPTIVE, firmware/src/adaptive.cpp). Why it refused to start, or
 * stopped: the field of a SET_SETPOINT / STREAM_SETPOINTS NAK (error STATE, block
 * TSA_NAK_BLOCK_ADAPTIVE) and tsa_msg_adaptive_t.check; texts: tsa_adaptive_check_text. */
#define TSA_ADAPTIVE_CHECK_OK 0
#define TSA_ADAPTIVE_CHECK_NO_LENGTH 1     /* no length sample within sensor_timeout_ms */
#define TSA_ADAPTIVE_CHECK_NO_FORCE 2      /* no HX711 sample within sensor_timeout_ms */
#define TSA_ADAPTIVE_CHECK_LENGTH_LOST 3   /* the length sensor stopped answering while running: braked */
#define TSA_ADAPTIVE_CHECK_FORCE_LOST 4    /* the HX711 stopped answering while running: braked */
#define TSA_ADAPTIVE_CHECK_CONFIG 5        /* the block and the channel give no valid configuration */
#define TSA_ADAPTIVE_CHECK_DOMAIN 6        /* desired length outside (0, L0), or the models left their domain */
#define TSA_ADAPTIVE_CHECK_FAULTED 7       /* a stop is latched: CLEAR_FAULTS first */
#define TSA_ADAPTIVE_CHECK_MEMORY 8        /* a TCS model holds the memory the adaptive state borrows */
#define TSA_NAK_BLOCK_ADAPTIVE 0xFD
const char *tsa_adaptive_check_text(uint8_t check);
/* The bending space's outer loop on the IMU (firmware/include/bend_loop.h, parameter block
 * TSA_PARAM_BLOCK_BEND): tsa_msg_bend_loop_t.state bits, and the field of the NAK (error STATE,
 * block TSA_NAK_BLOCK_BEND_LOOP) refusing a bending setpoint while a fault is latched. */
#define TSA_BEND_LOOP_ENABLED 0x01      /* the block's enabled is 1 */
#define TSA_BEND_LOOP_ACTIVE 0x02       /* it runs: channels 0-2 in the bend space and driving */
#define TSA_BEND_LOOP_INTEGRATING 0x04  /* the last report was integrated (the motors had arrived) */
#define TSA_BEND_LOOP_SATURATED 0x08    /* the correction is at limit_deg or the target at beta = pi/3 */
#define TSA_BEND_LOOP_FAULT_STALE 0x10  /* latched: no IMU report for stale_ms while the loop ran */
#define TSA_BEND_LOOP_FAULT_ABSENT 0x20 /* latched: the loop ran with the IMU off (TSA_SENSOR_IMU clear) */
#define TSA_BEND_LOOP_FAULTS (TSA_BEND_LOOP_FAULT_STALE | TSA_BEND_LOOP_FAULT_ABSENT)
#define TSA_NAK_BLOCK_BEND_LOOP 0xFC
/* tsa_msg_adaptive_t.state */
#define TSA_ADAPTIVE_IDLE 0      /* no desired length yet (or cleared): the channel holds its turns */
#define TSA_ADAPTIVE_RUNNING 1
#define TSA_ADAPTIVE_STOPPED 2   /* latched (check says why): braked until CLEAR_FAULTS */

/* Setpoint mode per channel. */
#define TSA_SP_MODE_HOLD 0
#define TSA_SP_MODE_STREAM 1

typedef struct {
    uint8_t cmd_type;   /* type of the command acknowledged */
    uint8_t reserved;
    uint16_t free_slots; /* free 8-byte slots in the setpoint ring after this command */
    uint32_t tick;       /* device tick counter when the command executed */
    uint16_t next_row;   /* running index (mod 65536) of the next row STREAM_SETPOINTS appends */
    uint16_t reserved2;
} tsa_msg_ack_t;

typedef struct {
    uint8_t cmd_type;   /* type of the command refused */
    uint8_t error;      /* tsa_status_t */
    uint8_t field;      /* parameter field index (tsa/params.h), or TSA_NO_FIELD */
    uint8_t block;      /* parameter block id, or TSA_NO_FIELD */
    uint16_t next_row;  /* as in the ACK: the row a STREAM_SETPOINTS must start at */
    uint16_t free_slots; /* free 8-byte slots in the setpoint ring */
} tsa_msg_nak_t;

typedef struct {
    uint32_t build_id;        /* build identifier (seconds since epoch of the build, or 0) */
    uint16_t protocol_version;
    uint16_t boot_counter;    /* incremented in EEPROM at every boot */
    uint8_t reset_cause;      /* TSA_RESET_* bits */
    uint8_t param_source;     /* TSA_PARAM_SOURCE_* */
    uint8_t num_channels;
    uint8_t max_payload;
    uint16_t stream_capacity; /* 8-byte slots in the setpoint ring (TSA_STREAM_NARROW_MAX_DELTA) */
    uint8_t link_window;
    uint8_t reply_cache;      /* replies kept for re-sends (TSA_LINK_REPLY_CACHE) */
} tsa_msg_hello_t;

typedef tsa_msg_hello_t tsa_msg_boot_t;

typedef struct {
    uint32_t tick;
    uint32_t frames_ok;
    uint32_t crc_errors;
    uint32_t length_errors;
    uint32_t truncated;
    uint32_t rx_overruns;       /* bytes lost because the receive ring was full or the UART overran */
    uint32_t duplicates;        /* repeated sequence numbers re-acknowledged */
    uint32_t underruns;         /* ticks a streamed channel found the ring empty */
    float measured_turns[4];
    float setpoint_turns[4];
    uint16_t boot_counter;
    uint16_t stream_free;
    uint16_t faults[4];         /* TSA_FAULT_* per channel (16 bits: DRIVER is bit 8) */
    uint8_t mode;               /* TSA_SP_MODE_* of channel c in bits 2c+1..2c (TSA_DRIVE_BITS each) */
    uint8_t drive;              /* TSA_DRIVE_* of channel c in bits 2c+1..2c: running, holding on its own, braked, coasting */
    uint8_t reserved_status[2];
    uint8_t reset_cause;
    uint8_t param_source;
    uint8_t eeprom_busy;        /* a SAVE_PARAMS is being written */
    uint8_t lease_ok;
    uint16_t stream_next_row;   /* running index of the next row STREAM_SETPOINTS appends */
    uint16_t stream_rows;       /* rows queued in the ring (stream_free counts slots) */
    uint32_t commands_executed; /* commands run since boot (not re-sends, not PING, not malformed) */
    uint32_t stale_frames;      /* copies of commands already run, their reply gone: dropped unanswered */
} tsa_msg_status_t;

typedef struct {
    uint8_t block;   /* TSA_PARAM_BLOCK_* (tsa/params.h) */
    uint8_t channel; /* 0..TSA_NUM_CHANNELS-1 for channel blocks, 0 for the global block */
    uint8_t len;     /* bytes of data used: must equal the block's size */
    uint8_t reserved;
    uint8_t data[88]; /* TSA_PARAM_MAX_BYTES */
} tsa_msg_set_params_t;

typedef tsa_msg_set_params_t tsa_msg_params_t;

typedef struct {
    uint8_t block;
    uint8_t channel;
} tsa_msg_get_params_t;

typedef struct {
    uint16_t abort_after_bytes; /* test hook: 0 = normal; N = reset by watchdog after N bytes */
} tsa_msg_save_params_t;

typedef struct {
    float value[4];    /* per channel, in the channel's setpoint space */
    uint8_t mask;      /* bit c: channel c takes value[c] and switches to HOLD */
    uint8_t reserved[3];
} tsa_msg_set_setpoint_t;

typedef struct {
    uint8_t rows;      /* rows used, 1..TSA_STREAM_MAX_TICKS */
    uint8_t mask;      /* channels that switch to STREAM and take their column */
    uint16_t first_row; /* running index (mod 65536) of value[0]: must equal the device's next_row */
    float value[5][4]; /* [TSA_STREAM_MAX_TICKS][TSA_NUM_CHANNELS], channel's setpoint space */
} tsa_msg_stream_setpoints_t;

/* The compact stream of turns-space channels (protocol 5): the host converts turns to counts
 * (its counts_per_rev), the device stores the rows as they come (clamped to the soft limits).
 * 10 rows in 92 bytes where STREAM_SETPOINTS carries 5 in 84, and no float work on the device. */
typedef struct {
    uint8_t rows;      /* rows used, 1..TSA_STREAM_COUNTS_MAX_ROWS */
    uint8_t mask;      /* channels that switch to STREAM and take their column; all in TURNS space */
    uint16_t first_row; /* running index (mod 65536) of the first row: must equal the device's next_row */
    int32_t first[4];  /* the first row, encoder counts per channel */
    int16_t change[9][4]; /* [TSA_STREAM_COUNTS_MAX_ROWS - 1]: each further row minus the one before, counts */
} tsa_msg_stream_counts_t;

/* The compact stream of the arm's bending space (protocol 15): the (beta_d, alpha_d) of a row
 * only, 10 rows in 84 bytes where STREAM_SETPOINTS carries 5 with two unread columns a row. The
 * device turns each row into the three motors' turns as for STREAM_SETPOINTS in that space. */
typedef struct {
    float beta_rad;  /* bend beta_d, radians: clamped to [0, pi/3] (SP_CLAMPED) */
    float alpha_rad; /* direction alpha_d, radians: taken modulo 2 pi */
} tsa_stream_bend_row_t;

typedef struct {
    uint8_t rows;      /* rows used, 1..TSA_STREAM_BEND_MAX_ROWS */
    uint8_t mask;      /* the arm's channels 0-2 (0x07), all in TSA_SPACE_BEND; they switch to STREAM */
    uint16_t first_row; /* running index (mod 65536) of row[0]: must equal the device's next_row */
    tsa_stream_bend_row_t row[10]; /* [TSA_STREAM_BEND_MAX_ROWS] */
} tsa_msg_stream_bend_t;

typedef struct {
    uint8_t mask;      /* channels whose faults are cleared */
    uint8_t keep;      /* fault bits 0-7 left set (0: clear all): a host taking over after its lease
                        * expired clears LEASE and the flags but keeps LIMIT | STALL | ESTOP;
                        * DRIVER (bit 8) stays unless keep is 0 */
} tsa_msg_clear_faults_t;

typedef struct {
    uint16_t decimation; /* telemetry every N ticks; 0 = off */
} tsa_msg_set_telemetry_t;

typedef struct {
    uint8_t mask;
} tsa_msg_zero_encoders_t;

typedef struct {
    uint16_t offset;   /* byte offset into the staging area */
    uint8_t len;       /* bytes used, 1..TSA_MODEL_CHUNK_MAX_BYTES; offset + len <= staging size */
    uint8_t reserved;
    uint8_t data[80];  /* TSA_MODEL_CHUNK_MAX_BYTES */
} tsa_msg_model_chunk_t;

typedef struct {
    uint8_t kind;      /* TSA_MODEL_KIND_* */
    uint8_t channel;   /* the channel that uses the model (its setpoint space selects it) */
    uint16_t size;     /* staged bytes making up the model */
} tsa_msg_model_commit_t;

/* Telemetry, every `telemetry_decimation` ticks: what the tick computed, in its own integer
 * units, so the device copies it without conversion (1 kHz telemetry is CPU-bound on the AVR).
 * Positions in encoder counts: turns = counts / counts_per_rev of the channel's block (the host
 * converts; tsactl.device.telemetry). Link counters are in STATUS (32-bit). */
typedef struct {
    uint32_t tick;
    int32_t setpoint_counts[4];  /* the tick's setpoint after clamping, encoder counts */
    int32_t measured_counts[4];  /* encoder position, counts (32-bit: 25 rev x 2,500 > 2^16) */
    int16_t effort_mv[4];        /* applied effort, signed millivolts */
    uint8_t faults[4];           /* TSA_FAULT_* bits 0-7 (STATUS has all of them) */
    /* Sampled in the telemetry tick, compact (hundredths in 16 bits); full precision and more
     * in MODELS (GET_MODELS). */
    int16_t sensor_adc0_centi;   /* ADC0 through its transfer function, 0.01 output units (deg) */
    uint16_t length_centi_mm;    /* SPS-L225-HALS through the ADS1115, 0.01 mm */
    int16_t hyst_desired_centi;  /* hysteretic channel: desired output, 0.01 units */
    int16_t hyst_predicted_centi; /* the model's (cached) output for its state, 0.01 units */
    /* The arm's IMU (BNO080 rotation vector, firmware/src/imu.cpp), 0.01 deg, TSA_TELEMETRY_NONE
     * before the first report: Tait-Bryan roll (x), pitch (y), yaw (z) of the tip frame (the
     * host derives the bend and its direction from them: tsactl.device.telemetry; MODELS has the
     * device's own). */
    int16_t imu_roll_centideg;
    int16_t imu_pitch_centideg;
    int16_t imu_yaw_centideg;
    /* The arm's three FSR-404 dividers (ADC1..ADC3): their raw 10-bit codes, FSR k in bits
     * 10k..10k+9 of this little-endian word, bit 31 set when there is no reading (FSRs off, or no
     * conversion yet). The host turns them into forces through the divider and the FSR curve
     * (tsactl.device.telemetry.fsr_force_n; the same as MODELS fsr_force_n): the line has no room
     * for three converted values at 1 kHz. */
    uint8_t fsr_codes[4];
    uint8_t imu_age_ms;          /* age of that report's sample, ms (255: 255 or more, or none) */
    uint8_t drive;               /* TSA_DRIVE_* of channel c in bits 2c+1..2c (TSA_DRIVE_BITS each) */
} tsa_msg_telemetry_t;

/* TELEMETRY's optional tail, after tsa_msg_telemetry_t when the global block's telemetry_current
 * is set: the G2 channels' filtered motor current (the same as MODELS current_ma), mA,
 * TSA_TELEMETRY_NONE for a channel without a G2 or before its first usable sample. The frame is
 * then 76 bytes: 85 % of 1 Mbaud at 1 kHz, so 1 kHz telemetry needs decimation 2 with it
 * (tsa_params_telemetry_fits). */
typedef struct {
    int16_t current_ma[4];
} tsa_msg_telemetry_current_t;
#define TSA_TELEMETRY_CURRENT_BYTES 8 /* sizeof(tsa_msg_telemetry_current_t), for texts */

typedef struct {
    float sensor_adc0;         /* ADC0 in output units (finger: deg); NaN when off */
    float length_mm;           /* SPS-L225-HALS through the ADS1115, mm; NaN when off or absent */
    float hyst_desired;        /* hysteretic channel: desired output (NaN: none) */
    float hyst_predicted;      /* the model's output for the state (cached) */
    float hyst_input_turns;    /* the last measured turns fed to the model state (NaN: no model) */
    float tcs_desired_m;       /* TCS channel: desired contraction, m (NaN: none) */
    uint16_t adc0_code;        /* raw ADC0 conversion, 0..1023 */
    int16_t ads_code;          /* raw ADS1115 conversion register */
    uint16_t ads_samples;      /* ADS1115 conversions read (wrapping): the sample rate */
    uint16_t ads_errors;       /* failed TWI transactions (wrapping) */
    uint8_t hyst_channel;      /* channel using the Preisach model, or TSA_NO_FIELD */
    uint8_t tcs_channel;       /* channel using the TCS table, or TSA_NO_FIELD */
    uint8_t hyst_levels;       /* L of the active Preisach model (0: none) */
    uint8_t tcs_points;        /* breakpoints of the active TCS table (0: none) */
    uint32_t hyst_feeds;       /* state updates since the model was committed */
    /* The arm's FSR-404s (TSA_SENSOR_FSR; NaN when off): divider volts and force through the
     * inverse divider and FSR curve (docs/firmware.md), and the raw ADC1..ADC3 codes. */
    float fsr_volts[3];
    float fsr_force_n[3];
    uint16_t fsr_code[3];
    /* The arm's IMU driver (firmware/src/imu.cpp): its TSA_IMU_* bits and the BNO080 product ID
     * part number (10003608; 0: not identified or absent). */
    uint8_t imu_state;
    uint8_t reserved_imu;
    uint32_t imu_part_number;
    /* The device's bend beta and direction alpha from the tip's z axis, 0.01 deg (TSA_TELEMETRY_NONE
     * before the first report). */
    int16_t imu_bend_centideg;
    int16_t imu_direction_centideg;
    int16_t current_ma[4];     /* filtered motor current per G2 channel, mA (TSA_TELEMETRY_NONE: DRV8871) */
    uint16_t cs_offset_code_q4[4]; /* G2 CS zero-current level, ADC codes x 16 (tracked while braking) */
} tsa_msg_models_t;

/* GET_ADAPTIVE: the estimates and the controller of the adaptive channel. */
typedef struct {
    float psi2[4];             /* stage-2 estimates [RJ/Kt, Rb/Kt, R KL/Kt, R KL^2/(Kt Kw)] */
    float alpha[6];            /* MRAC parameters [a1, a2, a3, C0, a4, a5] */
    float fz_over_kl;          /* stage-1 load ratio */
    float length_m;            /* last length sample (NaN: none) */
    float force_N;             /* last HX711 sample through its scale (NaN: none) */
    float desired_m;           /* desired length Xd */
    float theta_m_rad;         /* reference model output */
    float volts;               /* applied voltage */
    uint32_t updates;          /* estimator updates since the mode started */
    uint32_t cycles_sum;       /* the adaptive part of the ticks since the last GET_ADAPTIVE, in timer-1 counts (8 CPU cycles) */
    uint16_t cycles_count;     /* ticks in that sum */
    uint16_t cycles_max;       /* the longest since the last GET_ADAPTIVE, timer-1 counts (8 CPU cycles) */
    int32_t hx711_code;        /* last raw HX711 conversion */
    uint16_t hx711_samples;    /* HX711 reads (wrapping) */
    uint8_t channel;           /* the channel in the adaptive space, or TSA_NO_FIELD */
    uint8_t controller;        /* TSA_ADAPTIVE_MRAC / _PC / _PCFF */
    uint8_t state;             /* TSA_ADAPTIVE_IDLE / _RUNNING / _STOPPED */
    uint8_t check;             /* TSA_ADAPTIVE_CHECK_*: why it stopped (or OK) */
    uint8_t reserved[2];
    float err_mean_m;          /* mean |X - Xd| (length sensor) over the running ticks since the last GET_ADAPTIVE */
    float err_max_m;           /* the largest (NaN: no running tick) */
} tsa_msg_adaptive_t;

/* GET_BEND_LOOP: the bending space's IMU loop (firmware/src/bend_loop.cpp). The correction is the
 * bend-plane vector added to the desired beta_d (cos alpha_d, sin alpha_d), 0.01 deg. */
typedef struct {
    int16_t correction_centideg[2]; /* x, y of the correction applied now (integral + proportional) */
    int16_t error_centideg[2];      /* x, y of the last desired minus measured bend */
    uint16_t updates;               /* IMU reports the loop used (wrapping) */
    uint8_t state;                  /* TSA_BEND_LOOP_* bits */
    uint8_t reserved;
} tsa_msg_bend_loop_t;

typedef struct {
    uint32_t tick;
    uint32_t tick_cycles_sum;   /* CPU cycles spent in control ticks since the last GET_DIAG */
    uint32_t tick_count;        /* ticks in that sum */
    uint32_t loop_count;        /* main loop passes since boot */
    uint32_t tick_cycles_max;   /* longest control tick since the last GET_DIAG */
    uint32_t tick_period_cycles; /* CPU cycles of one tick period (640,000 at 40 ms) */
    uint16_t stack_free_min;    /* bytes of painted stack never touched (high-water mark) */
    uint16_t tick_overruns;     /* ticks lost: a second period ended while a tick still ran (one late tick runs right after) */
    uint32_t encoder_errors[4]; /* impossible quadrature transitions per channel */
    uint16_t ram_static;        /* bytes of .data + .bss */
    uint16_t rx_ring_max;       /* receive ring high-water mark, bytes */
    uint32_t sleep_cycles;      /* CPU cycles the main loop slept since the last GET_DIAG */
    uint32_t telemetry_dropped; /* telemetry frames not sent because the line was full (since boot) */
    uint16_t loop_gap_max_ticks; /* most ticks between two main-loop passes (watchdog feeds) since the last GET_DIAG */
    uint16_t reserved;
} tsa_msg_diag_t;

#ifdef __cplusplus
}
#endif

#endif /* TSA_MESSAGES_H */
