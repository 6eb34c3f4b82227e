#include "tsa/frame.h"

#include <string.h>

#include "tsa/crc32.h"
#include "port/inline.h"

_Static_assert(TSA_FRAME_MAX_BYTES == TSA_FRAME_MAX_PAYLOAD + TSA_FRAME_OVERHEAD, "frame size");
_Static_assert(TSA_FRAME_OVERHEAD == TSA_FRAME_HEADER_BYTES + TSA_FRAME_CRC_BYTES, "overhead");
_Static_assert(sizeof(((tsa_frame_t *)0)->payload) == TSA_FRAME_MAX_PAYLOAD, "payload size");
_Static_assert(sizeof(((tsa_frame_decoder_t *)0)->buf) == TSA_FRAME_MAX_BYTES, "buffer size");
_Static_assert(TSA_FRAME_MAX_BYTES < 256, "n and scan are 8-bit");

tsa_status_t tsa_frame_encode(uint8_t seq, uint8_t type, const uint8_t *payload, size_t len,
                              uint8_t *out, size_t out_cap, size_t *out_len)
{
    uint32_t crc;
    if (out == NULL || out_len == NULL || (payload == NULL && len > 0)) {
        return TSA_ERR_NULL;
    }
    if (len > TSA_FRAME_MAX_PAYLOAD || out_cap < len + TSA_FRAME_OVERHEAD) {
        return TSA_ERR_SIZE;
    }
    out[0] = TSA_FRAME_SYNC0;
    out[1] = TSA_FRAME_SYNC1;
    out[2] = (uint8_t)len;
    out[3] = seq;
    out[4] = type;
    if (len > 0) {
        memmove(out + TSA_FRAME_HEADER_BYTES, payload, len);
    }
    crc = tsa_crc32(0, out + 2, len + 3);
    tsa_frame_put_crc(out + TSA_FRAME_HEADER_BYTES + len, crc);
    *out_len = len + TSA_FRAME_OVERHEAD;
    return TSA_OK;
}

void tsa_frame_put_crc(uint8_t *out, uint32_t crc)
{
    out[0] = (uint8_t)(crc & 0xFFu);
    out[1] = (uint8_t)((crc >> 8) & 0xFFu);
    out[2] = (uint8_t)((crc >> 16) & 0xFFu);
    out[3] = (uint8_t)(crc >> 24);
}

tsa_status_t tsa_frame_decoder_init(tsa_frame_decoder_t *dec)
{
    if (dec == NULL) {
        return TSA_ERR_NULL;
    }
    memset(dec, 0, sizeof(*dec));
    return TSA_OK;
}

/* Drop the first `count` held bytes. */
static void drop_front(tsa_frame_decoder_t *dec, uint8_t count)
{
    if (count >= dec->n) {
        dec->n = 0;
    } else {
        memmove(dec->buf, dec->buf + count, (size_t)(dec->n - count));
        dec->n = (uint8_t)(dec->n - count);
    }
    dec->scan = 0;
}

/* buf[0] starts no frame: drop it and every byte up to the next SYNC0 (all counted as skipped). */
static void skip_to_sync(tsa_frame_decoder_t *dec)
{
    uint8_t k = 1;
    while (k < dec->n && dec->buf[k] != TSA_FRAME_SYNC0) {
        ++k;
    }
    dec->stats.bytes_skipped += k;
    drop_front(dec, k);
}

/* The frame starting at buf[0] failed: restart at the next SYNC0 after it (or drop everything). */
static void resync(tsa_frame_decoder_t *dec)
{
    uint8_t k = 1;
    while (k < dec->n && dec->buf[k] != TSA_FRAME_SYNC0) {
        ++k;
    }
    dec->stats.bytes_skipped += (uint32_t)(k - 1); /* buf[0] belongs to the failed frame */
    drop_front(dec, k);
}

/* A frame held in place (the _held calls) is dropped before anything else touches the buffer. */
static void release_held(tsa_frame_decoder_t *dec)
{
    if (dec->held) {
        dec->held = 0;
        drop_front(dec, (uint8_t)(dec->buf[2] + TSA_FRAME_OVERHEAD));
    }
}

/* poll; out NULL: a complete frame is held in place at buf[0]. */
static tsa_status_t poll_into(tsa_frame_decoder_t *dec, tsa_frame_t *out, int *ready)
{
    *ready = 0;
    release_held(dec);
    while (dec->scan < dec->n) {
        uint8_t i = dec->scan;
        uint8_t b = dec->buf[i];
        /* Hunting: everything up to the next SYNC0 goes in one move (dropped a byte at a time,
         * the bytes held after a CRC error cost a memmove of the rest per byte: quadratic). */
        if (i == 0) {
            if (b != TSA_FRAME_SYNC0) {
                skip_to_sync(dec);
                continue;
            }
        } else if (i == 1) {
            if (b != TSA_FRAME_SYNC1) {
                skip_to_sync(dec); /* the lone SYNC0 too */
                continue;
            }
        } else if (i == 2) {
            if (b > TSA_FRAME_MAX_PAYLOAD) {
                dec->stats.length_errors++;
                resync(dec);
                continue;
            }
        } else if (i + 1u < (unsigned)dec->buf[2] + TSA_FRAME_OVERHEAD) {
            /* A payload or CRC byte before the last: nothing to check until the frame is complete,
             * so go straight to its last byte (or past everything held). After a CRC error the
             * held bytes are rescanned from the next SYNC0: byte by byte, every failed candidate
             * cost a walk over up to 100 held bytes. */
            unsigned last = (unsigned)dec->buf[2] + TSA_FRAME_OVERHEAD - 1u;
            dec->scan = (uint8_t)(last < dec->n ? last : dec->n);
            continue;
        } else {
            uint8_t len = dec->buf[2];
            uint32_t crc = tsa_crc32(0, dec->buf + 2, (size_t)len + 3u);
            const uint8_t *c = dec->buf + TSA_FRAME_HEADER_BYTES + len;
            uint32_t got = (uint32_t)c[0] | ((uint32_t)c[1] << 8) | ((uint32_t)c[2] << 16) | ((uint32_t)c[3] << 24);
            if (crc != got) {
                dec->stats.crc_errors++;
                resync(dec);
                continue;
            }
            dec->stats.frames_ok++;
            *ready = 1;
            if (out == NULL) {
                dec->held = 1;
                dec->scan = (uint8_t)(len + TSA_FRAME_OVERHEAD);
                return TSA_OK;
            }
            out->crc = crc;
            out->seq = dec->buf[3];
            out->type = dec->buf[4];
            out->len = len;
            memcpy(out->payload, dec->buf + TSA_FRAME_HEADER_BYTES, len);
            drop_front(dec, (uint8_t)(len + TSA_FRAME_OVERHEAD));
            return TSA_OK;
        }
        dec->scan = (uint8_t)(i + 1);
    }
    return TSA_OK;
}

tsa_status_t tsa_frame_decoder_poll(tsa_frame_decoder_t *dec, tsa_frame_t *out, int *ready)
{
    if (dec == NULL || out == NULL || ready == NULL) {
        return TSA_ERR_NULL;
    }
    return poll_into(dec, out, ready);
}

tsa_status_t tsa_frame_decoder_poll_held(tsa_frame_decoder_t *dec, int *ready)
{
    if (dec == NULL || ready == NULL) {
        return TSA_ERR_NULL;
    }
    return poll_into(dec, NULL, ready);
}

tsa_status_t tsa_frame_decoder_release(tsa_frame_decoder_t *dec)
{
    if (dec == NULL) {
        return TSA_ERR_NULL;
    }
    release_held(dec);
    return TSA_OK;
}

/* push; out NULL: hold a complete frame in place. */
static tsa_status_t push_into(tsa_frame_decoder_t *dec, uint8_t byte, tsa_frame_t *out, int *ready)
{
    release_held(dec);
    if (dec->n >= TSA_FRAME_MAX_BYTES) {
        /* Unreachable while callers drain with poll (a held frame is never longer than its LEN
         * allows), but the bound is checked, not assumed. */
        dec->stats.length_errors++;
        resync(dec);
        if (dec->n >= TSA_FRAME_MAX_BYTES) {
            drop_front(dec, dec->n);
        }
    }
    dec->buf[dec->n++] = byte;
    /* Fast path for a payload byte (header parsed, not the last byte): nothing to check yet. */
    if (dec->n > 3 && dec->scan + 1u == dec->n && dec->n < (unsigned)dec->buf[2] + TSA_FRAME_OVERHEAD) {
        dec->scan = dec->n;
        *ready = 0;
        return TSA_OK;
    }
    return poll_into(dec, out, ready);
}

tsa_status_t tsa_frame_decoder_push(tsa_frame_decoder_t *dec, uint8_t byte, tsa_frame_t *out, int *ready)
{
    if (dec == NULL || out == NULL || ready == NULL) {
        return TSA_ERR_NULL;
    }
    return push_into(dec, byte, out, ready);
}

/* Bytes while hunting for a header: nothing, SYNC0 or SYNC0 SYNC1 held (and parsed). The same
 * state and counts as pushing them one by one, in a few cycles a byte (noise at the full line
 * rate must not cost more than the line brings: ~19 cycles a byte of random bytes; a push per
 * byte costs ~400). Returns the index of the first byte not taken: len, or the byte after a
 * LEN that fits (the header held). */
TSA_NO_INLINE size_t hunt(tsa_frame_decoder_t *dec, const uint8_t *data, size_t i, size_t len)
{
    const uint8_t *q = data + i;
    const uint8_t *end = data + len;
    uint8_t n = dec->n;
    size_t skipped = 0; /* size_t: as wide as len, and cheap on the AVR */
    size_t length_errors = 0;
    while (q != end) {
        uint8_t b;
        if (n == 0u) {
            const uint8_t *from = q;
            while (q != end && *q != TSA_FRAME_SYNC0) {
                ++q;
            }
            skipped += (size_t)(q - from);
            if (q == end) {
                break;
            }
            ++q;
            n = 1;
            continue;
        }
        b = *q++;
        if (n == 1u) {
            if (b == TSA_FRAME_SYNC1) {
                n = 2;
            } else if (b == TSA_FRAME_SYNC0) {
                skipped++; /* the SYNC0 held; this one starts the hunt again */
            } else {
                skipped += 2u; /* a lone SYNC0 and this byte */
                n = 0;
            }
        } else if (b <= TSA_FRAME_MAX_PAYLOAD) {
            dec->buf[2] = b; /* LEN: the header is checked */
            n = 3;
            break;
        } else {
            length_errors++; /* LEN too large; the LEN byte may itself be a SYNC0 */
            if (b == TSA_FRAME_SYNC0) {
                skipped++; /* SYNC1 */
                n = 1;
            } else {
                skipped += 2u; /* SYNC1 and LEN */
                n = 0;
            }
        }
    }
    dec->buf[0] = TSA_FRAME_SYNC0;
    dec->buf[1] = TSA_FRAME_SYNC1;
    dec->n = n;
    dec->scan = n;
    dec->stats.bytes_skipped += (uint32_t)skipped;
    dec->stats.length_errors += (uint32_t)length_errors;
    return (size_t)(q - data);
}

/* feed; out NULL: hold a complete frame in place. */
static void feed_into(tsa_frame_decoder_t *dec, const uint8_t *data, size_t len, size_t *consumed,
                      tsa_frame_t *out, int *ready)
{
    size_t i = 0;
    *ready = 0;
    release_held(dec);
    while (i < len) {
        if (dec->scan == dec->n && dec->n < 3u) {
            i = hunt(dec, data, i, len);
            continue;
        }
        /* Header checked and nothing unparsed: copy payload bytes up to (not including) the
         * frame's last byte, whose arrival triggers the CRC check. */
        if (dec->n >= 3 && dec->scan == dec->n) {
            unsigned total = (unsigned)dec->buf[2] + TSA_FRAME_OVERHEAD;
            if ((unsigned)dec->n + 1u < total) {
                size_t k = total - 1u - dec->n;
                if (k > len - i) {
                    k = len - i;
                }
                memcpy(dec->buf + dec->n, data + i, k);
                dec->n = (uint8_t)(dec->n + k);
                dec->scan = dec->n;
                i += k;
                continue;
            }
        }
        push_into(dec, data[i], out, ready);
        ++i;
        if (*ready) {
            break;
        }
    }
    *consumed = i;
}

tsa_status_t tsa_frame_decoder_feed(tsa_frame_decoder_t *dec, const uint8_t *data, size_t len, size_t *consumed,
                                    tsa_frame_t *out, int *ready)
{
    if (dec == NULL || out == NULL || ready == NULL || consumed == NULL || (data == NULL && len > 0)) {
        return TSA_ERR_NULL;
    }
    feed_into(dec, data, len, consumed, out, ready);
    return TSA_OK;
}

tsa_status_t tsa_frame_decoder_feed_held(tsa_frame_decoder_t *dec, const uint8_t *data, size_t len,
                                         size_t *consumed, int *ready)
{
    if (dec == NULL || ready == NULL || consumed == NULL || (data == NULL && len > 0)) {
        return TSA_ERR_NULL;
    }
    feed_into(dec, data, len, consumed, NULL, ready);
    return TSA_OK;
}

tsa_status_t tsa_frame_decoder_timeout(tsa_frame_decoder_t *dec)
{
    if (dec == NULL) {
        return TSA_ERR_NULL;
    }
    release_held(dec);
    if (dec->n > 0) {
        if (dec->n >= 2) {
            dec->stats.truncated++;
        } else {
            dec->stats.bytes_skipped++;
        }
        resync(dec);
    }
    return TSA_OK;
}

uint8_t tsa_frame_decoder_pending(const tsa_frame_decoder_t *dec)
{
    if (dec == NULL) {
        return 0;
    }
    return dec->held ? (uint8_t)(dec->n - (dec->buf[2] + TSA_FRAME_OVERHEAD)) : dec->n;
}

uint8_t tsa_frame_decoder_needed(const tsa_frame_decoder_t *dec)
{
    unsigned total;
    if (dec == NULL) {
        return 1;
    }
    if (dec->held || dec->scan < dec->n) {
        return 0;
    }
    if (dec->n < 3) {
        return (uint8_t)(3u - dec->n); /* SYNC0, SYNC1, LEN */
    }
    total = (unsigned)dec->buf[2] + TSA_FRAME_OVERHEAD;
    return total > dec->n ? (uint8_t)(total - dec->n) : 0;
}
