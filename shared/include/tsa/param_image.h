/* EEPROM image of all parameter blocks: magic, version, size, sequence counter, CRC-16.
 *
 * Two slots alternate: a save writes the slot NOT holding the newest valid image, with
 * sequence + 1, CRC last. A reset during the write leaves that slot invalid (CRC mismatch)
 * and the other slot intact, so boot loads the previous parameters: nothing is lost.
 * Boot picks the valid slot with the newer sequence (wrap-safe comparison), else defaults. */
#ifndef TSA_PARAM_IMAGE_H
#define TSA_PARAM_IMAGE_H

#include <stdint.h>
#include "tsa/status.h"
#include "tsa/params.h"
#include "tsa/messages.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TSA_PARAM_IMAGE_MAGIC 0x31415354UL /* "TSA1" in memory order */
#define TSA_PARAM_IMAGE_VERSION 5 /* 5: global telemetry_current and g2_cs_uv_per_a (in the padding: 44 bytes); 4: channel driver_kind 0 DRV8871, 1 G2, 2 heater */
/* EEPROM addresses (ATmega2560: 4096 bytes, each byte good for about 100,000 writes). */
#define TSA_EEPROM_BOOT_COUNTER_ADDR 0   /* uint16 counter + uint16 complement: read once, if the ring is empty */
#define TSA_EEPROM_SLOT_A_ADDR 64
#define TSA_EEPROM_SLOT_B_ADDR 320
#define TSA_EEPROM_SLOT_BYTES 256
/* The boot counter, wear-levelled: boot number c is written to cell c mod TSA_EEPROM_BOOT_RING_CELLS
 * (uint16 c, uint16 ~c), so each cell is rewritten once every 512 boots, not at every boot. At
 * boot the valid cell with the newest count (wrap-safe) gives the count; a torn write leaves its
 * cell invalid and the one before it newest. */
#define TSA_EEPROM_BOOT_RING_ADDR 1024
#define TSA_EEPROM_BOOT_RING_CELLS 512   /* a power of two: the uint16 count wraps onto the same cell */
#define TSA_EEPROM_BOOT_RING_CELL_BYTES 4

typedef struct {
    uint32_t magic;
    uint16_t version;
    uint16_t size;      /* sizeof(tsa_param_image_t) */
    uint32_t sequence;  /* incremented at every save */
    tsa_params_global_t global;
    tsa_params_channel_t channel[4]; /* TSA_NUM_CHANNELS */
    uint16_t reserved;
    uint16_t crc;       /* CRC-16/CCITT-FALSE of every byte before this field */
} tsa_param_image_t;

/* Fill an image (computes the CRC). The blocks are copied as given, not validated. */
tsa_status_t tsa_param_image_build(tsa_param_image_t *img, uint32_t sequence, const tsa_params_global_t *global,
                                   const tsa_params_channel_t *channels, uint8_t num_channels);

/* TSA_OK for a usable image; TSA_ERR_FORMAT wrong magic/version/size, TSA_ERR_CRC checksum
 * mismatch, TSA_ERR_PARAM a block fails tsa_params_validate. */
tsa_status_t tsa_param_image_check(const tsa_param_image_t *img);

/* 1 when every byte is 0xFF (never written). */
int tsa_param_image_is_erased(const tsa_param_image_t *img);

/* Choose the image to load: *which = 0 (slot A), 1 (slot B) or -1 (neither valid), and
 * *source = TSA_PARAM_SOURCE_SLOT_A / _SLOT_B / _DEFAULTS (both erased) / _DEFAULTS_CORRUPT. */
tsa_status_t tsa_param_image_select(const tsa_param_image_t *a, const tsa_param_image_t *b, int8_t *which,
                                    uint8_t *source);

#ifdef __cplusplus
}
#endif

#endif /* TSA_PARAM_IMAGE_H */
