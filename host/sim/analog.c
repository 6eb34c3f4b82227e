/* ADC pins (simavr's ADC IRQs, fed in millivolts when a conversion starts) and an ADS1115
 * 16-bit ADC emulated as a TWI slave (datasheet register map: pointer 0 conversion, 1 config,
 * 2 Lo_thresh, 3 Hi_thresh; 16-bit registers MSB first). */
#include "analog.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "avr_adc.h"
#include "avr_twi.h"
#include "sim_cycle_timers.h"
#include "sim_io.h"
#include "sim_time.h"

#define TWO_PI 6.283185307179586

double analog_source_volts(const analog_source_t *s, const board_t *b) {
    switch (s->mode) {
    case ANALOG_LINEAR_TURNS: {
        const channel_t *c = &b->ch[s->channel];
        return s->offset_V + s->V_per_turn * c->ops->shaft_angle_rad(c->plant) / TWO_PI;
    }
    case ANALOG_CALLBACK: return s->fn ? s->fn(s->ctx, b) : 0.0;
    default: return s->volts;
    }
}

analog_source_t *analog_find(analog_t *a, const char *name) {
    int n = -1, used = 0;
    if (sscanf(name, "adc%d%n", &n, &used) == 1 && name[used] == '\0' && n >= 0 && n < ANALOG_ADC_PINS)
        return &a->adc[n];
    if (sscanf(name, "ads%d%n", &n, &used) == 1 && name[used] == '\0' && n >= 0 && n < ANALOG_ADS_INPUTS)
        return &a->ads[n];
    return NULL;
}

/* ---- on-chip ADC ---- */

static void on_adc_trigger(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    analog_t *a = param;
    union { avr_adc_mux_t mux; uint32_t v; } e; /* simavr raises the mux through this union */
    memset(&e, 0, sizeof e);
    e.v = value;
    avr_adc_mux_t mux = e.mux;
    if (mux.kind != ADC_MUX_SINGLE || mux.src >= ANALOG_ADC_PINS) return;
    double v = analog_source_volts(&a->adc[mux.src], a->board);
    if (!(v > 0)) v = 0; /* the pin cannot go below ground (and NaN reads as 0) */
    if (v > 5.5) v = 5.5;
    avr_raise_irq(avr_io_getirq(a->avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + mux.src), (uint32_t)lround(v * 1000.0));
    a->adc_conversions++;
}

/* ---- ADS1115 ---- */

static const double ads_fsr_V[8] = {6.144, 4.096, 2.048, 1.024, 0.512, 0.256, 0.256, 0.256};
static const double ads_rate_sps[8] = {8, 16, 32, 64, 128, 250, 475, 860};

/* AINp - AINn of the configured MUX field. */
static double ads_input_volts(const analog_t *a) {
    unsigned mux = (a->config >> 12) & 7u;
    static const int pos[8] = {0, 0, 1, 2, 0, 1, 2, 3}, neg[8] = {1, 3, 3, 3, -1, -1, -1, -1};
    double vp = analog_source_volts(&a->ads[pos[mux]], a->board);
    double vn = neg[mux] < 0 ? 0.0 : analog_source_volts(&a->ads[neg[mux]], a->board);
    return vp - vn;
}

static avr_cycle_count_t ads_convert_done(avr_t *avr, avr_cycle_count_t when, void *param) {
    analog_t *a = param;
    double fsr = ads_fsr_V[(a->config >> 9) & 7u];
    double code = floor(ads_input_volts(a) / fsr * 32768.0);
    if (!(code == code)) code = 0;
    if (code > 32767) code = 32767;
    if (code < -32768) code = -32768;
    a->conversion = (int16_t)code;
    a->ads_conversions++;
    int continuous = !(a->config & 0x0100u);
    if (continuous) return when + avr_usec_to_cycles(avr, (uint32_t)(1e6 / ads_rate_sps[(a->config >> 5) & 7u]));
    a->converting = 0;
    a->config |= 0x8000u; /* OS reads 1: no conversion in progress */
    return 0;
}

static void ads_start(analog_t *a) {
    avr_cycle_timer_cancel(a->avr, ads_convert_done, a);
    double period_s = 1.0 / ads_rate_sps[(a->config >> 5) & 7u];
    a->converting = 1;
    avr_cycle_timer_register(a->avr, (avr_cycle_count_t)llround(period_s * a->avr->frequency), ads_convert_done, a);
}

static void ads_write_register(analog_t *a, uint8_t reg, uint16_t v) {
    switch (reg & 3u) {
    case 1: {
        int single = (v & 0x0100u) != 0;
        a->config = (uint16_t)(v & 0x7FFFu);
        if (single) {
            if (v & 0x8000u) ads_start(a); /* OS = 1 starts one conversion; OS reads 0 until done */
            else if (!a->converting) a->config |= 0x8000u;
        } else {
            ads_start(a); /* continuous mode converts at the data rate */
            a->config |= 0x8000u;
        }
        break;
    }
    case 2: a->lo_thresh = v; break;
    case 3: a->hi_thresh = v; break;
    default: break; /* the conversion register is read-only */
    }
}

static uint16_t ads_read_register(const analog_t *a, uint8_t reg) {
    switch (reg & 3u) {
    case 0: return (uint16_t)a->conversion;
    case 1: return a->config;
    case 2: return a->lo_thresh;
    default: return a->hi_thresh;
    }
}

static void on_twi_from_avr(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    analog_t *a = param;
    avr_twi_msg_irq_t v;
    v.u.v = value;
    uint8_t msg = v.u.twi.msg;
    if (msg & TWI_COND_STOP) {
        a->selected = 0;
        a->index = 0;
    }
    if (msg & TWI_COND_START) {
        /* simavr 1.6 reports SLA+W as a data byte (0x28/0x30): fixed in on_twi_status */
        a->sla_w_pending = !(v.u.twi.addr & 1u);
        a->selected = 0;
        a->index = 0;
        if ((v.u.twi.addr >> 1) == ADS1115_ADDRESS && !a->ads_absent) {
            a->selected = v.u.twi.addr;
            a->ads_transactions++;
            /* a read starts with the pointed register latched, MSB first */
            uint16_t r = ads_read_register(a, a->pointer);
            a->read_latch[0] = (uint8_t)(r >> 8);
            a->read_latch[1] = (uint8_t)r;
            avr_raise_irq(a->twi_to_avr, avr_twi_irq_msg(TWI_COND_ACK, a->selected, 1));
        }
    }
    if (!a->selected) return;
    if (msg & TWI_COND_WRITE) {
        avr_raise_irq(a->twi_to_avr, avr_twi_irq_msg(TWI_COND_ACK, a->selected, 1));
        if (a->index == 0) {
            a->pointer = (uint8_t)(v.u.twi.data & 3u);
        } else if (a->index == 1) {
            a->read_latch[0] = v.u.twi.data; /* MSB of a register write */
        } else if (a->index == 2) {
            ads_write_register(a, a->pointer, (uint16_t)(a->read_latch[0] << 8 | v.u.twi.data));
        }
        a->index++;
    }
    if (msg & TWI_COND_READ) {
        uint8_t data = a->read_latch[a->index & 1u];
        avr_raise_irq(a->twi_to_avr, avr_twi_irq_msg(TWI_COND_READ, a->selected, data));
        a->index++;
    }
}

/* The ATmega's TWSR after SLA+W is 0x18 (ACK) / 0x20 (NACK); simavr 1.6 sets the data-byte
 * codes 0x28 / 0x30 instead. Correct them as they are set, before the firmware can read them. */
#define A_TWSR 0xB9
static void on_twi_status(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    analog_t *a = param;
    if (!a->sla_w_pending) return;
    a->sla_w_pending = 0;
    uint8_t code = (uint8_t)(value & 0xF8u);
    uint8_t fixed = code == 0x28 ? 0x18 : code == 0x30 ? 0x20 : code;
    if (fixed != code) {
        a->avr->data[A_TWSR] = (uint8_t)((a->avr->data[A_TWSR] & 0x07u) | fixed);
        a->twi_status_fixes++;
    }
}

/* Writing TWCR with TWINT = 1 clears TWINT (datasheet); simavr 1.6's handler stores the written
 * 1 back into the flag, so a polled master would see every step complete at once. This write hook
 * runs after simavr's: it clears the flag; simavr sets it again when the bus step completes. */
#define A_TWCR 0xBC
#define TWCR_TWINT 0x80
#define TWCR_TWEN 0x04
static void on_twcr_write(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param) {
    analog_t *a = param;
    (void)addr;
    if ((v & TWCR_TWINT) && (v & TWCR_TWEN) && (avr->data[A_TWCR] & TWCR_TWINT)) {
        avr->data[A_TWCR] = (uint8_t)(avr->data[A_TWCR] & ~TWCR_TWINT);
        a->twint_fixes++;
    }
}

void analog_init(analog_t *a, board_t *b) {
    memset(a, 0, sizeof *a);
    a->avr = b->avr;
    a->board = b;
    /* 5 V supply and analog reference (AREF pin tied to AVCC on the Mega), in millivolts. */
    a->avr->vcc = a->avr->avcc = a->avr->aref = 5000;
    avr_irq_register_notify(avr_io_getirq(a->avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_OUT_TRIGGER), on_adc_trigger, a);
    a->twi_to_avr = avr_io_getirq(a->avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(a->avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT), on_twi_from_avr, a);
    avr_irq_register_notify(avr_io_getirq(a->avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_STATUS), on_twi_status, a);
    avr_register_io_write(a->avr, A_TWCR, on_twcr_write, a);
    a->config = 0x8583u; /* power-on default: AIN0-AIN1, +-2.048 V, single-shot, 128 SPS */
}

void analog_after_reset(analog_t *a) {
    /* The AVR reset cleared every cycle timer: a continuous conversion goes on. */
    a->selected = 0;
    a->index = 0;
    if (a->converting || !(a->config & 0x0100u)) ads_start(a);
}
