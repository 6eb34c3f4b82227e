/* Constant tables in flash on the AVR (avr-libc's PROGMEM, read through pgm_read_* or memcpy_P),
 * plain const memory elsewhere. Private to shared/src.
 *   static const uint16_t TABLE[256] TSA_ROM = {...};   x = TSA_ROM_WORD(&TABLE[i]);
 * TSA_ROM_ALIGNED(n): n-byte alignment on the AVR, where assembly loops index a table by its
 * low address byte; nothing elsewhere.
 * TSA_HOST_TEXT(text): a table's human-readable text on the host (tsactl reads it through cffi),
 * NULL on the AVR, whose flash does not carry it (the firmware never prints it). */
#ifndef TSA_PORT_PROGMEM_H
#define TSA_PORT_PROGMEM_H

#include <string.h>

#ifdef __AVR__
#include <avr/pgmspace.h>
#define TSA_ROM PROGMEM
#define TSA_ROM_ALIGNED(n) __attribute__((aligned(n)))
#define TSA_ROM_BYTE(p) pgm_read_byte(p)
#define TSA_ROM_WORD(p) pgm_read_word(p)
#define TSA_ROM_COPY(dst, src, n) memcpy_P((dst), (src), (n))
#define TSA_HOST_TEXT(text) NULL
#else
#define TSA_ROM
#define TSA_ROM_ALIGNED(n)
#define TSA_ROM_BYTE(p) (*(p))
#define TSA_ROM_WORD(p) (*(p))
#define TSA_ROM_COPY(dst, src, n) memcpy((dst), (src), (n))
#define TSA_HOST_TEXT(text) (text)
#endif

#endif
