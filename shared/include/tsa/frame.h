/* Link frames: encoder and a streaming byte-at-a-time decoder (same code on device and host).
 *
 * Wire layout (all multi-byte values little-endian):
 *   SYNC0 0xA5 | SYNC1 0x5A | LEN (payload bytes, 0..TSA_FRAME_MAX_PAYLOAD) | SEQ | TYPE |
 *   PAYLOAD[LEN] | CRC32 (4 bytes, least significant first)
 * The CRC (tsa/crc32.h, IEEE as zlib.crc32) covers LEN, SEQ, TYPE and PAYLOAD. Why 32 bits: at
 * 1 % byte faults (drop, flip, duplicate) about half the frames arrive damaged, and CRC-16 let
 * one damaged frame in ~65,000 through (a command with a wrong value, run as new).
 *
 * The decoder keeps the raw bytes of the frame in progress. After any error (LEN too large,
 * CRC mismatch, truncation reported by tsa_frame_decoder_timeout) it rescans those bytes for the
 * next SYNC0 after the failed frame's first byte, so a valid frame that followed a truncated
 * one is still found. */
#ifndef TSA_FRAME_H
#define TSA_FRAME_H

#include <stddef.h>
#include <stdint.h>
#include "tsa/status.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TSA_FRAME_SYNC0 0xA5
#define TSA_FRAME_SYNC1 0x5A
#define TSA_FRAME_MAX_PAYLOAD 96
#define TSA_FRAME_HEADER_BYTES 5
#define TSA_FRAME_CRC_BYTES 4
#define TSA_FRAME_OVERHEAD 9
#define TSA_FRAME_MAX_BYTES 105 /* TSA_FRAME_MAX_PAYLOAD + TSA_FRAME_OVERHEAD */

/* One decoded frame. */
typedef struct {
    uint8_t seq;
    uint8_t type;
    uint8_t len;
    uint8_t payload[96]; /* TSA_FRAME_MAX_PAYLOAD */
    uint32_t crc;        /* the frame's CRC-32 (over LEN, SEQ, TYPE, PAYLOAD) */
} tsa_frame_t;

/* Decoder counters: every byte that arrives ends up in exactly one frame or in bytes_skipped. */
typedef struct {
    uint32_t frames_ok;
    uint32_t crc_errors;    /* complete frames whose CRC did not match */
    uint32_t length_errors; /* LEN byte above TSA_FRAME_MAX_PAYLOAD */
    uint32_t truncated;     /* frames cut short (reported by tsa_frame_decoder_timeout) */
    uint32_t bytes_skipped; /* bytes dropped while hunting for SYNC0 */
} tsa_frame_stats_t;

typedef struct {
    uint8_t buf[105]; /* TSA_FRAME_MAX_BYTES: raw bytes from SYNC0 on */
    uint8_t n;        /* bytes held in buf */
    uint8_t scan;     /* bytes of buf already parsed */
    uint8_t held;     /* 1: a complete frame waits at buf[0] (the _held calls) until the next call */
    uint8_t pad;
    tsa_frame_stats_t stats;
} tsa_frame_decoder_t;

/* Encode a frame into out[out_cap]; *out_len receives the byte count (len + TSA_FRAME_OVERHEAD).
 * TSA_ERR_SIZE if len > TSA_FRAME_MAX_PAYLOAD or out_cap is too small. */
tsa_status_t tsa_frame_encode(uint8_t seq, uint8_t type, const uint8_t *payload, size_t len,
                              uint8_t *out, size_t out_cap, size_t *out_len);

/* Write a frame's CRC-32 into out[0..3], least significant byte first (for writers that lay
 * the frame out themselves, as the firmware's TX ring does). */
void tsa_frame_put_crc(uint8_t *out, uint32_t crc);

tsa_status_t tsa_frame_decoder_init(tsa_frame_decoder_t *dec);

/* Feed one byte, then parse as tsa_frame_decoder_poll does. */
tsa_status_t tsa_frame_decoder_push(tsa_frame_decoder_t *dec, uint8_t byte, tsa_frame_t *out, int *ready);

/* Feed up to len bytes; stops right after a frame completes. *consumed = bytes taken from data
 * (the rest is for the next call), *ready = 1 with *out filled when a frame completed. Same
 * result as pushing the bytes one by one, but payload bytes are copied in bulk (the cheap path
 * for a receiver that has a buffer of bytes). Call tsa_frame_decoder_poll afterwards as after push. */
tsa_status_t tsa_frame_decoder_feed(tsa_frame_decoder_t *dec, const uint8_t *data, size_t len, size_t *consumed,
                                    tsa_frame_t *out, int *ready);

/* Parse bytes already held (left over after a resynchronisation or after the previous frame).
 * *ready = 1 and *out filled when a complete valid frame was found; call again until *ready is 0,
 * because one pushed byte can complete more than one held frame. */
tsa_status_t tsa_frame_decoder_poll(tsa_frame_decoder_t *dec, tsa_frame_t *out, int *ready);

/* In place, for a receiver short of RAM: as feed and poll, but a complete frame stays where it
 * was decoded, at the start of dec->buf (LEN buf[2], SEQ buf[3], TYPE buf[4], the payload from
 * buf + TSA_FRAME_HEADER_BYTES, then the CRC), instead of a copy into a tsa_frame_t. It is held
 * until tsa_frame_decoder_release or the next feed, push, poll or timeout call, which drop it
 * first; the bytes held after it stay for the next poll. */
tsa_status_t tsa_frame_decoder_feed_held(tsa_frame_decoder_t *dec, const uint8_t *data, size_t len,
                                         size_t *consumed, int *ready);
tsa_status_t tsa_frame_decoder_poll_held(tsa_frame_decoder_t *dec, int *ready);
tsa_status_t tsa_frame_decoder_release(tsa_frame_decoder_t *dec);

/* The line went quiet mid-frame: count the held partial frame as truncated and rescan it.
 * Harmless when nothing is held. Call tsa_frame_decoder_poll afterwards. */
tsa_status_t tsa_frame_decoder_timeout(tsa_frame_decoder_t *dec);

/* Bytes of a partial frame currently held (0 when idle between frames; a held complete frame
 * does not count). */
uint8_t tsa_frame_decoder_pending(const tsa_frame_decoder_t *dec);

/* How many more bytes could complete the frame in progress (0: held bytes are still unparsed,
 * call tsa_frame_decoder_poll). Lets a receiver sleep until that many bytes have arrived. */
uint8_t tsa_frame_decoder_needed(const tsa_frame_decoder_t *dec);

#ifdef __cplusplus
}
#endif

#endif /* TSA_FRAME_H */
