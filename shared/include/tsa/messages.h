/* Message types and payload layouts of the link (frames: tsa/frame.h). Declared once, here:
 * the firmware includes this header and the host reads it through cffi (tsactl.protocol).
 *
 * Naming convention the host relies on: message TSA_MSG_ID_<NAME> carries the payload struct
 * tsa_msg_<name>_t (lower case). A message without such a struct has an empty payload.
 * Host->device commands have IDs below 0x80, device->host messages 0x80 and above.
 * Every command is answered by exactly one frame with the command's SEQ: either its reply type
 * (TSA_MSG_ID_ACK unless noted) or TSA_MSG_ID_NAK. Telemetry and BOOT frames carry the device's
 * own telemetry sequence counter instead.
 *
 * Layout rules: natural alignment (every field offset a multiple of its size), explicit
 * padding, little-endian, sizes checked by _Static_assert in src/messages.c. Array lengths are
 * literals (cffi needs them) equal to the named constants, checked there too. */
#ifndef TSA_MESSAGES_H
#define TSA_MESSAGES_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define TSA_PROTOCOL_VERSION 6 /* 2: stream row index (first_row / next_row), reply cache 7;
                                * 3: STATUS commands_executed, stale_frames;
                                * 4: telemetry in counts, 56 bytes, link counters only in STATUS;
                                * 5: the setpoint ring counts 8-byte slots (a row takes 1 or 2:
                                *    TSA_STREAM_NARROW_MAX_DELTA), STATUS stream_rows;
                                * 6: frames end in a CRC-32 (tsa/frame.h), not a CRC-16 */
#define TSA_NUM_CHANNELS 4
#define TSA_STREAM_MAX_TICKS 5   /* setpoint rows per STREAM_SETPOINTS frame */
/* The setpoint ring holds 8-byte slots. A row takes one ("narrow": per channel the change in
 * counts from the row before, int16) when it and the row appended before it hold counts in every
 * column (turns-space channels and columns outside the mask) and no column changes by more than
 * this many counts; otherwise two (four int32: counts, or the float bits of a model-space value).
 * HELLO stream_capacity, ACK / NAK free_slots and STATUS stream_free count slots. */
#define TSA_STREAM_NARROW_MAX_DELTA 32767
#define TSA_STREAM_COUNTS_MAX_ROWS 10 /* rows per STREAM_COUNTS frame */
#define TSA_PARAM_MAX_BYTES 88   /* largest parameter block carried by SET_PARAMS / PARAMS */
#define TSA_LINK_WINDOW 4        /* commands the host may have in flight without a reply */
#define TSA_LINK_REPLY_CACHE 7   /* replies the device keeps for re-sends: 2 W - 1 makes W exactly-once */
#define TSA_LINK_EXECUTED_LOG 16 /* commands the device remembers as run (SEQ, frame CRC): a later copy is not run again */
#define TSA_NO_FIELD 0xFF        /* nak.field when the error names no parameter field */

/* ---- host -> device ---- */
#define TSA_MSG_ID_PING 0x01            /* -> HELLO */
#define TSA_MSG_ID_GET_STATUS 0x02      /* -> STATUS */
#define TSA_MSG_ID_SET_PARAMS 0x03      /* -> ACK, or NAK naming the field */
#define TSA_MSG_ID_GET_PARAMS 0x04      /* -> PARAMS */
#define TSA_MSG_ID_SAVE_PARAMS 0x05     /* -> ACK when the save is queued; STATUS.eeprom_busy */
#define TSA_MSG_ID_LOAD_DEFAULTS 0x06   /* -> ACK; all blocks back to defaults (not saved) */
#define TSA_MSG_ID_SET_SETPOINT 0x07    /* -> ACK; channels in mask hold the given setpoint */
#define TSA_MSG_ID_STREAM_SETPOINTS 0x08 /* -> ACK (free_slots, next_row); rows appended when first_row
                                          * is the next row; all rows already appended: ACK again;
                                          * a gap: NAK TSA_ERR_SEQUENCE naming next_row */
#define TSA_MSG_ID_CLEAR_FAULTS 0x09    /* -> ACK */
#define TSA_MSG_ID_ESTOP 0x0A           /* -> ACK; all channels coast, ESTOP fault latched */
#define TSA_MSG_ID_SET_TELEMETRY 0x0B   /* -> ACK */
#define TSA_MSG_ID_GET_DIAG 0x0C        /* -> DIAG */
#define TSA_MSG_ID_ZERO_ENCODERS 0x0D   /* -> ACK; channels in mask read 0 turns here */
#define TSA_MSG_ID_WATCHDOG_TEST 0x0E   /* -> ACK, then the device stops feeding the watchdog */
#define TSA_MSG_ID_MODEL_CHUNK 0x0F     /* -> ACK; bytes into the model staging area (docs/protocol.md) */
#define TSA_MSG_ID_MODEL_COMMIT 0x10    /* -> ACK, or NAK (error, field = TSA_MODEL_CHECK_*); old model kept on NAK */
#define TSA_MSG_ID_GET_MODELS 0x11      /* -> MODELS: sensors and model spaces in full precision */
#define TSA_MSG_ID_STREAM_COUNTS 0x12   /* -> ACK (free_slots, next_row); STREAM_SETPOINTS for turns-space
                                         * channels in encoder counts, 10 rows a frame: same row index rules */

/* ---- device -> host ---- */
#define TSA_MSG_ID_ACK 0x80
#define TSA_MSG_ID_NAK 0x81
#define TSA_MSG_ID_HELLO 0x82
#define TSA_MSG_ID_STATUS 0x83
#define TSA_MSG_ID_PARAMS 0x84
#define TSA_MSG_ID_TELEMETRY 0x85
#define TSA_MSG_ID_DIAG 0x86
#define TSA_MSG_ID_BOOT 0x87           /* unsolicited, once after every reset; hello layout */
#define TSA_MSG_ID_MODELS 0x88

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

/* Channel fault bits (latched until CLEAR_FAULTS, except SP_CLAMPED, UNDERRUN and ENCODER which
 * are flags: they also stay set until cleared, but do not stop the channel). */
#define TSA_FAULT_SP_CLAMPED 0x01   /* a setpoint beyond the soft limits was clamped */
#define TSA_FAULT_UNDERRUN 0x02     /* the streamed trajectory ran dry: holding last setpoint */
#define TSA_FAULT_LIMIT 0x04        /* measured position beyond a soft limit: channel stopped */
#define TSA_FAULT_STALL 0x08        /* saturated effort without movement: channel stopped */
#define TSA_FAULT_LEASE 0x10        /* host lease expired: all channels coast */
#define TSA_FAULT_ESTOP 0x20        /* e-stop command: all channels coast */
#define TSA_FAULT_ENCODER 0x40      /* an impossible quadrature transition (lost count): flag */
#define TSA_FAULT_STOPPING 0x3C     /* LIMIT | STALL | LEASE | ESTOP: output off */
#define TSA_FAULT_MODEL 0x80        /* model space: no model, or the request was outside it
                                     * (TCS lookup range): holding the last turns target; flag */

/* Model upload (MODEL_CHUNK / MODEL_COMMIT). One staging area is shared by both kinds; the
 * device holds one Preisach model (one hysteretic channel) and one TCS lookup table (one TCS
 * channel). Staged bytes: a Preisach model is the first 16 + 4 L (L + 1) / 2 bytes of a
 * tsa_preisach_params_t (header and the used densities); a TCS table is a whole tsa_coil_lut_t. */
#define TSA_MODEL_KIND_PREISACH 1
#define TSA_MODEL_KIND_TCS_LUT 2
#define TSA_MODEL_STAGING_BYTES 1176     /* = sizeof(tsa_coil_lut_t) */
#define TSA_MODEL_PREISACH_MAX_LEVELS 15 /* device maximum L: params + table fit the staging area */
#define TSA_MODEL_CHUNK_MAX_BYTES 80
/* What a MODEL_COMMIT NAK's field names: */
#define TSA_MODEL_CHECK_KIND 0      /* unknown kind (error RANGE) */
#define TSA_MODEL_CHECK_CHANNEL 1   /* channel out of range (error RANGE) */
#define TSA_MODEL_CHECK_SIZE 2      /* size differs from the kind's size / L above the maximum (SIZE) */
#define TSA_MODEL_CHECK_STAGED 3    /* fewer bytes staged than size since the last commit (STATE) */
#define TSA_MODEL_CHECK_CONTENT 4   /* the model's own validation failed (its status: NAN, PARAM, FORMAT...) */
#define TSA_MODEL_CHECK_STREAMING 5 /* MODEL_CHUNK NAK (error STATE): stream rows are queued, and the staging
                                     * area is the stream ring's memory; send again once the ring drained */
/* STREAM_SETPOINTS NAK field (error STATE): a model upload is staged but not committed (the ring's
 * memory holds it); MODEL_COMMIT it, or PING (a new session) to discard it. */
#define TSA_FIELD_MODEL_STAGED 0xFE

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
    uint8_t faults[4];          /* TSA_FAULT_* per channel */
    uint8_t mode[4];            /* TSA_SP_MODE_* per channel */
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

typedef struct {
    uint8_t mask;      /* channels whose faults are cleared (lease/estop clear globally) */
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
 * converts; tsactl.telemetry). Link counters are in STATUS (32-bit). */
typedef struct {
    uint32_t tick;
    int32_t setpoint_counts[4];  /* the tick's setpoint after clamping, encoder counts */
    int32_t measured_counts[4];  /* encoder position, counts (32-bit: 25 rev x 2,500 > 2^16) */
    int16_t effort_mv[4];        /* applied effort, signed millivolts */
    uint8_t faults[4];
    /* Sampled in the telemetry tick, compact (hundredths in 16 bits); full precision and more
     * in MODELS (GET_MODELS). */
    int16_t sensor_adc0_centi;   /* ADC0 through its transfer function, 0.01 output units (deg) */
    uint16_t length_centi_mm;    /* SPS-L225-HALS through the ADS1115, 0.01 mm */
    int16_t hyst_desired_centi;  /* hysteretic channel: desired output, 0.01 units */
    int16_t hyst_predicted_centi; /* the model's (cached) output for its state, 0.01 units */
} tsa_msg_telemetry_t;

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
} tsa_msg_models_t;

typedef struct {
    uint32_t tick;
    uint32_t tick_cycles_sum;   /* CPU cycles spent in control ticks since the last GET_DIAG */
    uint32_t tick_count;        /* ticks in that sum */
    uint32_t loop_count;        /* main loop passes since boot */
    uint16_t tick_cycles_max;   /* longest control tick since the last GET_DIAG */
    uint16_t stack_free_min;    /* bytes of painted stack never touched (high-water mark) */
    uint16_t tick_period_cycles;
    uint16_t tick_overruns;     /* ticks lost: a second period ended while a tick still ran (one late tick runs right after) */
    uint32_t encoder_errors[4]; /* impossible quadrature transitions per channel */
    uint16_t ram_static;        /* bytes of .data + .bss */
    uint16_t rx_ring_max;       /* receive ring high-water mark, bytes */
    uint32_t sleep_cycles;      /* CPU cycles the main loop slept since the last GET_DIAG */
    uint32_t telemetry_dropped; /* telemetry frames not sent because the line was full (since boot) */
} tsa_msg_diag_t;

#ifdef __cplusplus
}
#endif

#endif /* TSA_MESSAGES_H */
