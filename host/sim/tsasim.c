/* tsasim: the simulated TSA controller board.
 *
 * Loads the unmodified firmware ELF into libsimavr as an ATmega2560, wires four motor/TSA plants
 * to its PWM and encoder pins (board.c), bridges UART0 to a TCP socket and/or a pty
 * (uart_bridge.c) and takes JSON-line commands on stdin, answering on stdout
 * (docs/simulator.md). Exits when stdin closes or its parent dies. */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <time.h>
#include <unistd.h>

#include "avr_eeprom.h"
#include "avr_extint.h"
#include "avr_ioport.h"
#include "analog.h"
#include "imu_bno080.h"
#include "hx711.h"
#include "avr_uart.h"
#include "board.h"
#include "json_lite.h"
#include "sim_avr.h"
#include "sim_cycle_timers.h"
#include "sim_elf.h"
#include "sim_interrupts.h"
#include "sim_time.h"
#include "sim_vcd_file.h"
#include "uart_bridge.h"

#define TSASIM_VERSION "1"
#define MAX_WAITS 32
#define MAX_SETS 64
#define EEPROM_BYTES 4096

typedef struct {
    long id;
    avr_cycle_count_t target;
} pending_wait_t;

typedef struct {
    /* options */
    const char *elf_path, *eeprom_path, *vcd_path, *truth_path, *truth_csv_path, *url_file;
    const char *mcu;
    uint32_t freq;
    int port, want_pty;
    /* speed cap: at most this many simulated seconds per wall second (0: as fast as possible),
     * measured from (cap_wall0, cap_sim0), the moment the cap was set */
    double speed_cap, cap_wall0, cap_sim0;
    /* host pacing: with a host connected, simulated time runs at most host_lead_s past the last
     * bytes it sent (0: off); the pauses are counted (paused_wall_s) */
    double host_lead_s, paused_wall_s;
    unsigned long long pauses;
    int in_pause;
    double step_us, truth_rate_hz, supply_V;
    char *sets[MAX_SETS];
    int n_sets;
    char *plants[MAX_SETS];   /* --plant C=KIND */
    int n_plants;
    const char *crash_policy; /* "halt" or "reset" */
    double crash_reset_ms;
    /* runtime */
    avr_t *avr;
    board_t board;
    analog_t analog;
    bno080_t imu;
    hx711_t hx711;
    uart_bridge_t uart;
    avr_vcd_t vcd;
    int vcd_on;
    FILE *ctl;
    char line[8192];
    size_t line_len;
    pending_wait_t waits[MAX_WAITS];
    int n_waits;
    int quit;
    int last_state;
    avr_cycle_count_t halted_at;
    uint32_t crashes;
    double wall_start;
    avr_cycle_count_t service_cycles;
    int wired[BOARD_CHANNELS]; /* analog input each channel's sensor feeds (-1: none) */
} sim_t;

static sim_t S;
static volatile sig_atomic_t stop_signal; /* SIGTERM (also sent when the parent dies), SIGINT, SIGHUP */

static void on_stop_signal(int sig) { stop_signal = sig; }

static double wall_now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void logger(avr_t *avr, const int level, const char *fmt, va_list ap) {
    if (!avr || level <= avr->log) vfprintf(stderr, fmt, ap);
}

static void die(const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "tsasim: ");
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    exit(2);
}

/* ---- control replies ---- */

static void ctl_printf(const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vfprintf(S.ctl, fmt, ap);
    va_end(ap);
}
static void reply_error(long id, const char *fmt, ...) {
    char msg[600], q[1300];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    jl_quote(msg, q, sizeof q);
    ctl_printf("{\"id\":%ld,\"ok\":false,\"error\":%s}\n", id, q);
    fflush(S.ctl);
}

static const char *state_name(int st) {
    switch (st) {
    case cpu_Limbo: return "limbo";
    case cpu_Stopped: return "stopped";
    case cpu_Running: return "running";
    case cpu_Sleeping: return "sleeping";
    case cpu_Step: return "step";
    case cpu_StepDone: return "step_done";
    case cpu_Done: return "done";
    case cpu_Crashed: return "crashed";
    default: return "unknown";
    }
}

static double sim_s(void) { return board_sim_time_s(&S.board); }

static void event_cpu_state(int st) {
    ctl_printf("{\"event\":\"cpu_state\",\"state\":\"%s\",\"pc\":%u,\"sim_s\":%.9f}\n", state_name(st),
               (unsigned)S.avr->pc, sim_s());
    fflush(S.ctl);
}

/* ---- EEPROM image ---- */

static int eeprom_save(const char *path) {
    uint8_t buf[EEPROM_BYTES];
    uint32_t size = S.avr->e2end + 1;
    if (size > EEPROM_BYTES) size = EEPROM_BYTES;
    avr_eeprom_desc_t d = {.ee = buf, .offset = 0, .size = size};
    /* simavr 1.6 returns -1 from a successful EEPROM_GET: the size was checked above. */
    (void)avr_ioctl(S.avr, AVR_IOCTL_EEPROM_GET, &d);
    if (d.ee != buf) memcpy(buf, d.ee, size); /* some simavr versions hand back a pointer */
    char tmp[1024];
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    FILE *f = fopen(tmp, "wb");
    if (!f) return -1;
    size_t n = fwrite(buf, 1, size, f);
    if (fclose(f) != 0 || n != size) return -1;
    return rename(tmp, path);
}

static void eeprom_load(const char *path) {
    uint8_t buf[EEPROM_BYTES];
    FILE *f = fopen(path, "rb");
    if (!f) return; /* first run: the ELF's .eeprom (if any) or erased cells */
    size_t n = fread(buf, 1, sizeof buf, f);
    fclose(f);
    uint32_t size = S.avr->e2end + 1;
    if (n > size) n = size;
    if (!n) return;
    avr_eeprom_desc_t d = {.ee = buf, .offset = 0, .size = (uint32_t)n};
    avr_ioctl(S.avr, AVR_IOCTL_EEPROM_SET, &d);
}

/* ---- the arm's BNO080 on the TWI bus ---- */

static void imu_orientation(void *ctx, double q[4]) { plant_arm_quaternion(ctx, q); }

/* The IMU is on the bus while a channel carries the arm and imu_present is set. */
static void imu_sync(void) {
    const arm_params_t *ap = &S.board.arm.ap;
    bno080_config_t cfg;
    cfg.present = S.board.arm.attached != 0 && ap->imu_present != 0.0;
    cfg.address = (uint8_t)ap->imu_address;
    cfg.noise_deg = ap->imu_noise_deg;
    cfg.noise_tau_s = ap->imu_noise_tau_s;
    cfg.noise_seed = (uint64_t)ap->imu_noise_seed;
    cfg.boot_s = ap->imu_boot_ms * 1e-3;
    bno080_configure(&S.imu, &cfg);
}

/* ---- plant sensors on the analog inputs ---- */

static double channel_sensor_volts(void *ctx, const board_t *b) {
    (void)b;
    channel_t *ch = ctx;
    return ch->ops->sensor_volts ? ch->ops->sensor_volts(ch->plant) : 0.0;
}

static double cs_line_volts(void *ctx, const board_t *b) {
    const channel_t *ch = ctx;
    return board_cs_volts((board_t *)b, ch->index);
}

static analog_source_t *sensor_source(int code) {
    if (code >= PLANT_SENSOR_ADS && code < PLANT_SENSOR_ADS + ANALOG_ADS_INPUTS) return &S.analog.ads[code - PLANT_SENSOR_ADS];
    if (code >= 0 && code < ANALOG_ADC_PINS) return &S.analog.adc[code];
    return NULL;
}

/* Connects each channel's sensor (finger: an ADC pin, TCS: an ADS1115 input) to its analog
 * input. Only changes are applied (a channel whose plant or sensor input changed claims its
 * input, even from another channel), so an explicit "analog" command keeps its source until
 * then. An input a channel gives up goes to another channel whose sensor is on it, else 0 V. */
static void rewire_sensors(void) {
    for (int c = 0; c < BOARD_CHANNELS; c++) {
        channel_t *ch = &S.board.ch[c];
        int want = ch->ops->sensor_input ? ch->ops->sensor_input(ch->plant) : -1;
        if (want == S.wired[c]) continue;
        analog_source_t *old = sensor_source(S.wired[c]), *src = sensor_source(want);
        if (old && old->mode == ANALOG_CALLBACK && old->ctx == ch) {
            old->mode = ANALOG_CONSTANT;
            old->volts = 0.0;
            old->fn = NULL;
            old->ctx = NULL;
            for (int k = 0; k < BOARD_CHANNELS; k++) {
                if (k != c && S.wired[k] == S.wired[c]) {
                    old->mode = ANALOG_CALLBACK;
                    old->fn = channel_sensor_volts;
                    old->ctx = &S.board.ch[k];
                    break;
                }
            }
        }
        if (src) {
            src->mode = ANALOG_CALLBACK;
            src->fn = channel_sensor_volts;
            src->ctx = ch;
        }
        S.wired[c] = want;
    }
    imu_sync();
}

/* An SCP channel's sense resistor voltage (0 V once the channel has another plant). */
static double scp_sense_volts(void *ctx, const board_t *b) {
    (void)b;
    channel_t *ch = ctx;
    return ch->ops == &plant_scp_ops ? plant_scp_sense_volts(&ch->scp) : 0.0;
}

/* A compliant SCP TCS channel's divider voltage (0 V once the channel has another plant). */
static double scp_tcs_sense_volts(void *ctx, const board_t *b) {
    (void)b;
    channel_t *ch = ctx;
    return ch->ops == &plant_scp_tcs_ops ? plant_scp_tcs_sense_volts(&ch->scp_tcs) : 0.0;
}

static int select_plant(int c, const char *kind, char *err, size_t err_len) {
    int rc = board_select_plant(&S.board, c, kind);
    if (rc == -2) {
        snprintf(err, err_len, "plant \"arm\" is for the arm's TSAs, channels 0..%d (TSAs 1..%d); channel %d is not one",
                 BOARD_ARM_CHANNELS - 1, BOARD_ARM_CHANNELS, c);
        return -1;
    }
    if (rc) {
        snprintf(err, err_len, "unknown plant kind \"%s\"; allowed: %s", kind, BOARD_PLANT_KINDS);
        return -1;
    }
    /* the new plant claims its input even when it is the old one's (a new sensor) */
    channel_t *ch = &S.board.ch[c];
    int want = ch->ops->sensor_input ? ch->ops->sensor_input(ch->plant) : -1;
    if (want == S.wired[c] && want >= 0) {
        analog_source_t *src = sensor_source(want);
        src->mode = ANALOG_CALLBACK;
        src->fn = channel_sensor_volts;
        src->ctx = ch;
    }
    rewire_sensors();
    if (ch->ops == &plant_scp_ops) { /* its second sensor: the sense resistor on an ADC pin */
        analog_source_t *sense = &S.analog.adc[(int)ch->scp.sp.sense_adc_pin];
        sense->mode = ANALOG_CALLBACK;
        sense->fn = scp_sense_volts;
        sense->ctx = ch;
    }
    if (ch->ops == &plant_scp_tcs_ops) { /* its second sensor: the divider on an ADC pin */
        analog_source_t *sense = &S.analog.adc[(int)ch->scp_tcs.sp.sense_adc_pin];
        sense->mode = ANALOG_CALLBACK;
        sense->fn = scp_tcs_sense_volts;
        sense->ctx = ch;
    }
    return 0;
}

/* "--plant 3=tcs" */
static void apply_cli_plant(const char *spec) {
    char err[300];
    if (!(spec[0] >= '0' && spec[0] < '0' + BOARD_CHANNELS && spec[1] == '='))
        die("--plant %s: expected CHANNEL=KIND, channel 0..%d, kind one of %s", spec, BOARD_CHANNELS - 1, BOARD_PLANT_KINDS);
    if (select_plant(spec[0] - '0', spec + 2, err, sizeof err)) die("--plant %s: %s", spec, err);
}

/* ---- parameters ---- */

/* Applies "name=value" to channel c, or when c < 0 to every channel whose plant has it (an error
 * only if none has it). */
static int apply_param(int c, const char *name, double value, char *err, size_t err_len) {
    int lo = c < 0 ? 0 : c, hi = c < 0 ? BOARD_CHANNELS - 1 : c, applied = 0;
    if (strcmp(name, "supply_V") == 0) {
        if (!(value >= 0 && value <= 60)) { snprintf(err, err_len, "supply_V must be in [0, 60], got %g", value); return -1; }
        S.board.supply_V = value;
        return 0;
    }
    for (int i = lo; i <= hi; i++) {
        channel_t *ch = &S.board.ch[i];
        if (strcmp(name, "cpr") == 0) {
            if (!(value >= 4 && value <= 1e6)) { snprintf(err, err_len, "cpr must be in [4, 1e6], got %g", value); return -1; }
            ch->enc.cpr = value;
            continue;
        }
        if (strcmp(name, "invert") == 0) { ch->enc.invert = value != 0; continue; }
        plant_param_t drv[8];
        int nd = driver_g2_param_table(&ch->g2, drv, 8);
        const plant_param_t *dp = plant_find_param(drv, nd, name);
        if (dp) {
            if (!(value >= dp->min && value <= dp->max)) {
                snprintf(err, err_len, "%s must be in [%g, %g], got %g", name, dp->min, dp->max, value);
                return -1;
            }
            *dp->value = !strcmp(name, "driver") ? floor(value) : value;
            continue;
        }
        plant_param_t table[PLANT_MAX_PARAMS];
        int n = ch->ops->params(ch->plant, table, PLANT_MAX_PARAMS);
        const plant_param_t *p = plant_find_param(table, n, name);
        if (!p && c < 0 && (i < hi || applied)) continue; /* another channel's kind has it */
        if (!p) {
            int k = snprintf(err, err_len, "unknown parameter \"%s\"; allowed: supply_V, cpr, invert", name);
            for (int j = 0; j < n && k > 0 && (size_t)k < err_len; j++)
                k += snprintf(err + k, err_len - (size_t)k, ", %s", table[j].name);
            return -1;
        }
        if (!(value >= p->min && value <= p->max)) {
            snprintf(err, err_len, "%s must be in [%g, %g], got %g", name, p->min, p->max, value);
            return -1;
        }
        double old = *p->value;
        *p->value = value;
        if (ch->ops->validate(ch->plant, err, err_len)) { *p->value = old; return -1; }
        applied = 1;
    }
    return 0;
}

/* "--set 2.damping_Nms=0.02" or "--set damping_Nms=0.02" (every channel). */
static void apply_cli_set(const char *spec) {
    char name[64], err[600];
    int c = -1;
    const char *eq = strchr(spec, '=');
    if (!eq) die("--set %s: expected [CHANNEL.]NAME=VALUE", spec);
    const char *nm = spec;
    if (spec[0] >= '0' && spec[0] <= '9' && spec[1] == '.') { c = spec[0] - '0'; nm = spec + 2; }
    if (c >= BOARD_CHANNELS) die("--set %s: channel must be 0..%d", spec, BOARD_CHANNELS - 1);
    size_t len = (size_t)(eq - nm);
    if (len == 0 || len >= sizeof name) die("--set %s: bad name", spec);
    memcpy(name, nm, len);
    name[len] = '\0';
    char *end;
    double v = strtod(eq + 1, &end);
    if (end == eq + 1 || *end) die("--set %s: value is not a number", spec);
    if (apply_param(c, name, v, err, sizeof err)) die("--set %s: %s", spec, err);
}

static void print_params(long id, int c) {
    channel_t *ch = &S.board.ch[c];
    plant_param_t table[PLANT_MAX_PARAMS];
    int n = ch->ops->params(ch->plant, table, PLANT_MAX_PARAMS);
    ctl_printf("{\"id\":%ld,\"ok\":true,\"channel\":%d,\"kind\":\"%s\",\"params\":{", id, c, ch->ops->kind);
    for (int i = 0; i < n; i++) ctl_printf("\"%s\":%.17g,", table[i].name, *table[i].value);
    plant_param_t drv[8];
    int nd = driver_g2_param_table(&ch->g2, drv, 8);
    for (int i = 0; i < nd; i++) ctl_printf("\"%s\":%.17g,", drv[i].name, *drv[i].value);
    ctl_printf("\"cpr\":%.17g,\"invert\":%d,\"supply_V\":%.17g,\"plant_step_s\":%.17g}}\n", ch->enc.cpr,
               ch->enc.invert, S.board.supply_V, (double)S.board.step_cycles / S.avr->frequency);
    fflush(S.ctl);
}

/* ---- commands ---- */

static int get_channel(const jl_object_t *o, long id, int *c) {
    const jl_field_t *f = jl_get(o, "channel");
    if (!f || f->kind != JL_NUMBER || f->number != floor(f->number) || f->number < 0 ||
        f->number >= BOARD_CHANNELS) {
        reply_error(id, "\"channel\" must be an integer 0..%d", BOARD_CHANNELS - 1);
        return -1;
    }
    *c = (int)f->number;
    return 0;
}

static void reply_ok_time(long id) {
    ctl_printf("{\"id\":%ld,\"ok\":true,\"sim_s\":%.9f,\"cycle\":%llu}\n", id, sim_s(),
               (unsigned long long)S.avr->cycle);
    fflush(S.ctl);
}

static void do_reset(void) {
    avr_cycle_count_t cycle = S.avr->cycle;
    avr_reset(S.avr);
    /* Simulated time is the board's clock: it does not restart with the CPU. */
    if (S.avr->cycle < cycle) S.avr->cycle = cycle;
}

static void cmd_stats(long id) {
    uart_bridge_t *u = &S.uart;
    double wall = wall_now() - S.wall_start;
    ctl_printf("{\"id\":%ld,\"ok\":true,\"sim_s\":%.9f,\"wall_s\":%.6f,\"speed_ratio\":%.6g,\"speed_cap\":%.6g,\"host_lead_s\":%.6g,\"host_pauses\":%llu,\"host_paused_wall_s\":%.6f,"
               "\"cpu_state\":\"%s\",\"pc\":%u,\"resets\":%u,\"watchdog_resets\":%u,\"crashes\":%u,"
               "\"plant_steps\":%llu,\"uart\":{\"to_avr\":%llu,\"from_avr\":%llu,\"tx_dropped\":%llu,"
               "\"rx_buffered\":%zu,\"connections\":%llu,\"xoff\":%d,\"cycles_per_byte\":%llu,\"simavr_cycles_per_byte\":%llu,"
               "\"rx_latency_max_cycles\":%llu,\"rx_latency_mean_cycles\":%.3f,\"rx_vectors\":%llu,"
               "\"offer_to_vector_max_cycles\":%llu,\"tx_unheard\":%llu,\"feed_waits\":%llu,\"vectors_requeued\":%llu,\"timing_fixes\":%llu},\"edges\":[",
               id, sim_s(), wall, wall > 0 ? sim_s() / wall : 0.0, S.speed_cap, S.host_lead_s, S.pauses, S.paused_wall_s,
               state_name(S.avr->state),
               (unsigned)S.avr->pc, S.board.resets, S.board.watchdog_resets, S.crashes,
               (unsigned long long)S.board.plant_steps, (unsigned long long)u->bytes_to_avr,
               (unsigned long long)u->bytes_from_avr, (unsigned long long)u->tx_dropped, u->rx.len,
               (unsigned long long)u->connections, u->xoff,
               (unsigned long long)uart_bridge_cycles_per_byte(u),
               (unsigned long long)(u->uart ? u->uart->cycles_per_byte : 0), (unsigned long long)u->latency_max_cycles,
               u->latency_count ? (double)u->latency_sum_cycles / (double)u->latency_count : 0.0,
               (unsigned long long)u->latency_count, (unsigned long long)u->offer_to_vector_max_cycles,
               (unsigned long long)u->tx_unheard, (unsigned long long)u->feed_waits,
               (unsigned long long)u->vectors_requeued, (unsigned long long)u->uart_timing_fixes);
    for (int i = 0; i < BOARD_CHANNELS; i++)
        ctl_printf(i ? ",%llu" : "%llu", (unsigned long long)S.board.ch[i].enc.edges);
    ctl_printf("],\"min_edge_gap_cycles\":[");
    for (int i = 0; i < BOARD_CHANNELS; i++)
        ctl_printf(i ? ",%llu" : "%llu", (unsigned long long)S.board.ch[i].enc.min_edge_gap_cycles);
    ctl_printf("],\"counts\":[");
    for (int i = 0; i < BOARD_CHANNELS; i++)
        ctl_printf(i ? ",%lld" : "%lld", (long long)S.board.ch[i].enc.count);
    ctl_printf("]}\n");
    fflush(S.ctl);
}

static void cmd_info(long id) {
    char q[300];
    ctl_printf("{\"id\":%ld,\"ok\":true,\"version\":\"%s\",\"url\":\"socket://127.0.0.1:%u\",\"port\":%u,",
               id, TSASIM_VERSION, S.uart.port, S.uart.port);
    jl_quote(S.uart.pty_path, q, sizeof q);
    ctl_printf("\"pty\":%s,\"mcu\":\"%s\",\"freq_hz\":%u,\"channels\":%d,\"plant_step_s\":%.9g,"
               "\"truth_period_s\":%.9g,",
               S.uart.pty_master >= 0 ? q : "null", S.avr->mmcu, S.avr->frequency, BOARD_CHANNELS,
               (double)S.board.step_cycles / S.avr->frequency,
               (double)S.board.truth_period_cycles / S.avr->frequency);
    jl_quote(S.truth_path ? S.truth_path : "", q, sizeof q);
    ctl_printf("\"plants\":[");
    for (int i = 0; i < BOARD_CHANNELS; i++) ctl_printf(i ? ",\"%s\"" : "\"%s\"", S.board.ch[i].ops->kind);
    ctl_printf("],\"truth_file\":%s,\"truth_fields\":[\"t_s\"", S.truth_path ? q : "null");
    for (int i = 0; i < BOARD_CHANNELS; i++)
        for (int j = 0; j < BOARD_TRUTH_PER_CHANNEL; j++)
            ctl_printf(",\"ch%d.%s\"", i, board_truth_channel_field(j));
    ctl_printf("]}\n");
    fflush(S.ctl);
}

/* {"cmd":"imu"}: the BNO080's state and counters; "reset": true power-cycles it, "nak": n refuses
 * its next n address phases, "sleep": true puts it to sleep as the executable channel's sleep
 * command does (it acknowledges but sends no reports: a silent part), false wakes it (fault
 * injection for drivers). */
static void cmd_imu(long id, const jl_object_t *o) {
    bno080_t *d = &S.imu;
    const jl_field_t *r = jl_get(o, "reset"), *n = jl_get(o, "nak"), *sl = jl_get(o, "sleep");
    if (r && r->kind != JL_BOOL) { reply_error(id, "imu: \"reset\" must be true or false"); return; }
    if (sl && sl->kind != JL_BOOL) { reply_error(id, "imu: \"sleep\" must be true or false"); return; }
    if (n && !(n->kind == JL_NUMBER && n->number >= 0 && n->number <= 1e6 && n->number == floor(n->number))) {
        reply_error(id, "imu: \"nak\" must be an integer 0..1000000 (address phases to refuse)");
        return;
    }
    if (r && r->number != 0) {
        if (!d->cfg.present) { reply_error(id, "imu: no BNO080 on the bus (no arm channel, or imu_present = 0)"); return; }
        bno080_reset(d, 1);
    }
    if (n) d->nak_next = (uint32_t)n->number;
    if (sl) d->sleeping = sl->number != 0;
    ctl_printf("{\"id\":%ld,\"ok\":true,\"state\":\"%s\",\"address\":%u,\"reset_cause\":%u,\"sleeping\":%d,"
               "\"features\":{\"rotation_vector_us\":%u,\"game_rotation_vector_us\":%u},\"queued\":%d,"
               "\"quaternion\":[%.9g,%.9g,%.9g,%.9g],\"transactions\":%llu,\"naks\":%llu,\"nak_pending\":%u,"
               "\"reads\":%llu,\"writes\":%llu,\"write_errors\":%llu,\"bytes_read\":%llu,\"cargos_read\":%llu,"
               "\"reports\":%llu,\"dropped\":%llu,\"unknown\":%llu,\"resets\":%llu,\"sim_s\":%.9f}\n",
               id, bno080_state_name(d->state), d->cfg.address, d->reset_cause, d->sleeping,
               d->feature[0].interval_us, d->feature[1].interval_us, d->count, d->last_q[0], d->last_q[1],
               d->last_q[2], d->last_q[3], (unsigned long long)d->transactions, (unsigned long long)d->naks,
               d->nak_next, (unsigned long long)d->reads, (unsigned long long)d->writes,
               (unsigned long long)d->write_errors, (unsigned long long)d->bytes_read,
               (unsigned long long)d->cargos_read, (unsigned long long)d->reports, (unsigned long long)d->dropped,
               (unsigned long long)d->unknown, (unsigned long long)d->resets, sim_s());
    fflush(S.ctl);
}

/* {"cmd":"analog","input":"adc0"|"ads0".., then "volts": V (constant) or "channel": c,
 * "offset_V", "V_per_turn" (linear in that channel's true turns); with an ADS1115 input also
 * "present": false takes the part off the bus (its address NACKed), true puts it back; no field:
 * just report. */
static void cmd_analog(long id, const jl_object_t *o) {
    const jl_field_t *in = jl_get(o, "input");
    if (!in || in->kind != JL_STRING) { reply_error(id, "analog needs \"input\": \"adc0\"..\"adc15\" or \"ads0\"..\"ads3\""); return; }
    analog_source_t *src = analog_find(&S.analog, in->str);
    if (!src) { reply_error(id, "unknown analog input \"%s\"; allowed: adc0..adc15 (ATmega ADC pins), ads0..ads3 (ADS1115 AIN0..3)", in->str); return; }
    const jl_field_t *v = jl_get(o, "volts"), *c = jl_get(o, "channel"), *pr = jl_get(o, "present");
    if (pr && (pr->kind != JL_BOOL || strncmp(in->str, "ads", 3) != 0)) {
        reply_error(id, "\"present\" (true/false) is for the ADS1115's inputs ads0..ads3");
        return;
    }
    if (pr) S.analog.ads_absent = pr->number == 0;
    if (v && c) { reply_error(id, "give either \"volts\" (constant) or \"channel\" (linear in its turns), not both"); return; }
    if (v) {
        if (v->kind != JL_NUMBER || !(fabs(v->number) <= 10)) { reply_error(id, "volts must be a number within +-10"); return; }
        src->mode = ANALOG_CONSTANT;
        src->volts = v->number;
    } else if (c) {
        int ch;
        if (get_channel(o, id, &ch)) return;
        const jl_field_t *off = jl_get(o, "offset_V"), *gain = jl_get(o, "V_per_turn");
        src->mode = ANALOG_LINEAR_TURNS;
        src->channel = ch;
        src->offset_V = (off && off->kind == JL_NUMBER) ? off->number : 0.0;
        src->V_per_turn = (gain && gain->kind == JL_NUMBER) ? gain->number : 0.0;
    }
    ctl_printf("{\"id\":%ld,\"ok\":true,\"input\":\"%s\",\"mode\":%d,\"volts_now\":%.9g,\"adc_conversions\":%llu,"
               "\"ads_conversions\":%llu,\"ads_transactions\":%llu,\"ads_present\":%s}\n",
               id, in->str, (int)src->mode, analog_source_volts(src, &S.board),
               (unsigned long long)S.analog.adc_conversions, (unsigned long long)S.analog.ads_conversions,
               (unsigned long long)S.analog.ads_transactions, S.analog.ads_absent ? "false" : "true");
    fflush(S.ctl);
}

static void handle_line(const char *text) {
    jl_object_t o;
    char err[600];
    long id = -1;
    if (jl_parse(text, &o, err, sizeof err)) { reply_error(-1, "bad control line: %s", err); return; }
    const jl_field_t *fid = jl_get(&o, "id");
    if (fid && fid->kind == JL_NUMBER) id = (long)fid->number;
    const jl_field_t *fc = jl_get(&o, "cmd");
    if (!fc || fc->kind != JL_STRING) { reply_error(id, "missing \"cmd\" string"); return; }
    const char *cmd = fc->str;
    int c;

    if (strcmp(cmd, "ping") == 0 || strcmp(cmd, "time") == 0) {
        reply_ok_time(id);
    } else if (strcmp(cmd, "info") == 0) {
        cmd_info(id);
    } else if (strcmp(cmd, "wait") == 0) {
        const jl_field_t *d = jl_get(&o, "sim_s"), *u = jl_get(&o, "until_s");
        double target_s;
        if (d && d->kind == JL_NUMBER && d->number >= 0) target_s = sim_s() + d->number;
        else if (u && u->kind == JL_NUMBER && u->number >= 0) target_s = u->number;
        else { reply_error(id, "wait needs \"sim_s\" (seconds from now, >= 0) or \"until_s\" (absolute)"); return; }
        if (S.n_waits >= MAX_WAITS) { reply_error(id, "too many pending waits (max %d)", MAX_WAITS); return; }
        S.waits[S.n_waits].id = id;
        S.waits[S.n_waits].target = (avr_cycle_count_t)ceil(target_s * S.avr->frequency);
        S.n_waits++;
    } else if (strcmp(cmd, "reset") == 0) {
        do_reset();
        reply_ok_time(id);
    } else if (strcmp(cmd, "set") == 0) {
        const jl_field_t *f = jl_get(&o, "channel");
        c = -1;
        if (f && f->kind != JL_NULL && get_channel(&o, id, &c)) return;
        for (int i = 0; i < o.count; i++) {
            const jl_field_t *p = &o.field[i];
            if (!strcmp(p->key, "cmd") || !strcmp(p->key, "id") || !strcmp(p->key, "channel")) continue;
            if (p->kind != JL_NUMBER && p->kind != JL_BOOL) { reply_error(id, "%s must be a number", p->key); return; }
            if (apply_param(c, p->key, p->number, err, sizeof err)) { rewire_sensors(); reply_error(id, "%s", err); return; }
        }
        rewire_sensors();
        reply_ok_time(id);
    } else if (strcmp(cmd, "params") == 0) {
        if (get_channel(&o, id, &c)) return;
        print_params(id, c);
    } else if (strcmp(cmd, "stall") == 0) {
        if (get_channel(&o, id, &c)) return;
        const jl_field_t *on = jl_get(&o, "on");
        if (!on || on->kind != JL_BOOL) { reply_error(id, "stall needs \"on\": true or false"); return; }
        S.board.ch[c].ops->set_stall(S.board.ch[c].plant, on->number != 0);
        reply_ok_time(id);
    } else if (strcmp(cmd, "speed") == 0) {
        if (get_channel(&o, id, &c)) return;
        const jl_field_t *r = jl_get(&o, "rev_s");
        if (!r || (r->kind != JL_NUMBER && r->kind != JL_NULL)) {
            reply_error(id, "speed needs \"rev_s\": a number (forced shaft speed) or null (back to the dynamics)");
            return;
        }
        if (r->kind == JL_NUMBER && !(fabs(r->number) <= 1000)) { reply_error(id, "rev_s must be within +-1000"); return; }
        const jl_field_t *u = jl_get(&o, "until_turns");
        double stop = NAN;
        if (u && u->kind != JL_NULL) {
            channel_t *ch = &S.board.ch[c];
            double now = ch->ops->shaft_angle_rad(ch->plant) / 6.283185307179586;
            if (u->kind != JL_NUMBER || r->kind != JL_NUMBER || !(fabs(u->number) <= 1e6)) {
                reply_error(id, "until_turns must be a number (the shaft angle in turns to stop at) with a numeric rev_s");
                return;
            }
            if (!((u->number - now) * r->number > 0) && u->number != now) {
                reply_error(id, "rev_s %g turns away from until_turns %g (the shaft is at %.6g turns): give rev_s the sign of the move",
                            r->number, u->number, now);
                return;
            }
            stop = u->number;
        }
        board_plan_stop(&S.board, c, r->kind == JL_NULL ? NAN : r->number * 6.283185307179586, stop);
        reply_ok_time(id);
    } else if (strcmp(cmd, "truth_flush") == 0) {
        board_truth_flush(&S.board);
        ctl_printf("{\"id\":%ld,\"ok\":true,\"records\":%llu,\"sim_s\":%.9f}\n", id,
                   (unsigned long long)S.board.truth_records, sim_s());
        fflush(S.ctl);
    } else if (strcmp(cmd, "stats") == 0) {
        cmd_stats(id);
        const jl_field_t *r = jl_get(&o, "reset_latency");
        if (r && r->kind == JL_BOOL && r->number != 0) {
            /* start a new latency measurement window */
            S.uart.latency_max_cycles = S.uart.latency_sum_cycles = S.uart.latency_count = 0;
            S.uart.offer_to_vector_max_cycles = 0;
        }
    } else if (strcmp(cmd, "hx711") == 0) {
        const hx711_t *h = &S.hx711;
        ctl_printf("{\"id\":%ld,\"ok\":true,\"conversions\":%llu,\"reads\":%llu,\"short_reads\":%llu,"
                   "\"power_downs\":%llu,\"gain\":%d,\"channel_b\":%d,\"dout\":%d,\"last_code\":%ld}\n", id,
                   (unsigned long long)h->conversions, (unsigned long long)h->reads,
                   (unsigned long long)h->short_reads, (unsigned long long)h->power_downs, h->gain, h->channel_b,
                   h->dout, (long)h->data);
        fflush(S.ctl);
    } else if (strcmp(cmd, "eeprom_save") == 0) {
        const jl_field_t *p = jl_get(&o, "path");
        const char *path = (p && p->kind == JL_STRING) ? p->str : S.eeprom_path;
        if (!path) { reply_error(id, "no EEPROM image file: give \"path\" or start with --eeprom"); return; }
        if (eeprom_save(path)) { reply_error(id, "could not write EEPROM image %s: %s", path, strerror(errno)); return; }
        reply_ok_time(id);
    } else if (strcmp(cmd, "crash_policy") == 0) {
        const jl_field_t *p = jl_get(&o, "policy");
        if (!p || p->kind != JL_STRING || (strcmp(p->str, "halt") && strcmp(p->str, "reset"))) {
            reply_error(id, "crash_policy needs \"policy\": \"halt\" or \"reset\"");
            return;
        }
        S.crash_policy = strcmp(p->str, "halt") == 0 ? "halt" : "reset";
        reply_ok_time(id);
    } else if (strcmp(cmd, "speed_cap") == 0) {
        const jl_field_t *x = jl_get(&o, "sim_per_wall");
        if (!x || !((x->kind == JL_NUMBER && x->number >= 0 && x->number <= 1000) || x->kind == JL_NULL)) {
            reply_error(id, "speed_cap needs \"sim_per_wall\": a number in [0, 1000] (simulated s per wall s) "
                            "or 0/null (as fast as possible)");
            return;
        }
        const jl_field_t *lead = jl_get(&o, "host_lead_s");
        if (lead && !(lead->kind == JL_NUMBER && lead->number >= 0 && lead->number <= 3600)) {
            reply_error(id, "speed_cap: \"host_lead_s\" must be a number in [0, 3600] (0: never pause)");
            return;
        }
        if (lead) S.host_lead_s = lead->number;
        S.speed_cap = x->kind == JL_NUMBER ? x->number : 0.0;
        S.cap_wall0 = wall_now(); /* the cap counts from now: no burst to catch up, no debt */
        S.cap_sim0 = sim_s();
        reply_ok_time(id);
    } else if (strcmp(cmd, "analog") == 0) {
        cmd_analog(id, &o);
    } else if (strcmp(cmd, "imu") == 0) {
        cmd_imu(id, &o);
    } else if (strcmp(cmd, "shaft") == 0) {
        if (get_channel(&o, id, &c)) return;
        channel_t *ch = &S.board.ch[c];
        double t[PLANT_TRUTH_COUNT];
        ch->ops->truth(ch->plant, t);
        ctl_printf("{\"id\":%ld,\"ok\":true,\"channel\":%d,\"kind\":\"%s\",\"turns\":%.17g,\"omega_rad_s\":%.17g,"
                   "\"sim_s\":%.9f}\n", id, c, ch->ops->kind, ch->ops->shaft_angle_rad(ch->plant) / 6.283185307179586,
                   t[PLANT_TRUTH_OMEGA_RAD_S], sim_s());
        fflush(S.ctl);
    } else if (strcmp(cmd, "plant") == 0) {
        if (get_channel(&o, id, &c)) return;
        const jl_field_t *k = jl_get(&o, "kind");
        if (!k || k->kind != JL_STRING) { reply_error(id, "plant needs \"kind\": one of %s", BOARD_PLANT_KINDS); return; }
        if (select_plant(c, k->str, err, sizeof err)) { reply_error(id, "%s", err); return; }
        print_params(id, c);
    } else if (strcmp(cmd, "quit") == 0) {
        reply_ok_time(id);
        S.quit = 1;
    } else {
        reply_error(id, "unknown cmd \"%s\"; allowed: ping time info wait reset set params stall speed "
                        "truth_flush stats hx711 eeprom_save crash_policy speed_cap analog imu plant shaft quit", cmd);
    }
}

static void service_control(void) {
    for (;;) {
        struct pollfd p = {.fd = 0, .events = POLLIN};
        if (poll(&p, 1, 0) <= 0) break;
        char buf[4096];
        ssize_t n = read(0, buf, sizeof buf);
        if (n <= 0) { S.quit = 1; return; } /* parent closed our stdin */
        for (ssize_t i = 0; i < n; i++) {
            char ch = buf[i];
            if (ch == '\n') {
                S.line[S.line_len] = '\0';
                if (S.line_len) handle_line(S.line);
                S.line_len = 0;
            } else if (S.line_len + 1 < sizeof S.line) {
                S.line[S.line_len++] = ch;
            }
        }
        if (S.quit) return;
    }
}

static void service_waits(void) {
    for (int i = 0; i < S.n_waits;) {
        if (S.avr->cycle >= S.waits[i].target) {
            reply_ok_time(S.waits[i].id);
            S.waits[i] = S.waits[--S.n_waits];
        } else {
            i++;
        }
    }
}

static void service(void) {
    uart_bridge_service(&S.uart);
    service_control();
    service_waits();
    if (S.speed_cap > 0) {
        double ahead = (sim_s() - S.cap_sim0) / S.speed_cap - (wall_now() - S.cap_wall0);
        /* Behind the cap (the simulator was descheduled, or is slower than the cap): make up at
         * most 20 ms of wall time, so a stall is not followed by a burst above the cap that the
         * host, stalled by the same load, cannot follow. */
        if (ahead < -0.02) S.cap_wall0 -= ahead + 0.02;
        if (ahead > 0.002) {
            struct timespec ts = {0, (long)(fmin(ahead, 0.05) * 1e9)};
            nanosleep(&ts, NULL);
        }
    }
}

static void on_board_reset(void *ctx) {
    (void)ctx;
    uart_bridge_after_reset(&S.uart);
    analog_after_reset(&S.analog);
    bno080_after_avr_reset(&S.imu);
    hx711_after_reset(&S.hx711);
}

/* The CPU sleeps between interrupts; simavr would usleep() to mimic real time here. */
static void sleep_hook(avr_t *avr, avr_cycle_count_t how_long) {
    (void)avr; (void)how_long;
}

static void usage(void) {
    fprintf(stderr,
            "usage: tsasim --elf FILE [options]\n"
            "  --port N             UART0 TCP port on 127.0.0.1 (0: pick a free one; default 0)\n"
            "  --pty                also expose UART0 as a pseudo-terminal\n"
            "  --url-file FILE      write socket://127.0.0.1:PORT there once listening\n"
            "  --eeprom FILE        EEPROM image: loaded at start, saved at exit and on request\n"
            "  --vcd FILE           VCD trace of encoder, bridge and UART lines\n"
            "  --truth FILE         ground truth, binary float64 records (see docs/simulator.md)\n"
            "  --truth-csv FILE     the same records as CSV\n"
            "  --truth-rate HZ      ground-truth sample rate (default 1000)\n"
            "  --step-us US         plant step in simulated microseconds (default 20)\n"
            "  --freq HZ            CPU clock (default 16000000)\n"
            "  --supply V           bridge supply voltage (default 12)\n"
            "  --plant C=KIND       plant of channel C: motor_tsa (default), finger, tcs, arm (0..2), compliant; repeatable\n"
            "  --set [C.]NAME=VAL   override a plant constant (channel C or all), repeatable\n"
            "  --crash-policy P     halt (default) or reset: what the board does when the CPU crashes\n"
            "  --realtime           throttle to real time (the same as --speed 1)\n"
            "  --speed X            at most X simulated seconds per wall second (default 0: as fast as possible)\n"
            "  --host-lead S        with a host connected, run at most S simulated seconds past its last bytes\n"
            "                       (pauses while a stalled host is silent; default 0: never pause)\n"
            "  --print-pins         print the board's pin map as JSON and exit\n");
    exit(2);
}

static void parse_args(int argc, char **argv) {
    S.freq = 16000000;
    S.step_us = 20;
    S.truth_rate_hz = 1000;
    S.supply_V = 12;
    S.mcu = "atmega2560";
    S.crash_policy = "halt";
    S.crash_reset_ms = 16;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
#define NEED_ARG() do { if (i + 1 >= argc) die("%s needs a value", a); } while (0)
        if (!strcmp(a, "--elf")) { NEED_ARG(); S.elf_path = argv[++i]; }
        else if (!strcmp(a, "--port")) { NEED_ARG(); S.port = atoi(argv[++i]); }
        else if (!strcmp(a, "--pty")) S.want_pty = 1;
        else if (!strcmp(a, "--url-file")) { NEED_ARG(); S.url_file = argv[++i]; }
        else if (!strcmp(a, "--eeprom")) { NEED_ARG(); S.eeprom_path = argv[++i]; }
        else if (!strcmp(a, "--vcd")) { NEED_ARG(); S.vcd_path = argv[++i]; }
        else if (!strcmp(a, "--truth")) { NEED_ARG(); S.truth_path = argv[++i]; }
        else if (!strcmp(a, "--truth-csv")) { NEED_ARG(); S.truth_csv_path = argv[++i]; }
        else if (!strcmp(a, "--truth-rate")) { NEED_ARG(); S.truth_rate_hz = atof(argv[++i]); }
        else if (!strcmp(a, "--step-us")) { NEED_ARG(); S.step_us = atof(argv[++i]); }
        else if (!strcmp(a, "--freq")) { NEED_ARG(); S.freq = (uint32_t)atol(argv[++i]); }
        else if (!strcmp(a, "--supply")) { NEED_ARG(); S.supply_V = atof(argv[++i]); }
        else if (!strcmp(a, "--set")) { NEED_ARG(); if (S.n_sets < MAX_SETS) S.sets[S.n_sets++] = argv[++i]; }
        else if (!strcmp(a, "--plant")) { NEED_ARG(); if (S.n_plants < MAX_SETS) S.plants[S.n_plants++] = argv[++i]; }
        else if (!strcmp(a, "--crash-policy")) { NEED_ARG(); S.crash_policy = argv[++i]; }
        else if (!strcmp(a, "--realtime")) S.speed_cap = 1;
        else if (!strcmp(a, "--speed")) { NEED_ARG(); S.speed_cap = atof(argv[++i]); }
        else if (!strcmp(a, "--host-lead")) { NEED_ARG(); S.host_lead_s = atof(argv[++i]); }
        else if (!strcmp(a, "--print-pins")) { board_print_pin_map(stdout); exit(0); }
        else if (!strcmp(a, "--help") || !strcmp(a, "-h")) usage();
        else die("unknown option %s (try --help)", a);
    }
    if (!S.elf_path) die("--elf FILE is required");
    if (S.port < 0 || S.port > 65535) die("--port must be 0..65535");
    if (!(S.step_us >= 1 && S.step_us <= 1000)) die("--step-us must be in [1, 1000]");
    if (!(S.truth_rate_hz > 0 && S.truth_rate_hz <= 1e5)) die("--truth-rate must be in (0, 1e5]");
    if (S.freq < 1000000 || S.freq > 32000000) die("--freq must be in [1e6, 3.2e7]");
    if (!(S.supply_V >= 0 && S.supply_V <= 60)) die("--supply must be in [0, 60]");
    if (!(S.speed_cap >= 0 && S.speed_cap <= 1000)) die("--speed must be in [0, 1000] (0: as fast as possible)");
    if (!(S.host_lead_s >= 0 && S.host_lead_s <= 3600)) die("--host-lead must be in [0, 3600] s (0: off)");
    if (strcmp(S.crash_policy, "halt") && strcmp(S.crash_policy, "reset")) die("--crash-policy must be halt or reset");
}

static void setup_vcd(void) {
    if (avr_vcd_init(S.avr, S.vcd_path, &S.vcd, 1000)) die("cannot open VCD file %s", S.vcd_path);
    static const char *enc_names[8] = {"enc0_A", "enc0_B", "enc1_A", "enc1_B", "enc2_A", "enc2_B", "enc3_A", "enc3_B"};
    for (int i = 0; i < 8; i++)
        avr_vcd_add_signal(&S.vcd, avr_io_getirq(S.avr, AVR_IOCTL_IOPORT_GETIRQ('B'), i), 1, enc_names[i]);
    avr_vcd_add_signal(&S.vcd, avr_io_getirq(S.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), 8, "uart0_tx");
    avr_vcd_add_signal(&S.vcd, avr_io_getirq(S.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT), 8, "uart0_rx");
    struct { char port; int bit; const char *name; } bridge[] = {
        {'E', 3, "ch0_IN1"}, {'E', 4, "ch0_IN2"}, {'H', 3, "ch1_IN1"}, {'H', 4, "ch1_IN2"},
        {'L', 3, "ch2_IN1"}, {'L', 4, "ch2_IN2"}, {'E', 5, "ch3_IN1"}, {'H', 5, "ch3_IN2"},
    };
    for (size_t i = 0; i < sizeof bridge / sizeof bridge[0]; i++)
        avr_vcd_add_signal(&S.vcd, avr_io_getirq(S.avr, AVR_IOCTL_IOPORT_GETIRQ(bridge[i].port), bridge[i].bit), 1,
                           bridge[i].name);
    static const char *duty_names[2 * BOARD_CHANNELS] = {"ch0_in1_duty", "ch0_in2_duty", "ch1_in1_duty",
                                                         "ch1_in2_duty", "ch2_in1_duty", "ch2_in2_duty",
                                                         "ch3_in1_duty", "ch3_in2_duty"};
    for (int i = 0; i < 2 * BOARD_CHANNELS; i++) avr_vcd_add_signal(&S.vcd, S.board.trace_irq + i, 8, duty_names[i]);
    avr_vcd_start(&S.vcd);
    S.vcd_on = 1;
}

static void handle_cpu_state(void) {
    int st = S.avr->state;
    if (st != S.last_state && (st == cpu_Done || st == cpu_Crashed || S.last_state == cpu_Done ||
                               S.last_state == cpu_Crashed)) {
        event_cpu_state(st);
        if (st == cpu_Crashed || st == cpu_Done) {
            S.crashes++;
            S.halted_at = S.avr->cycle;
        }
    }
    S.last_state = st;
}

int main(int argc, char **argv) {
    /* Exit (cleanly: the EEPROM image is saved) when the parent dies or asks us to stop. */
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_stop_signal;
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGHUP, &sa, NULL);
    prctl(PR_SET_PDEATHSIG, SIGTERM);
    signal(SIGPIPE, SIG_IGN);
    parse_args(argc, argv);
    /* stdout carries the control replies only: simavr's own prints go to stderr. */
    int ctl_fd = dup(1);
    dup2(2, 1);
    S.ctl = fdopen(ctl_fd, "w");
    if (!S.ctl) die("cannot open the control output");
    avr_global_logger_set(logger);

    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(S.elf_path, &fw)) die("cannot read firmware ELF %s", S.elf_path);
    if (!fw.mmcu[0]) strncpy(fw.mmcu, S.mcu, sizeof fw.mmcu - 1);
    if (strcmp(fw.mmcu, "atmega2560")) die("firmware is for %s; the board is an atmega2560", fw.mmcu);
    fw.frequency = S.freq;
    S.avr = avr_make_mcu_by_name(fw.mmcu);
    if (!S.avr) die("simavr has no %s core", fw.mmcu);
    avr_init(S.avr);
    S.avr->log = LOG_WARNING;
    avr_load_firmware(S.avr, &fw);
    S.avr->frequency = S.freq;
    S.avr->sleep = sleep_hook;
    /* simavr polls a low INTx pin every cycle in level mode (the reset default ISC = 00) even with
     * the interrupt disabled; INT4/INT5 are bridge pins PE4/PE5, held low most of the time. The
     * board uses no external interrupts: edge semantics cost nothing and save 5x in speed. */
    for (uint8_t i = 0; i < EXTINT_COUNT; i++) avr_extint_set_strict_lvl_trig(S.avr, i, 0);
    if (S.eeprom_path) eeprom_load(S.eeprom_path);

    board_init(&S.board, S.avr);
    S.board.supply_V = S.supply_V;
    S.board.step_cycles = (avr_cycle_count_t)llround(S.step_us * 1e-6 * S.freq);
    S.board.truth_period_cycles = (avr_cycle_count_t)llround((double)S.freq / S.truth_rate_hz);
    if (S.board.truth_period_cycles < S.board.step_cycles) S.board.truth_period_cycles = S.board.step_cycles;
    S.board.on_reset = on_board_reset;
    analog_init(&S.analog, &S.board);
    for (int c = 0; c < BOARD_CHANNELS; c++) {
        /* each channel's G2 CS line on ADC(4 + c) (firmware/include/pins.h) */
        analog_source_t *cs = &S.analog.adc[TSA_RIG_G2_CS_ADC_FIRST + c];
        cs->mode = ANALOG_CALLBACK;
        cs->fn = cs_line_volts;
        cs->ctx = &S.board.ch[c];
    }
    bno080_init(&S.imu, S.avr, imu_orientation, &S.board.arm);
    hx711_init(&S.hx711, S.avr, &S.board);
    for (int c = 0; c < BOARD_CHANNELS; c++) S.wired[c] = -1;
    for (int i = 0; i < S.n_plants; i++) apply_cli_plant(S.plants[i]);
    for (int i = 0; i < S.n_sets; i++) apply_cli_set(S.sets[i]);
    rewire_sensors();
    if (S.truth_path && !(S.board.truth_bin = fopen(S.truth_path, "wb"))) die("cannot write %s", S.truth_path);
    if (S.truth_csv_path) {
        if (!(S.board.truth_csv = fopen(S.truth_csv_path, "w"))) die("cannot write %s", S.truth_csv_path);
        fprintf(S.board.truth_csv, "t_s");
        for (int i = 0; i < BOARD_CHANNELS; i++)
            for (int j = 0; j < BOARD_TRUTH_PER_CHANNEL; j++)
                fprintf(S.board.truth_csv, ",ch%d.%s", i, board_truth_channel_field(j));
        fputc('\n', S.board.truth_csv);
    }
    if (uart_bridge_init(&S.uart, S.avr, (uint16_t)S.port, S.want_pty))
        die("cannot open the UART bridge: %s", strerror(errno));
    if (S.vcd_path) setup_vcd();
    board_start(&S.board);

    if (S.url_file) {
        char tmp[1024];
        snprintf(tmp, sizeof tmp, "%s.tmp", S.url_file);
        FILE *f = fopen(tmp, "w");
        if (!f) die("cannot write %s", tmp);
        fprintf(f, "socket://127.0.0.1:%u\n", S.uart.port);
        fclose(f);
        rename(tmp, S.url_file);
    }
    cmd_info(0); /* the ready line: {"id":0,"ok":true,"url":...} */
    fprintf(stderr, "tsasim: UART0 at socket://127.0.0.1:%u%s%s\n", S.uart.port,
            S.uart.pty_master >= 0 ? " and " : "", S.uart.pty_master >= 0 ? S.uart.pty_path : "");

    S.wall_start = S.cap_wall0 = wall_now();
    S.cap_sim0 = sim_s();
    S.service_cycles = avr_usec_to_cycles(S.avr, 200);
    S.last_state = S.avr->state;
    while (!S.quit) {
        if (S.host_lead_s > 0 && S.uart.client_fd >= 0 && S.n_waits == 0 &&
            S.avr->cycle > S.uart.host_rx_at + (avr_cycle_count_t)(S.host_lead_s * S.freq)) {
            /* The host fell silent (a stalled process on a loaded machine): hold simulated time
             * until it speaks again, and do not let the speed cap make up for the pause. */
            if (!S.in_pause) S.pauses++;
            S.in_pause = 1;
            double w0 = wall_now();
            struct timespec ts = {0, 500000};
            nanosleep(&ts, NULL);
            service();
            double paused = wall_now() - w0;
            S.paused_wall_s += paused;
            S.cap_wall0 += paused;
            if (stop_signal) S.quit = 1;
            continue;
        }
        S.in_pause = 0;
        avr_cycle_count_t until = S.avr->cycle + S.service_cycles;
        for (int i = 0; i < S.n_waits; i++)
            if (S.waits[i].target < until) until = S.waits[i].target;
        while (S.avr->cycle < until) {
            int st = S.avr->state;
            if (st == cpu_Done || st == cpu_Crashed || st == cpu_Stopped) {
                /* The CPU is gone but the board is not: time and plants go on. */
                handle_cpu_state();
                if (!strcmp(S.crash_policy, "reset") &&
                    S.avr->cycle - S.halted_at >= (avr_cycle_count_t)(S.crash_reset_ms * 1e-3 * S.freq)) {
                    do_reset();
                    handle_cpu_state();
                    continue;
                }
                S.avr->cycle += S.board.step_cycles / 4 + 1;
                avr_cycle_timer_process(S.avr);
            } else {
                avr_run(S.avr);
            }
        }
        handle_cpu_state();
        service();
        if (stop_signal) S.quit = 1;
    }

    if (S.eeprom_path && eeprom_save(S.eeprom_path))
        fprintf(stderr, "tsasim: could not save EEPROM image %s: %s\n", S.eeprom_path, strerror(errno));
    board_truth_flush(&S.board);
    if (S.board.truth_bin) fclose(S.board.truth_bin);
    if (S.board.truth_csv) fclose(S.board.truth_csv);
    if (S.vcd_on) avr_vcd_close(&S.vcd);
    uart_bridge_close(&S.uart);
    fclose(S.ctl);
    return 0;
}
