/* The simulated TSA controller board: an ATmega2560 (libsimavr) with, per channel, a DRV8871
 * bridge read from the timer/port registers, a plant, and a quadrature encoder on PORTB
 * (pin map: board.c, the wiring of firmware/include/pins.h). */
#ifndef TSASIM_BOARD_H
#define TSASIM_BOARD_H

#include <stdint.h>
#include <stdio.h>

#include "driver_g2.h"
#include "plant.h"
#include "plant_arm.h"
#include "plant_compliant.h"
#include "plant_bicep.h"
#include "plant_scp_tcs.h"
#include "sim_avr.h"

#define BOARD_CHANNELS 4

/* One DRV8871 input line: an output-compare pin of a 16-bit timer. Data-space addresses. */
typedef struct {
    uint16_t tccra, tccrb, icr, ocr;
    uint8_t com_shift;     /* COMnx1:0 position in TCCRnA */
    uint8_t is_channel_a;  /* OCnA can toggle in mode 15 */
    uint16_t port, ddr;
    uint8_t bit;
    const char *name;      /* "OC3A/PE3" */
} pwm_pin_t;

typedef struct {
    double cpr;             /* counts per output revolution (4x quadrature) */
    int invert;             /* swap the direction (A lags B for positive rotation) */
    int64_t count;          /* edges emitted, signed: the true encoder count */
    uint64_t edges;         /* total edges emitted (both directions) */
    avr_cycle_count_t last_edge_cycle, min_edge_gap_cycles; /* closest two edges ever came */
    /* segment of the shaft position (in counts) over the current plant step */
    avr_cycle_count_t seg_t0, seg_span;
    double seg_p0, seg_p1;
    uint8_t pin_a, pin_b;   /* PORTB bit numbers */
    avr_irq_t *irq_a, *irq_b;
    uint8_t level_a, level_b;
} encoder_t;

typedef struct {
    const plant_ops_t *ops;
    void *plant;
    plant_motor_tsa_t motor_tsa;   /* storage of the default plant kind */
    plant_finger_t finger;         /* storage of the hysteretic finger kind */
    plant_tcs_t tcs;               /* storage of the TCS coiling kind */
    plant_compliant_t compliant;   /* storage of the compliant TSA kind (ch. 4) */
    plant_scp_t scp;               /* storage of the SCP heater kind */
    plant_bicep_t bicep;           /* storage of the robotic bicep kind (a TCS lifting a forearm) */
    plant_scp_tcs_t scp_tcs;       /* storage of the compliant SCP TCS kind (motor-twisted, self-sensing) */
    plant_arm_channel_t arm_channel; /* view of the board's arm (channels 0..2) */
    pwm_pin_t in1, in2;
    driver_g2_t g2;                /* the driver on the pins: DRV8871 (default) or a Pololu G2 */
    encoder_t enc;
    avr_irq_t *flt_irq;            /* the G2's FLT line, PC(4 + c) */
    int flt_level;                 /* its level as last raised (-1: never) */
    double duty1, duty2, volts;    /* last bridge reading */
    int bridge_mode;
    /* a forced-speed move that ends at a target angle (NaN: none), see board_plan_stop */
    double stop_turns, forced_omega_rad_s;
    struct board *board;
    int index;
} channel_t;

typedef struct board {
    avr_t *avr;
    channel_t ch[BOARD_CHANNELS];
    plant_arm_t arm;                /* the soft manipulator the arm channels share */
    double supply_V;
    avr_cycle_count_t step_cycles;  /* plant step */
    uint64_t plant_steps;
    /* ground truth */
    avr_cycle_count_t truth_period_cycles, truth_next;
    FILE *truth_bin, *truth_csv;
    uint64_t truth_records;
    /* resets seen (external, watchdog, power-on) */
    uint32_t resets, watchdog_resets;
    /* observation lines for the VCD trace: per channel IN1 duty, IN2 duty (0..255) */
    avr_irq_t *trace_irq;
    int reset_pending;
    void (*core_reset)(avr_t *avr);
    /* Called from inside avr_reset() (after the cycle timers were cleared) to re-arm others. */
    void (*on_reset)(void *ctx);
    void *on_reset_ctx;
} board_t;

/* Truth record layout (all float64): t_s, then for each channel the plant's mechanical values
 * (PLANT_TRUTH_TURNS .. PLANT_TRUTH_FORCE_N), the board's own six (volts, count, duty_in1,
 * duty_in2, current_A: the motor current, NaN for a plant without a motor; g2_awake: 1 while a
 * G2 channel's SLP line is high, 0 asleep, NaN for a DRV8871), then the plant's sensed values (PLANT_TRUTH_ANGLE_DEG ..). The names come from
 * board_truth_channel_field; the host reads them from the info reply (truth_fields). */
#define BOARD_OWN_TRUTH 6
#define BOARD_TRUTH_PER_CHANNEL (PLANT_TRUTH_COUNT + BOARD_OWN_TRUTH)
#define BOARD_TRUTH_FIELDS (1 + BOARD_CHANNELS * BOARD_TRUTH_PER_CHANNEL)
/* Name of field j (0 .. BOARD_TRUTH_PER_CHANNEL - 1) of a channel's part of the record. */
const char *board_truth_channel_field(int j);

void board_init(board_t *b, avr_t *avr);
/* The pin map as JSON: per channel the IN1 / IN2 output-compare pins ("OC3A/PE3"), the
 * encoder lines ("PB0") and the G2's SLP and FLT lines ("PC0", "PC4"). */
void board_print_pin_map(FILE *out);
/* Starts the plant-step timer; call after the firmware is loaded. */
void board_start(board_t *b);
/* Called after any reset of the AVR: re-establishes the encoder pin levels. */
void board_after_reset(board_t *b);
double board_sim_time_s(const board_t *b);
/* Duty (0..1) of one pin as the bridge sees it, from the current registers. */
double board_pin_duty(const board_t *b, const pwm_pin_t *pin);
void board_truth_sample(board_t *b);
/* Plant kinds a channel can have: "motor_tsa" (default), "finger", "tcs", "arm" (channels 0..2),
 * "compliant" (ch. 4; the HX711 reads the first such channel), "scp" (a heater channel), "bicep", "scp_tcs" (a motor-twisted SCP TCS). */
#define BOARD_PLANT_KINDS "motor_tsa, finger, tcs, arm, compliant, scp, bicep, scp_tcs"
#define BOARD_ARM_CHANNELS ARM_TSAS
/* Gives channel c a plant of `kind`; the new plant takes over the shaft angle and speed (the
 * encoder count stays continuous). 0, -1 when the kind is unknown, -2 for "arm" on a channel
 * that is not one of the arm's TSAs (0..2). */
int board_select_plant(board_t *b, int c, const char *kind);
/* Forces channel c to turn at omega (rad/s) and to hold exactly at stop_turns once it gets
 * there (the step that would pass it lands on it); NaN stop_turns: no target. */
void board_plan_stop(board_t *b, int c, double omega_rad_s, double stop_turns);
void board_truth_flush(board_t *b);
/* The CS line of channel c's G2 as an ADC conversion samples it now (driver_g2.h). */
double board_cs_volts(board_t *b, int c);

#endif
