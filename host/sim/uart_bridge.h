/* UART0 <-> host bridge: a TCP server on 127.0.0.1 (pyserial "socket://127.0.0.1:PORT") and
 * optionally a pseudo-terminal. Host bytes enter the AVR at the line rate the firmware set
 * (UBRR0/U2X0), one at a time (the next only once the firmware read the previous from UDR0),
 * never while simavr's UART signals XOFF; the rest wait in a buffer. */
#ifndef TSASIM_UART_BRIDGE_H
#define TSASIM_UART_BRIDGE_H

#include <stddef.h>
#include <stdint.h>

#include "avr_uart.h"
#include "sim_avr.h"

#define UART_BRIDGE_RX_CAP (1u << 16)
/* Device output waiting for a slow host: 8 MiB is over a minute of output at 1 Mbaud. */
#define UART_BRIDGE_TX_CAP (1u << 23)

typedef struct {
    uint8_t *buf;
    size_t cap, head, len;
} byte_ring_t;

typedef struct {
    avr_t *avr;
    avr_irq_t *irq_input;
    int listen_fd, client_fd;
    uint16_t port;
    int pty_master, pty_slave;
    char pty_path[128];
    byte_ring_t rx, tx;
    avr_uart_t *uart; /* simavr's USART0 (its FIFO and frame time), NULL if not found */
    int xoff;
    int fed_any;                  /* a byte was fed since init/reset */
    avr_cycle_count_t last_fed_at;
    uint64_t feed_waits;          /* feed checks that found the previous byte not yet read */
    uint64_t vectors_requeued;    /* pending vectors simavr lost from its full queue, re-queued */
    uint64_t uart_timing_fixes;   /* times simavr's byte time was set to the registers' frame */
    avr_cycle_count_t host_rx_at; /* simulated time the host last sent bytes (or connected) */
    /* tx_dropped: lost because the host fell UART_BRIDGE_TX_CAP behind; tx_unheard: nobody
     * connected (or nobody reading the pty), as with a closed serial port */
    uint64_t bytes_to_avr, bytes_from_avr, tx_dropped, tx_unheard, connections;
    /* USART0_RX interrupt latency: queued (RXC with RXCIE) -> vector taken */
    avr_cycle_count_t pending_since;
    int pending;
    /* simavr lowers PENDING both when the vector is taken and when the flag is cleared without
     * it (the ISR read the next byte first): remember the last drop to tell them apart */
    avr_cycle_count_t dropped_at, dropped_since;
    int dropped;
    uint64_t latency_max_cycles, latency_sum_cycles, latency_count;
    /* byte offered to the UART -> vector taken (includes the byte's own wire time) */
    avr_cycle_count_t offered_at[64];
    unsigned offered_head, offered_len;
    uint64_t offer_to_vector_max_cycles;
} uart_bridge_t;

/* port 0 picks a free port. want_pty creates a pseudo-terminal too. Returns 0 or -1 (errno). */
int uart_bridge_init(uart_bridge_t *u, avr_t *avr, uint16_t port, int want_pty);
/* Non-blocking socket/pty service: accept, read host bytes, write AVR output. */
void uart_bridge_service(uart_bridge_t *u);
/* Re-arms the byte feed after a reset of the AVR (which cancels cycle timers). */
void uart_bridge_after_reset(uart_bridge_t *u);
void uart_bridge_close(uart_bridge_t *u);
/* Cycles per UART frame at the firmware's current baud setting (10-bit frames). */
avr_cycle_count_t uart_bridge_cycles_per_byte(const uart_bridge_t *u);

#endif
