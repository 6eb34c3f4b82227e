/* Analog sensor inputs of the simulated board: the ATmega2560's ADC pins and the four inputs
 * of an ADS1115 on TWI (at the rig's address, tsa/rig.h). Each input has a source that gives its voltage at the
 * moment a conversion samples it: a constant, a linear function of a channel's true shaft turns
 * (a stand-in potentiometer), or a plant callback (later channel types: the hysteretic finger on
 * ADC0, the TCS length sensor on the ADS1115). */
#ifndef TSASIM_ANALOG_H
#define TSASIM_ANALOG_H

#include <stdint.h>

#include "board.h"
#include "tsa/rig.h"

#define ANALOG_ADC_PINS 16
#define ANALOG_ADS_INPUTS 4
#define ADS1115_ADDRESS TSA_RIG_ADS1115_ADDRESS

typedef enum { ANALOG_CONSTANT = 0, ANALOG_LINEAR_TURNS = 1, ANALOG_CALLBACK = 2 } analog_mode_t;

typedef struct {
    analog_mode_t mode;
    double volts;                 /* ANALOG_CONSTANT */
    int channel;                  /* ANALOG_LINEAR_TURNS: volts = offset + gain * turns(channel) */
    double offset_V, V_per_turn;
    double (*fn)(void *ctx, const board_t *b); /* ANALOG_CALLBACK */
    void *ctx;
} analog_source_t;

typedef struct {
    avr_t *avr;
    board_t *board;
    analog_source_t adc[ANALOG_ADC_PINS];
    analog_source_t ads[ANALOG_ADS_INPUTS];
    uint64_t adc_conversions;
    /* ADS1115 state */
    avr_irq_t *twi_to_avr;
    uint8_t selected, index, pointer;
    uint16_t config, lo_thresh, hi_thresh;
    int16_t conversion;
    int converting;
    uint64_t ads_conversions, ads_transactions;
    uint8_t read_latch[2];
    int sla_w_pending;            /* an SLA+W was just sent: its status code needs the 1.6 fix */
    int ads_absent;               /* the ADS1115 off the bus: its address is not acknowledged */
    uint64_t twi_status_fixes, twint_fixes;
} analog_t;

void analog_init(analog_t *a, board_t *b);
/* Re-arms after an AVR reset (ADS1115 is a separate chip: it keeps its state). */
void analog_after_reset(analog_t *a);
double analog_source_volts(const analog_source_t *s, const board_t *b);
/* Source by name: "adc0".."adc15", "ads0".."ads3"; NULL if unknown. */
analog_source_t *analog_find(analog_t *a, const char *name);

#endif
