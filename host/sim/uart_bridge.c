#define _GNU_SOURCE
#include "uart_bridge.h"

#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <termios.h>
#include <unistd.h>

#include "avr_uart.h"
#include "sim_cycle_timers.h"
#include "sim_interrupts.h"

/* ATmega2560 USART0 registers (data space) and bits. */
#define A_UCSR0A 0xC0
#define A_UCSR0B 0xC1
#define A_UCSR0C 0xC2
#define A_UBRR0L 0xC4
#define A_UBRR0H 0xC5
#define U2X0_BIT 0x02
#define RXEN0_BIT 0x10
#define UCSZ02_BIT 0x04
#define RXC0_BIT 0x80
#define USART0_RX_VECTOR 25
#define VECTOR_SWEEP_CYCLES 4096u /* 256 us at 16 MHz */

static int ring_init(byte_ring_t *r, size_t cap) {
    r->buf = malloc(cap);
    r->cap = cap;
    r->head = r->len = 0;
    return r->buf ? 0 : -1;
}
static size_t ring_push(byte_ring_t *r, const uint8_t *p, size_t n) {
    size_t done = 0;
    while (done < n && r->len < r->cap) {
        r->buf[(r->head + r->len) % r->cap] = p[done++];
        r->len++;
    }
    return done;
}
static int ring_pop(byte_ring_t *r, uint8_t *out) {
    if (!r->len) return 0;
    *out = r->buf[r->head];
    r->head = (r->head + 1) % r->cap;
    r->len--;
    return 1;
}
/* Contiguous readable span at the head. */
static size_t ring_span(const byte_ring_t *r, const uint8_t **p) {
    *p = r->buf + r->head;
    size_t to_end = r->cap - r->head;
    return r->len < to_end ? r->len : to_end;
}
static void ring_drop(byte_ring_t *r, size_t n) {
    r->head = (r->head + n) % r->cap;
    r->len -= n;
}

avr_cycle_count_t uart_bridge_cycles_per_byte(const uart_bridge_t *u) {
    const uint8_t *d = u->avr->data;
    unsigned ubrr = (unsigned)(d[A_UBRR0L] | ((d[A_UBRR0H] & 0x0F) << 8));
    unsigned per_bit = (ubrr + 1u) * ((d[A_UCSR0A] & U2X0_BIT) ? 8u : 16u);
    /* start + data (UCSZ0 2:0, "reserved" codes as 8) + parity (UPM0 != 0) + stop bits (USBS0) */
    static const unsigned data_bits[8] = {5, 6, 7, 8, 8, 8, 8, 9};
    uint8_t c = d[A_UCSR0C];
    unsigned bits = 1u + data_bits[((c >> 1) & 3u) | ((d[A_UCSR0B] & UCSZ02_BIT) ? 4u : 0u)] +
                    ((c & 0x30u) ? 1u : 0u) + ((c & 0x08u) ? 2u : 1u);
    return (avr_cycle_count_t)per_bit * bits;
}

/* simavr's own USART0 state: its input FIFO and the frame time it uses for RXC. */
static avr_uart_t *find_uart0(avr_t *avr) {
    for (avr_io_t *io = avr->io_port; io; io = io->next)
        if (io->kind && !strcmp(io->kind, "uart") && ((avr_uart_t *)io)->name == '0') return (avr_uart_t *)io;
    return NULL;
}

static int uart_fifo_is_empty(const avr_uart_t *p) { return p->input.read == p->input.write; }

/* Flow rule (docs/simulator.md, UART bridge): simavr's FIFO never holds more than the one byte
 * on the wire. A host byte enters only when the previous one has been read from UDR0 (FIFO
 * empty, RXC clear) and at least one frame time (the slower of ours and simavr's) after the
 * previous byte, and not while XOFF is raised. The timer re-checks by itself, so progress never
 * depends on simavr raising XON: 1.6 raises it only from a UDR0/UCSR0A read that finds the FIFO
 * empty, and a byte whose RXC is not raised again would wait there forever. */
static avr_cycle_count_t feed_timer(avr_t *avr, avr_cycle_count_t when, void *param) {
    uart_bridge_t *u = param;
    if (!u->rx.len) return 0; /* re-armed when the host sends more */
    avr_cycle_count_t frame = uart_bridge_cycles_per_byte(u);
    if (u->uart && u->uart->cycles_per_byte > frame) frame = u->uart->cycles_per_byte;
    avr_cycle_count_t poll = frame / 4 ? frame / 4 : 1;
    if (u->xoff || !(avr->data[A_UCSR0B] & RXEN0_BIT)) return when + frame;
    if (u->fed_any && when < u->last_fed_at + frame) return u->last_fed_at + frame;
    if ((avr->data[A_UCSR0A] & RXC0_BIT) || (u->uart && !uart_fifo_is_empty(u->uart))) {
        u->feed_waits++;
        return when + poll; /* the previous byte is not consumed yet */
    }
    uint8_t byte;
    ring_pop(&u->rx, &byte);
    u->offered_at[(u->offered_head + u->offered_len) % 64] = when;
    if (u->offered_len < 64) u->offered_len++;
    else u->offered_head = (u->offered_head + 1) % 64;
    u->bytes_to_avr++;
    u->last_fed_at = when;
    u->fed_any = 1;
    avr_raise_irq(u->irq_input, byte);
    return u->rx.len ? when + frame : 0;
}

/* simavr 1.6's avr_raise_interrupt marks a vector pending before it checks its 64-entry pending
 * queue, and skips the queue write when it is full (stale entries of cleared-then-raised vectors
 * fill it while the I flag is off). Such a vector is never serviced, and every later raise returns
 * early because it is "already pending": that interrupt is dead for good (for USART0_RX the
 * firmware stops receiving while its telemetry flows). A real AVR keeps the flag and takes the
 * vector when it can, so re-queue any vector that is pending but missing from the queue. */
static int vector_queued(const avr_int_table_t *t, const avr_int_vector_t *v) {
    for (unsigned i = t->pending.read; i != t->pending.write; i = (i + 1u) & (avr_int_pending_fifo_size - 1u))
        if (t->pending.buffer[i] == v) return 1;
    return 0;
}
/* simavr 1.6 times each UART byte with the registers as they are when UBRR0L is written, and
 * always counts a parity bit: the firmware sets U2X0 after UBRR0L (either order is right on the
 * chip), so simavr sent 8N1 at 1 Mbaud as 11 bits of 2 us (45 kB/s instead of 100 kB/s). Keep
 * its byte time at the frame the registers describe now (10 bits for 8N1, U2X0 honoured). */
static void sync_uart_timing(uart_bridge_t *u) {
    if (!u->uart) return;
    avr_cycle_count_t frame = uart_bridge_cycles_per_byte(u);
    if (u->uart->cycles_per_byte != frame) {
        u->uart->cycles_per_byte = frame;
        u->uart_timing_fixes++;
    }
}

static avr_cycle_count_t vector_sweep(avr_t *avr, avr_cycle_count_t when, void *param) {
    uart_bridge_t *u = param;
    sync_uart_timing(u);
    avr_int_table_t *t = &avr->interrupts;
    for (unsigned k = 0; k < t->vector_count; k++) {
        avr_int_vector_t *v = t->vector[k];
        if (!v->pending || vector_queued(t, v)) continue;
        unsigned next = (t->pending.write + 1u) & (avr_int_pending_fifo_size - 1u);
        if (next == t->pending.read) break; /* still full: next sweep */
        t->pending.buffer[t->pending.write] = v;
        t->pending.write = (uint8_t)next;
        u->vectors_requeued++;
    }
    return when + VECTOR_SWEEP_CYCLES;
}

static void arm_feed(uart_bridge_t *u) {
    if (u->rx.len && avr_cycle_timer_status(u->avr, feed_timer, u) == 0)
        avr_cycle_timer_register(u->avr, 1, feed_timer, u);
}

static void on_xon(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq; (void)value;
    uart_bridge_t *u = param;
    u->xoff = 0;
    arm_feed(u);
}
static void on_xoff(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    uart_bridge_t *u = param;
    if (value) u->xoff = 1;
}
static void on_output(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    uart_bridge_t *u = param;
    uint8_t b = (uint8_t)value;
    u->bytes_from_avr++;
    /* Output with nobody listening is lost, as on a USB-serial link with the port closed. */
    if (u->client_fd < 0 && u->pty_master < 0) { u->tx_unheard++; return; }
    if (!ring_push(&u->tx, &b, 1)) u->tx_dropped++; /* a real loss: the host fell MBs behind */
}
static void on_rx_pending(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    uart_bridge_t *u = param;
    if (value && !u->pending) {
        u->pending = 1;
        u->pending_since = u->avr->cycle;
    } else if (!value && u->pending) {
        u->pending = 0;
        u->dropped = 1;
        u->dropped_at = u->avr->cycle;
        u->dropped_since = u->pending_since;
    }
}
static void on_rx_running(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    uart_bridge_t *u = param;
    if (!value) return;
    avr_cycle_count_t now = u->avr->cycle;
    int taken = u->pending || (u->dropped && u->dropped_at == now); /* PENDING may drop first */
    avr_cycle_count_t since = u->pending ? u->pending_since : u->dropped_since;
    u->dropped = 0;
    if (taken) {
        uint64_t lat = now - since;
        if (lat > u->latency_max_cycles) u->latency_max_cycles = lat;
        u->latency_sum_cycles += lat;
        u->latency_count++;
        u->pending = 0;
    }
    if (u->offered_len) {
        uint64_t lat = now - u->offered_at[u->offered_head];
        u->offered_head = (u->offered_head + 1) % 64;
        u->offered_len--;
        if (lat > u->offer_to_vector_max_cycles) u->offer_to_vector_max_cycles = lat;
    }
}

static int set_nonblock(int fd) {
    int fl = fcntl(fd, F_GETFL, 0);
    return fl < 0 ? -1 : fcntl(fd, F_SETFL, fl | O_NONBLOCK);
}

static int open_pty(uart_bridge_t *u) {
    int m = posix_openpt(O_RDWR | O_NOCTTY);
    if (m < 0 || grantpt(m) || unlockpt(m)) return -1;
    const char *name = ptsname(m);
    if (!name) return -1;
    strncpy(u->pty_path, name, sizeof u->pty_path - 1);
    /* Keep the slave open so the master never sees EIO between host sessions; raw bytes. */
    int s = open(name, O_RDWR | O_NOCTTY);
    if (s < 0) return -1;
    struct termios t;
    if (tcgetattr(s, &t) == 0) {
        cfmakeraw(&t);
        tcsetattr(s, TCSANOW, &t);
    }
    set_nonblock(m);
    u->pty_master = m;
    u->pty_slave = s;
    return 0;
}

int uart_bridge_init(uart_bridge_t *u, avr_t *avr, uint16_t port, int want_pty) {
    memset(u, 0, sizeof *u);
    u->avr = avr;
    u->client_fd = u->listen_fd = u->pty_master = u->pty_slave = -1;
    if (ring_init(&u->rx, UART_BRIDGE_RX_CAP) || ring_init(&u->tx, UART_BRIDGE_TX_CAP)) return -1;

    uint32_t flags = 0; /* no console echo, no usleep() on polled status reads */
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    u->uart = find_uart0(avr);
    avr_cycle_timer_register(avr, VECTOR_SWEEP_CYCLES, vector_sweep, u);
    u->irq_input = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), on_output, u);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), on_xon, u);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), on_xoff, u);
    avr_irq_t *vec = avr_get_interrupt_irq(avr, USART0_RX_VECTOR);
    if (vec) {
        avr_irq_register_notify(vec + AVR_INT_IRQ_PENDING, on_rx_pending, u);
        avr_irq_register_notify(vec + AVR_INT_IRQ_RUNNING, on_rx_running, u);
    }

    u->listen_fd = socket(AF_INET, SOCK_STREAM, 0);
    if (u->listen_fd < 0) return -1;
    int one = 1;
    setsockopt(u->listen_fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    struct sockaddr_in a;
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = htons(port);
    if (bind(u->listen_fd, (struct sockaddr *)&a, sizeof a) || listen(u->listen_fd, 4)) return -1;
    socklen_t len = sizeof a;
    getsockname(u->listen_fd, (struct sockaddr *)&a, &len);
    u->port = ntohs(a.sin_port);
    set_nonblock(u->listen_fd);
    if (want_pty && open_pty(u)) return -1;
    return 0;
}

static void drop_client(uart_bridge_t *u) {
    if (u->client_fd >= 0) close(u->client_fd);
    u->client_fd = -1;
}

static void read_host(uart_bridge_t *u, int fd, int is_socket) {
    uint8_t buf[4096];
    for (;;) {
        size_t room = u->rx.cap - u->rx.len;
        if (!room) return; /* leave the rest in the kernel buffer: TCP flow control */
        ssize_t n = read(fd, buf, room < sizeof buf ? room : sizeof buf);
        if (n > 0) {
            ring_push(&u->rx, buf, (size_t)n);
            u->host_rx_at = u->avr->cycle;
            arm_feed(u);
            continue;
        }
        if (n == 0 && is_socket) drop_client(u); /* peer closed */
        return;                                  /* EAGAIN, or pty without a reader */
    }
}

static void write_host(uart_bridge_t *u) {
    while (u->tx.len) {
        const uint8_t *p;
        size_t n = ring_span(&u->tx, &p);
        ssize_t w = n;
        if (u->client_fd >= 0) {
            w = send(u->client_fd, p, n, MSG_NOSIGNAL);
            if (w < 0) {
                if (errno != EAGAIN && errno != EWOULDBLOCK) drop_client(u);
                return;
            }
        }
        if (u->pty_master >= 0 && u->client_fd < 0) {
            w = write(u->pty_master, p, n);
            if (w < 0) {
                /* Nobody reads the pty: discard rather than stall the board. */
                if (errno == EAGAIN) { u->tx_unheard += n; w = (ssize_t)n; } else return;
            }
        } else if (u->pty_master >= 0) {
            ssize_t pw = write(u->pty_master, p, (size_t)w);
            (void)pw;
        }
        ring_drop(&u->tx, (size_t)w);
        if ((size_t)w < n) return;
    }
}

void uart_bridge_service(uart_bridge_t *u) {
    for (;;) {
        int fd = accept(u->listen_fd, NULL, NULL);
        if (fd < 0) break;
        /* A new connection replaces the old one, like re-opening a serial port. */
        drop_client(u);
        set_nonblock(fd);
        int one = 1;
        setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
        u->client_fd = fd;
        u->connections++;
        u->host_rx_at = u->avr->cycle;
    }
    if (u->client_fd >= 0) read_host(u, u->client_fd, 1);
    if (u->pty_master >= 0) read_host(u, u->pty_master, 0);
    write_host(u);
}

void uart_bridge_after_reset(uart_bridge_t *u) {
    u->xoff = 0;
    u->pending = 0;
    u->offered_len = 0;
    u->fed_any = 0; /* the reset emptied simavr's FIFO */
    if (avr_cycle_timer_status(u->avr, vector_sweep, u) == 0)
        avr_cycle_timer_register(u->avr, VECTOR_SWEEP_CYCLES, vector_sweep, u);
    arm_feed(u);
}

void uart_bridge_close(uart_bridge_t *u) {
    write_host(u);
    drop_client(u);
    if (u->listen_fd >= 0) close(u->listen_fd);
    if (u->pty_master >= 0) close(u->pty_master);
    if (u->pty_slave >= 0) close(u->pty_slave);
    free(u->rx.buf);
    free(u->tx.buf);
    u->rx.buf = u->tx.buf = NULL;
}
