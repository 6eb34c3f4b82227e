/* PC-sampling profiler for the simulated board: linked into build/tsasim-prof (mk/telem.mk)
 * with -Wl,--wrap=avr_init,--wrap=avr_reset, so the harness itself is unchanged.
 *
 * With $TSA_PCPROF_OUT set, a cycle timer fires every $TSA_PCPROF_PERIOD cycles (default 1009,
 * prime: no aliasing with a 16,000-cycle tick) and appends one record to that file:
 *   uint64 cycle, uint32 pc (word address), uint32 flags (bit 0: CPU asleep, bit 1: interrupts
 *   disabled, bit 2: the data byte at $TSA_PCPROF_WATCH is non-zero, e.g. the firmware's in_tick:
 *   runs of such samples time the ticks, nested interrupts included),
 *   uint32 ret[PCPROF_RETS] (word addresses, 0 = none)
 * ret[] are the innermost return addresses found on the stack (from SP + 1 up): 3-byte big-endian
 * words (what CALL/RCALL/ICALL push on a 22-bit-PC core) that point right after a call
 * instruction. Interrupt entries push a PC that does not follow a call and are not listed, so
 * the innermost named frame of a sample is the function it is in or the one that called the
 * library routine it is in (bench/fwprofile.py attributes samples that way). */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include "sim_avr.h"
#include "sim_cycle_timers.h"

#define PCPROF_RETS 6  /* record: 8 + 4 + 4 + 24 = 40 bytes, no padding */

typedef struct {
    uint64_t cycle;
    uint32_t pc;
    uint32_t flags;
    uint32_t ret[PCPROF_RETS];
} pcprof_record_t;

static FILE *prof_out;
static avr_cycle_count_t prof_period = 1009;
static uint32_t prof_watch; /* TSA_PCPROF_WATCH: a data address whose non-zero byte sets flag 4 */
static unsigned prof_unflushed;

void __real_avr_init(avr_t *avr);
void __real_avr_reset(avr_t *avr);

static uint16_t flash_word(const avr_t *avr, uint32_t word)
{
    uint32_t at = word * 2u;
    if (at + 1u > avr->flashend) {
        return 0xFFFFu;
    }
    return (uint16_t)(avr->flash[at] | (avr->flash[at + 1u] << 8));
}

/* The word address `ret` follows a CALL (2 words), an RCALL, or an (E)ICALL. */
static int follows_call(const avr_t *avr, uint32_t ret)
{
    if (ret < 2u || ret * 2u > avr->flashend) {
        return 0;
    }
    uint16_t prev = flash_word(avr, ret - 1u);
    if ((prev & 0xF000u) == 0xD000u || prev == 0x9509u || prev == 0x9519u) {
        return 1;
    }
    return (flash_word(avr, ret - 2u) & 0xFE0Eu) == 0x940Eu;
}

static avr_cycle_count_t sample(avr_t *avr, avr_cycle_count_t when, void *param)
{
    (void)param;
    pcprof_record_t r = {0};
    r.cycle = (uint64_t)when;
    r.pc = (uint32_t)(avr->pc / 2u);
    r.flags = avr->state == cpu_Sleeping ? 1u : 0u;
    if (!avr->sreg[S_I]) r.flags |= 2u;
    if (prof_watch != 0u && prof_watch <= avr->ramend && avr->data[prof_watch] != 0u) r.flags |= 4u;
    uint16_t sp = (uint16_t)(avr->data[R_SPL] | (avr->data[R_SPH] << 8));
    unsigned n = 0;
    for (uint32_t a = (uint32_t)sp + 1u; a + 2u <= avr->ramend && n < PCPROF_RETS; ++a) {
        uint32_t w = ((uint32_t)avr->data[a] << 16) | ((uint32_t)avr->data[a + 1u] << 8) | avr->data[a + 2u];
        if (follows_call(avr, w)) {
            r.ret[n++] = w;
            a += 2u;
        }
    }
    fwrite(&r, sizeof(r), 1, prof_out);
    if (++prof_unflushed >= 1024u) {
        fflush(prof_out);  // readable while the harness runs (a killed harness loses < 1024)
        prof_unflushed = 0;
    }
    return when + prof_period;
}

static void arm(avr_t *avr)
{
    if (prof_out != NULL) {
        avr_cycle_timer_register(avr, prof_period, sample, NULL);
    }
}

void __wrap_avr_init(avr_t *avr)
{
    __real_avr_init(avr);
    const char *path = getenv("TSA_PCPROF_OUT");
    const char *watch = getenv("TSA_PCPROF_WATCH");
    if (watch != NULL) prof_watch = (uint32_t)strtoul(watch, NULL, 0);
    const char *period = getenv("TSA_PCPROF_PERIOD");
    if (period != NULL && atol(period) > 0) {
        prof_period = (avr_cycle_count_t)atol(period);
    }
    if (path != NULL && path[0] != '\0' && prof_out == NULL) {
        prof_out = fopen(path, "wb");
    }
    arm(avr);
}

void __wrap_avr_reset(avr_t *avr)
{
    __real_avr_reset(avr);  // clears the cycle timers
    arm(avr);
}
