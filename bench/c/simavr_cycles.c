/* Runs an AVR ELF (tests/c/avr_models_*.c, avr_preisach_bench.c) in libsimavr until it sleeps
 * with interrupts off. Prints, per call marked on GPIOR0, the CPU cycles between the write of its
 * id and the following write of 0, minus the marker overhead (call id 1): one "id cycles" line per
 * id (its last call). Ids marked more than once also get a "stats id calls mean max min" line
 * over all their calls (overhead subtracted). Bytes written to GPIOR2 are printed as one
 * "bytes <hex>" line.
 *
 * For TWI programs (tests/c/avr_twi_isr.cpp): a byte written to GPIOR1 is put in TWSR as it is
 * (the bus event the program enters its TWI ISR for; the simulated TWI module's own status follows
 * its own bus, where no device answers), and every write to GPIOR1, TWDR or TWCR is printed, in
 * order, as register-value pairs on one "twi <hex>" line (data addresses: 0x4A GPIOR1, 0xBB TWDR,
 * 0xBC TWCR). */
#include <stdio.h>
#include <stdlib.h>

#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_io.h"

#define GPIOR0_DATA_ADDR 0x3E
#define GPIOR2_DATA_ADDR 0x4B
#define GPIOR1_DATA_ADDR 0x4A
#define TWSR_DATA_ADDR 0xB9
#define TWDR_DATA_ADDR 0xBB
#define TWCR_DATA_ADDR 0xBC
#define MAX_IDS 64
#define MAX_BYTES (1L << 20)

typedef struct {
    avr_cycle_count_t start[MAX_IDS];
    long cycles[MAX_IDS];
    long calls[MAX_IDS];
    double sum[MAX_IDS];
    long max[MAX_IDS];
    long min[MAX_IDS];
    int current;
    uint8_t bytes[MAX_BYTES];
    long n_bytes;
    uint8_t twi[MAX_BYTES];
    long n_twi;
    int overflow;
} marks_t;

static void on_twi_write(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    marks_t *m = (marks_t *)param;
    if (addr == GPIOR1_DATA_ADDR) avr->data[TWSR_DATA_ADDR] = v;
    if (m->n_twi + 2 <= MAX_BYTES) {
        m->twi[m->n_twi++] = (uint8_t)addr;
        m->twi[m->n_twi++] = v;
    } else {
        m->overflow = 1;
    }
}

static void on_gpior2(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    marks_t *m = (marks_t *)param;
    (void)avr;
    (void)addr;
    if (m->n_bytes < MAX_BYTES) m->bytes[m->n_bytes++] = v;
    else m->overflow = 1;
}

static void on_gpior0(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    marks_t *m = (marks_t *)param;
    (void)addr;
    if (v != 0 && v < MAX_IDS) {
        m->current = v;
        m->start[v] = avr->cycle;
    } else if (v == 0 && m->current > 0) {
        long c = (long)(avr->cycle - m->start[m->current]);
        int id = m->current;
        m->cycles[id] = c;
        if (m->calls[id] == 0 || c > m->max[id]) m->max[id] = c;
        if (m->calls[id] == 0 || c < m->min[id]) m->min[id] = c;
        m->sum[id] += (double)c;
        m->calls[id]++;
        m->current = 0;
    }
}

int main(int argc, char **argv)
{
    elf_firmware_t fw = {0};
    static marks_t marks;
    avr_t *avr;
    long steps = 0;
    int i, state;
    if (argc != 2) {
        fprintf(stderr, "usage: %s firmware.elf\n", argv[0]);
        return 2;
    }
    if (elf_read_firmware(argv[1], &fw) != 0) {
        fprintf(stderr, "cannot read %s\n", argv[1]);
        return 2;
    }
    avr = avr_make_mcu_by_name("atmega2560");
    if (!avr) return 2;
    avr_init(avr);
    fw.frequency = 16000000;
    avr_load_firmware(avr, &fw);
    avr->log = 0;
    for (i = 0; i < MAX_IDS; ++i) marks.cycles[i] = -1;
    avr_register_io_write(avr, GPIOR0_DATA_ADDR, on_gpior0, &marks);
    avr_register_io_write(avr, GPIOR2_DATA_ADDR, on_gpior2, &marks);
    avr_register_io_write(avr, GPIOR1_DATA_ADDR, on_twi_write, &marks);
    avr_register_io_write(avr, TWDR_DATA_ADDR, on_twi_write, &marks);
    avr_register_io_write(avr, TWCR_DATA_ADDR, on_twi_write, &marks);
    do {
        state = avr_run(avr);
    } while (state != cpu_Done && state != cpu_Crashed && ++steps < 4000000000L);
    if (state != cpu_Done) {
        fprintf(stderr, "simulation did not finish (state %d)\n", state);
        return 1;
    }
    if (marks.overflow) {
        fprintf(stderr, "more than %ld bytes on GPIOR2 or TWI writes\n", (long)MAX_BYTES);
        return 1;
    }
    for (i = 2; i < MAX_IDS; ++i)
        if (marks.cycles[i] >= 0) printf("%d %ld\n", i, marks.cycles[i] - marks.cycles[1]);
    for (i = 2; i < MAX_IDS; ++i)
        if (marks.calls[i] > 1)
            printf("stats %d %ld %.1f %ld %ld\n", i, marks.calls[i],
                   marks.sum[i] / (double)marks.calls[i] - (double)marks.cycles[1], marks.max[i] - marks.cycles[1],
                   marks.min[i] - marks.cycles[1]);
    if (marks.n_bytes > 0) {
        printf("bytes ");
        long b;
        for (b = 0; b < marks.n_bytes; ++b) printf("%02x", marks.bytes[b]);
        printf("\n");
    }
    if (marks.n_twi > 0) {
        printf("twi ");
        long b;
        for (b = 0; b < marks.n_twi; ++b) printf("%02x", marks.twi[b]);
        printf("\n");
    }
    return 0;
}
