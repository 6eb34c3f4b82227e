/* Board wiring: bridge voltages from the timer registers, plant steps on a simavr cycle timer,
 * quadrature edges scheduled one Gray-code step at a time at their own cycle. */
#include "board.h"
#include "hx711.h"

#include <math.h>
#include <string.h>

#include "avr_ioport.h"
#include "sim_cycle_timers.h"
#include "sim_time.h"

#define TWO_PI 6.283185307179586

/* ATmega2560 data-space addresses (avr-libc iomxx0_1.h: _SFR_IO8(x) is x + 0x20). */
enum {
    A_PINB = 0x23, A_DDRB = 0x24, A_PORTB = 0x25,
    A_PINC = 0x26, A_DDRC = 0x27, A_PORTC = 0x28,
    A_DDRE = 0x2D, A_PORTE = 0x2E,
    A_MCUSR = 0x54,
    A_TCCR3A = 0x90, A_TCCR3B = 0x91, A_ICR3 = 0x96, A_OCR3A = 0x98, A_OCR3B = 0x9A, A_OCR3C = 0x9C,
    A_TCCR4A = 0xA0, A_TCCR4B = 0xA1, A_ICR4 = 0xA6, A_OCR4A = 0xA8, A_OCR4B = 0xAA, A_OCR4C = 0xAC,
    A_DDRH = 0x101, A_PORTH = 0x102,
    A_DDRL = 0x10A, A_PORTL = 0x10B,
    A_TCCR5A = 0x120, A_TCCR5B = 0x121, A_ICR5 = 0x126, A_OCR5A = 0x128, A_OCR5B = 0x12A, A_OCR5C = 0x12C,
};
#define MCUSR_WDRF 0x08

/* Names of the plants' truth values (plant.h PLANT_TRUTH_*), and of the board's own per channel. */
static const char *const plant_truth_names[] = {
    [PLANT_TRUTH_TURNS] = "turns",
    [PLANT_TRUTH_OMEGA_RAD_S] = "omega_rad_s",
    [PLANT_TRUTH_CONTRACTION_M] = "contraction_m",
    [PLANT_TRUTH_FORCE_N] = "force_N",
    [PLANT_TRUTH_ANGLE_DEG] = "angle_deg",
    [PLANT_TRUTH_LENGTH_MM] = "length_mm",
    [PLANT_TRUTH_COILS] = "coils",
    [PLANT_TRUTH_SENSOR_V] = "sensor_V",
    [PLANT_TRUTH_BEND_DEG] = "bend_deg",
    [PLANT_TRUTH_DIRECTION_DEG] = "direction_deg",
    [PLANT_TRUTH_TEMP_C] = "temp_C",
    [PLANT_TRUTH_STRAIN_PCT] = "strain_pct",
    [PLANT_TRUTH_RESISTANCE_OHM] = "resistance_ohm",
};
_Static_assert(sizeof plant_truth_names / sizeof plant_truth_names[0] == PLANT_TRUTH_COUNT,
               "every PLANT_TRUTH_* value has a name");
static const char *const board_own_truth_names[BOARD_OWN_TRUTH] = {"volts", "count", "duty_in1", "duty_in2", "current_A",
                                                                    "g2_awake"};

const char *board_truth_channel_field(int j) {
    if (j < 0 || j >= BOARD_TRUTH_PER_CHANNEL) return NULL;
    if (j < PLANT_TRUTH_ANGLE_DEG) return plant_truth_names[j];
    if (j < PLANT_TRUTH_ANGLE_DEG + BOARD_OWN_TRUTH) return board_own_truth_names[j - PLANT_TRUTH_ANGLE_DEG];
    return plant_truth_names[j - BOARD_OWN_TRUTH];
}

/* The board's pin map: the wiring of firmware/include/pins.h, written here from the board's side
 * (the simulator does not include firmware headers); tests/test_sim_pins.py compares the two
 * through --print-pins. PWM_PIN(timer, compare unit, port, bit): the output-compare pin
 * OC<timer><unit> on P<port><bit>, its COM<timer><unit>1:0 bits in TCCR<timer>A. */
#define COM_SHIFT_A 6
#define COM_SHIFT_B 4
#define COM_SHIFT_C 2
#define PWM_PIN(t, u, p, bitno)                                                                        \
    { A_TCCR##t##A, A_TCCR##t##B, A_ICR##t, A_OCR##t##u, COM_SHIFT_##u, COM_SHIFT_##u == COM_SHIFT_A, \
      A_PORT##p, A_DDR##p, bitno, "OC" #t #u "/P" #p #bitno }
static const pwm_pin_t pin_map_in1[BOARD_CHANNELS] = {
    PWM_PIN(3, A, E, 3),
    PWM_PIN(4, A, H, 3),
    PWM_PIN(5, A, L, 3),
    PWM_PIN(3, C, E, 5),
};
static const pwm_pin_t pin_map_in2[BOARD_CHANNELS] = {
    PWM_PIN(3, B, E, 4),
    PWM_PIN(4, B, H, 4),
    PWM_PIN(5, B, L, 4),
    PWM_PIN(4, C, H, 5),
};
/* Encoder of channel i: A on PB(2i), B on PB(2i + 1). */
#define ENCODER_PIN_A(i) (2 * (i))
#define ENCODER_PIN_B(i) (2 * (i) + 1)
/* A G2 on channel i: SLP on PC(i), FLT on PC(4 + i). */
#define G2_PIN_SLP(i) (i)
#define G2_PIN_FLT(i) (4 + (i))

void board_print_pin_map(FILE *out) {
    fprintf(out, "{\"channels\": [");
    for (int i = 0; i < BOARD_CHANNELS; i++) {
        fprintf(out, "%s{\"in1\": \"%s\", \"in2\": \"%s\", \"encoder_a\": \"PB%d\", \"encoder_b\": \"PB%d\", "
                "\"g2_slp\": \"PC%d\", \"g2_flt\": \"PC%d\"}",
                i ? ", " : "", pin_map_in1[i].name, pin_map_in2[i].name, ENCODER_PIN_A(i), ENCODER_PIN_B(i),
                G2_PIN_SLP(i), G2_PIN_FLT(i));
    }
    fprintf(out, "], \"hx711\": {\"sck\": \"P%c%d\", \"dout\": \"P%c%d\"}}\n", HX711_PORT, HX711_SCK_BIT,
            HX711_PORT, HX711_DOUT_BIT);
}

static board_t *reset_hook_board; /* simavr's core reset hook carries no user pointer */

static uint16_t rd16(const avr_t *avr, uint16_t addr) {
    return (uint16_t)(avr->data[addr] | (avr->data[addr + 1] << 8));
}

double board_pin_duty(const board_t *b, const pwm_pin_t *pin) {
    const avr_t *avr = b->avr;
    uint8_t mask = (uint8_t)(1u << pin->bit);
    /* An input pin does not drive the DRV8871 input, whose internal pull-down holds it low. */
    if (!(avr->data[pin->ddr] & mask)) return 0.0;
    double port_level = (avr->data[pin->port] & mask) ? 1.0 : 0.0;
    uint8_t tccra = avr->data[pin->tccra], tccrb = avr->data[pin->tccrb];
    unsigned com = (tccra >> pin->com_shift) & 3u;
    unsigned wgm = (tccra & 3u) | (((tccrb >> 3) & 3u) << 2);
    unsigned cs = tccrb & 7u;
    if (com == 0) return port_level;
    if (cs == 0) return 0.0; /* timer stopped: OCnx stays at its reset level (low) */
    double top;
    int fast = 0;
    switch (wgm) {
    case 5: top = 0xFF; fast = 1; break;
    case 6: top = 0x1FF; fast = 1; break;
    case 7: top = 0x3FF; fast = 1; break;
    case 14: top = rd16(avr, pin->icr); fast = 1; break;
    case 15: top = rd16(avr, pin->tccra + 8); fast = 1; break; /* TOP = OCRnA */
    case 1: top = 0xFF; break;
    case 2: top = 0x1FF; break;
    case 3: top = 0x3FF; break;
    case 8: case 10: top = rd16(avr, pin->icr); break;
    case 9: case 11: top = rd16(avr, pin->tccra + 8); break;
    default:
        /* Normal/CTC: toggle gives a square wave, clear/set a constant level. */
        return com == 1 ? 0.5 : (com == 2 ? 0.0 : 1.0);
    }
    if (com == 1) {
        /* Toggle on match exists only for OCnA in modes 9, 11, 15 (50 % at f/2); otherwise the
         * pin is a plain port pin. */
        if (pin->is_channel_a && (wgm == 9 || wgm == 11 || wgm == 15)) return 0.5;
        return port_level;
    }
    double ocr = rd16(avr, pin->ocr);
    double duty;
    if (fast) {
        /* High from BOTTOM through the match at OCR: OCR+1 of TOP+1 counts; OCR >= TOP: always high. */
        duty = ocr >= top ? 1.0 : (ocr + 1.0) / (top + 1.0);
    } else {
        duty = top > 0 ? fmin(ocr, top) / top : 0.0;
    }
    return com == 3 ? 1.0 - duty : duty;
}

double board_sim_time_s(const board_t *b) {
    return (double)b->avr->cycle / (double)b->avr->frequency;
}

/* ---- encoder ---- */

static int64_t floor_i64(double x) { return (int64_t)floor(x); }

/* Quadrature state of a count: 0:(A,B)=(0,0) 1:(1,0) 2:(1,1) 3:(0,1); A leads B when counting up. */
static void levels_of_count(int64_t count, int invert, uint8_t *a, uint8_t *b) {
    int s = (int)(((count % 4) + 4) % 4);
    uint8_t la = (uint8_t)(s == 1 || s == 2), lb = (uint8_t)(s >= 2);
    if (invert) { *a = lb; *b = la; } else { *a = la; *b = lb; }
}

/* Tells simavr's PORTB what the encoders drive, so that a PORTB write by the firmware (pull-ups)
 * re-asserts the encoder levels instead of overriding them with the pull-up's 1. */
static void encoder_publish_levels(board_t *b) {
    unsigned v = 0;
    for (int i = 0; i < BOARD_CHANNELS; i++) {
        const encoder_t *e = &b->ch[i].enc;
        v |= (unsigned)e->level_a << e->pin_a | (unsigned)e->level_b << e->pin_b;
    }
    avr_ioport_external_t ext = {.name = 'B', .mask = 0xFF, .value = v};
    avr_ioctl(b->avr, AVR_IOCTL_IOPORT_SET_EXTERNAL('B'), &ext);
}

static void encoder_emit(channel_t *c, int dir) {
    encoder_t *e = &c->enc;
    uint8_t a, b;
    e->count += dir;
    e->edges++;
    levels_of_count(e->count, e->invert, &a, &b);
    uint8_t old_a = e->level_a, old_b = e->level_b;
    e->level_a = a;
    e->level_b = b;
    encoder_publish_levels(c->board);
    /* Exactly one line changes per Gray step. */
    if (a != old_a) avr_raise_irq(e->irq_a, a);
    if (b != old_b) avr_raise_irq(e->irq_b, b);
}

/* Cycle of the next edge on the current segment, or 0 if the count has reached the segment's end. */
static avr_cycle_count_t encoder_next_edge(const encoder_t *e, avr_cycle_count_t now) {
    int64_t target = floor_i64(e->seg_p1);
    double frac;
    if (target > e->count) {
        double k = (double)(e->count + 1); /* floor(p) becomes count+1 when p reaches k */
        if (e->seg_p0 >= k || e->seg_p1 == e->seg_p0) return now + 1; /* lagging: catch up */
        frac = (k - e->seg_p0) / (e->seg_p1 - e->seg_p0);
    } else if (target < e->count) {
        double k = (double)e->count; /* floor(p) drops to count-1 when p goes below k */
        if (e->seg_p0 < k || e->seg_p1 == e->seg_p0) return now + 1;
        frac = (e->seg_p0 - k) / (e->seg_p0 - e->seg_p1);
    } else {
        return 0;
    }
    avr_cycle_count_t t = e->seg_t0 + (avr_cycle_count_t)ceil(frac * (double)e->seg_span);
    return t > now ? t : now + 1; /* never two Gray steps in one cycle */
}

static avr_cycle_count_t encoder_timer(avr_t *avr, avr_cycle_count_t when, void *param) {
    channel_t *c = param;
    encoder_t *e = &c->enc;
    int64_t target = floor_i64(e->seg_p1);
    if (target != e->count) {
        avr_cycle_count_t gap = avr->cycle - e->last_edge_cycle;
        if (e->edges && (e->min_edge_gap_cycles == 0 || gap < e->min_edge_gap_cycles)) e->min_edge_gap_cycles = gap;
        e->last_edge_cycle = avr->cycle;
        encoder_emit(c, target > e->count ? 1 : -1);
    }
    return encoder_next_edge(e, when);
}

static void encoder_set_segment(channel_t *c, avr_cycle_count_t t0, avr_cycle_count_t span, double p0, double p1) {
    encoder_t *e = &c->enc;
    avr_t *avr = c->board->avr;
    e->seg_t0 = t0;
    e->seg_span = span;
    e->seg_p0 = p0;
    e->seg_p1 = p1;
    avr_cycle_count_t next = encoder_next_edge(e, avr->cycle);
    avr_cycle_timer_cancel(avr, encoder_timer, c);
    if (next) avr_cycle_timer_register(avr, next - avr->cycle, encoder_timer, c);
}

static double channel_position_counts(const channel_t *c) {
    return c->ops->shaft_angle_rad(c->plant) / TWO_PI * c->enc.cpr;
}

/* ---- plant step ---- */

static void channel_read_bridge(channel_t *c) {
    board_t *b = c->board;
    c->duty1 = board_pin_duty(b, &c->in1);
    c->duty2 = board_pin_duty(b, &c->in2);
    if (c->g2.driver == DRIVER_G2) {
        /* SLP: an output pin at its PORT level; an input is pulled high on the G2 (awake) */
        uint8_t slp = (uint8_t)(1u << G2_PIN_SLP(c->index));
        int awake = !(b->avr->data[A_DDRC] & slp) || (b->avr->data[A_PORTC] & slp);
        driver_g2_bridge(&c->g2, c->duty1, c->duty2, awake, b->supply_V, &c->volts, &c->bridge_mode);
        return;
    }
    c->volts = (c->duty1 - c->duty2) * b->supply_V;
    if (c->duty1 == 0.0 && c->duty2 == 0.0) c->bridge_mode = BRIDGE_COAST;
    else if (c->duty1 == 1.0 && c->duty2 == 1.0) c->bridge_mode = BRIDGE_BRAKE;
    else c->bridge_mode = BRIDGE_DRIVE;
}

/* The motor current of the channel's plant (NaN: no motor). */
static double channel_current_A(const channel_t *c) {
    const plant_motor_tsa_t *m = c->ops->motor ? c->ops->motor(c->plant) : NULL;
    return m ? driver_motor_current_A(m, c->volts, c->bridge_mode, c->g2.kt_Nm_per_A) : NAN;
}

double board_cs_volts(board_t *b, int c) {
    channel_t *ch = &b->ch[c];
    avr_cycle_count_t period = (avr_cycle_count_t)rd16(b->avr, ch->in1.icr) + 1u;
    return driver_g2_cs_volts(&ch->g2, b->avr->cycle, period, (double)b->avr->frequency);
}

/* PIN bits are cleared by a reset of the AVR; the encoder lines keep their physical level. */
static void board_restore_encoder_pins(board_t *b) {
    uint8_t pinb = b->avr->data[A_PINB];
    for (int i = 0; i < BOARD_CHANNELS; i++) {
        encoder_t *e = &b->ch[i].enc;
        pinb = (uint8_t)((pinb & ~(1u << e->pin_a)) | (e->level_a << e->pin_a));
        pinb = (uint8_t)((pinb & ~(1u << e->pin_b)) | (e->level_b << e->pin_b));
    }
    b->avr->data[A_PINB] = pinb;
}

static avr_cycle_count_t plant_step_timer(avr_t *avr, avr_cycle_count_t when, void *param) {
    board_t *b = param;
    double dt = (double)b->step_cycles / (double)avr->frequency;
    if (b->reset_pending) {
        b->reset_pending = 0;
        board_after_reset(b);
    }
    if (when >= b->truth_next) {
        board_truth_sample(b);
        b->truth_next = when + b->truth_period_cycles;
    }
    for (int i = 0; i < BOARD_CHANNELS; i++) {
        channel_t *c = &b->ch[i];
        channel_read_bridge(c);
        avr_raise_irq(b->trace_irq + 2 * i, (uint32_t)lround(c->duty1 * 255.0));
        avr_raise_irq(b->trace_irq + 2 * i + 1, (uint32_t)lround(c->duty2 * 255.0));
        double p0 = channel_position_counts(c);
        double turns_now = c->ops->shaft_angle_rad(c->plant) / TWO_PI;
        if (!isnan(c->stop_turns) &&
            fabs(c->forced_omega_rad_s * dt / TWO_PI) >= fabs(c->stop_turns - turns_now)) {
            /* this step reaches the move's target: land on it and hold */
            c->ops->set_angle(c->plant, c->stop_turns * TWO_PI);
            c->ops->set_speed_override(c->plant, 0.0);
            c->stop_turns = NAN;
        } else {
            c->ops->step(c->plant, c->volts, c->bridge_mode, dt);
        }
        driver_g2_step(&c->g2, channel_current_A(c), dt);
        int flt = driver_g2_flt_level(&c->g2);
        if (flt != c->flt_level) {
            c->flt_level = flt;
            avr_raise_irq(c->flt_irq, (uint32_t)flt);
        }
        double p1 = channel_position_counts(c);
        /* The step integrated [when, when + step]: its edges fall inside that interval. */
        encoder_set_segment(c, when, b->step_cycles, p0, p1);
    }
    /* the arm's strings and bend follow the motors the arm channels just moved */
    plant_arm_step(&b->arm, dt);
    b->plant_steps++;
    return when + b->step_cycles;
}

static void board_core_reset(avr_t *avr) {
    board_t *b = reset_hook_board;
    if (b && b->core_reset) b->core_reset(avr);
    if (!b) return;
    b->resets++;
    b->reset_pending = 1;
    /* avr_reset() cancelled every cycle timer; the plant keeps running through a reset. */
    avr_cycle_timer_register(avr, 1, plant_step_timer, b);
    if (b->on_reset) b->on_reset(b->on_reset_ctx);
}

void board_after_reset(board_t *b) {
    if (b->avr->data[A_MCUSR] & MCUSR_WDRF) b->watchdog_resets++;
    board_restore_encoder_pins(b);
    for (int i = 0; i < BOARD_CHANNELS; i++) b->ch[i].flt_level = -1; /* raised again at the next step */
}

void board_init(board_t *b, avr_t *avr) {
    memset(b, 0, sizeof *b);
    b->avr = avr;
    b->supply_V = 12.0;
    b->step_cycles = avr_usec_to_cycles(avr, 20);
    b->truth_period_cycles = avr_usec_to_cycles(avr, 1000);
    plant_arm_init(&b->arm);
    for (int i = 0; i < BOARD_CHANNELS; i++) {
        channel_t *c = &b->ch[i];
        c->board = b;
        c->index = i;
        c->stop_turns = NAN;
        plant_motor_tsa_init(&c->motor_tsa);
        c->ops = &plant_motor_tsa_ops;
        c->plant = &c->motor_tsa;
        driver_g2_init(&c->g2, i);
        c->in1 = pin_map_in1[i];
        c->in2 = pin_map_in2[i];
        c->enc.cpr = 2500.0;
        c->enc.pin_a = (uint8_t)ENCODER_PIN_A(i);
        c->enc.pin_b = (uint8_t)ENCODER_PIN_B(i);
        c->enc.irq_a = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), c->enc.pin_a);
        c->enc.irq_b = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), c->enc.pin_b);
        c->flt_irq = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('C'), G2_PIN_FLT(i));
        c->flt_level = -1;
    }
    static const char *trace_names[2 * BOARD_CHANNELS] = {
        "8>ch0_in1_duty", "8>ch0_in2_duty", "8>ch1_in1_duty", "8>ch1_in2_duty",
        "8>ch2_in1_duty", "8>ch2_in2_duty", "8>ch3_in1_duty", "8>ch3_in2_duty",
    };
    b->trace_irq = avr_alloc_irq(&avr->irq_pool, 0, 2 * BOARD_CHANNELS, trace_names);
    b->core_reset = avr->reset;
    reset_hook_board = b;
    avr->reset = board_core_reset;
}

void board_plan_stop(board_t *b, int c, double omega_rad_s, double stop_turns) {
    channel_t *ch = &b->ch[c];
    ch->forced_omega_rad_s = omega_rad_s;
    ch->stop_turns = stop_turns;
    ch->ops->set_speed_override(ch->plant, omega_rad_s);
}

int board_select_plant(board_t *b, int c, const char *kind) {
    channel_t *ch = &b->ch[c];
    double theta = ch->ops->shaft_angle_rad(ch->plant), omega = 0.0, t[PLANT_TRUTH_COUNT];
    ch->ops->truth(ch->plant, t);
    omega = t[PLANT_TRUTH_OMEGA_RAD_S];
    int known = !strcmp(kind, "motor_tsa") || !strcmp(kind, "finger") || !strcmp(kind, "tcs") || !strcmp(kind, "arm") ||
                !strcmp(kind, "compliant") || !strcmp(kind, "scp") || !strcmp(kind, "bicep") ||
                !strcmp(kind, "scp_tcs");
    if (!known) return -1;
    if (!strcmp(kind, "arm") && c >= BOARD_ARM_CHANNELS) return -2;
    if (ch->ops == &plant_arm_channel_ops) plant_arm_detach(&b->arm, c);
    if (strcmp(kind, "motor_tsa") == 0) {
        plant_motor_tsa_init(&ch->motor_tsa);
        ch->motor_tsa.theta_rad = theta;
        ch->motor_tsa.omega_rad_s = omega;
        ch->ops = &plant_motor_tsa_ops;
        ch->plant = &ch->motor_tsa;
    } else if (strcmp(kind, "finger") == 0) {
        plant_finger_init(&ch->finger);
        plant_finger_take_shaft(&ch->finger, theta, omega);
        ch->ops = &plant_finger_ops;
        ch->plant = &ch->finger;
    } else if (strcmp(kind, "tcs") == 0) {
        plant_tcs_init(&ch->tcs);
        plant_tcs_take_shaft(&ch->tcs, theta, omega);
        ch->ops = &plant_tcs_ops;
        ch->plant = &ch->tcs;
    } else if (strcmp(kind, "compliant") == 0) {
        plant_compliant_init(&ch->compliant);
        plant_compliant_take_shaft(&ch->compliant, theta, omega);
        ch->ops = &plant_compliant_ops;
        ch->plant = &ch->compliant;
    } else if (strcmp(kind, "scp") == 0) {
        plant_scp_init(&ch->scp, &b->supply_V);
        ch->ops = &plant_scp_ops;
        ch->plant = &ch->scp;
    } else if (strcmp(kind, "bicep") == 0) {
        plant_bicep_init(&ch->bicep);
        plant_bicep_take_shaft(&ch->bicep, theta, omega);
        ch->ops = &plant_bicep_ops;
        ch->plant = &ch->bicep;
    } else if (strcmp(kind, "scp_tcs") == 0) {
        plant_scp_tcs_init(&ch->scp_tcs);
        plant_scp_tcs_take_shaft(&ch->scp_tcs, theta, omega);
        ch->ops = &plant_scp_tcs_ops;
        ch->plant = &ch->scp_tcs;
    } else {
        plant_arm_attach(&b->arm, &ch->arm_channel, c, theta, omega);
        ch->ops = &plant_arm_channel_ops;
        ch->plant = &ch->arm_channel;
    }
    return 0;
}

void board_start(board_t *b) {
    for (int i = 0; i < BOARD_CHANNELS; i++) {
        encoder_t *e = &b->ch[i].enc;
        /* Start the count where the shaft is (a pre-twisted plant starts at its angle). */
        e->count = floor_i64(channel_position_counts(&b->ch[i]));
        levels_of_count(e->count, e->invert, &e->level_a, &e->level_b);
        avr_raise_irq(e->irq_a, e->level_a);
        avr_raise_irq(e->irq_b, e->level_b);
        e->seg_p0 = e->seg_p1 = channel_position_counts(&b->ch[i]);
    }
    encoder_publish_levels(b);
    b->truth_next = b->avr->cycle;
    avr_cycle_timer_register(b->avr, 1, plant_step_timer, b);
}

void board_truth_sample(board_t *b) {
    double rec[BOARD_TRUTH_FIELDS];
    int k = 0;
    rec[k++] = board_sim_time_s(b);
    for (int i = 0; i < BOARD_CHANNELS; i++) {
        channel_t *c = &b->ch[i];
        double t[PLANT_TRUTH_COUNT];
        if (c->ops->sync) c->ops->sync(c->plant);
        c->ops->truth(c->plant, t);
        /* the plant's mechanical values, the board's own, then the sensed values (the order
         * board_truth_channel_field names) */
        for (int j = 0; j < PLANT_TRUTH_ANGLE_DEG; j++) rec[k++] = t[j];
        rec[k++] = c->volts;
        rec[k++] = (double)c->enc.count;
        rec[k++] = c->duty1;
        rec[k++] = c->duty2;
        rec[k++] = channel_current_A(c);
        rec[k++] = c->g2.driver == DRIVER_G2 ? (double)c->g2.awake : NAN;
        for (int j = PLANT_TRUTH_ANGLE_DEG; j < PLANT_TRUTH_COUNT; j++) rec[k++] = t[j];
    }
    if (b->truth_bin) fwrite(rec, sizeof rec[0], BOARD_TRUTH_FIELDS, b->truth_bin);
    if (b->truth_csv) {
        for (int j = 0; j < BOARD_TRUTH_FIELDS; j++)
            fprintf(b->truth_csv, j ? ",%.9g" : "%.9g", rec[j]);
        fputc('\n', b->truth_csv);
    }
    b->truth_records++;
}

void board_truth_flush(board_t *b) {
    if (b->truth_bin) fflush(b->truth_bin);
    if (b->truth_csv) fflush(b->truth_csv);
}
