/* Compile-time checks that the wire structs have the same layout on the AVR and the host. */
#include "tsa/messages.h"

#include <stddef.h>

#include "tsa/frame.h"

#define TSA_CHECK_SIZE(type, size) _Static_assert(sizeof(type) == (size), #type " size")
#define TSA_CHECK_FITS(type) _Static_assert(sizeof(type) <= TSA_FRAME_MAX_PAYLOAD, #type " fits a frame")

TSA_CHECK_SIZE(tsa_msg_ack_t, 12);
TSA_CHECK_SIZE(tsa_msg_nak_t, 8);
TSA_CHECK_SIZE(tsa_msg_hello_t, 16);
TSA_CHECK_SIZE(tsa_msg_status_t, 92);
TSA_CHECK_SIZE(tsa_msg_set_params_t, 4 + TSA_PARAM_MAX_BYTES);
TSA_CHECK_SIZE(tsa_msg_get_params_t, 2);
TSA_CHECK_SIZE(tsa_msg_save_params_t, 2);
TSA_CHECK_SIZE(tsa_msg_set_setpoint_t, 20);
TSA_CHECK_SIZE(tsa_msg_stream_setpoints_t, 4 + 4 * TSA_STREAM_MAX_TICKS * TSA_NUM_CHANNELS);
TSA_CHECK_SIZE(tsa_msg_stream_counts_t, 4 + 16 + 8 * (TSA_STREAM_COUNTS_MAX_ROWS - 1));
TSA_CHECK_FITS(tsa_msg_stream_counts_t);
_Static_assert(sizeof(((tsa_msg_stream_counts_t *)0)->change) ==
                   2 * TSA_NUM_CHANNELS * (TSA_STREAM_COUNTS_MAX_ROWS - 1), "stream counts rows");
TSA_CHECK_SIZE(tsa_msg_clear_faults_t, 1);
TSA_CHECK_SIZE(tsa_msg_set_telemetry_t, 2);
TSA_CHECK_SIZE(tsa_msg_zero_encoders_t, 1);
TSA_CHECK_SIZE(tsa_msg_telemetry_t, 56);
TSA_CHECK_SIZE(tsa_msg_models_t, 40);
TSA_CHECK_SIZE(tsa_msg_model_chunk_t, 4 + TSA_MODEL_CHUNK_MAX_BYTES);
TSA_CHECK_SIZE(tsa_msg_model_commit_t, 4);
TSA_CHECK_FITS(tsa_msg_model_chunk_t);
TSA_CHECK_FITS(tsa_msg_telemetry_t);
_Static_assert(sizeof(((tsa_msg_model_chunk_t *)0)->data) == TSA_MODEL_CHUNK_MAX_BYTES, "chunk data");
_Static_assert(offsetof(tsa_msg_telemetry_t, sensor_adc0_centi) % 2 == 0, "telemetry alignment");
TSA_CHECK_SIZE(tsa_msg_diag_t, 52);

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
_Static_assert(TSA_LINK_WINDOW >= 1 && TSA_LINK_WINDOW <= 8, "link window");
_Static_assert(TSA_LINK_REPLY_CACHE >= 2 * TSA_LINK_WINDOW - 1, "reply cache: exactly-once needs 2 W - 1");
_Static_assert(TSA_LINK_EXECUTED_LOG >= TSA_LINK_REPLY_CACHE && TSA_LINK_EXECUTED_LOG <= 255, "executed log");
