// Fixed sizes and constants of the firmware (RAM budget: docs/firmware.md).
#ifndef TSA_FW_CONFIG_H
#define TSA_FW_CONFIG_H

#include <stdint.h>

#include "tsa/messages.h"

#define FW_RX_RING_BYTES 512u    // >= TSA_LINK_WINDOW full frames: the host window never overflows it
#define FW_TX_RING_BYTES 256u    // power of two
// Setpoint ring rows (power of two; 127 usable: 127 ms at a 1 ms tick); one row = one tick x 4
// channels, 16 B + a kind byte. Its 2 KiB double as the model staging area (control.h).
#define FW_STREAM_ROWS 128u
#define FW_RX_IDLE_TIMEOUT_US 20000UL  // a partial frame older than this is dropped as truncated
#define FW_STALL_MOVE_COUNTS 2   // encoder movement that resets the stall timer
#define FW_TIMER1_CYCLES_PER_COUNT 8u  // timer 1 prescaler
#define FW_WDT_TIMEOUT WDTO_120MS

static_assert((FW_TX_RING_BYTES & (FW_TX_RING_BYTES - 1)) == 0, "tx ring power of two");
static_assert((FW_RX_RING_BYTES & (FW_RX_RING_BYTES - 1)) == 0, "rx ring power of two");
static_assert((FW_STREAM_ROWS & (FW_STREAM_ROWS - 1)) == 0, "stream ring power of two");
static_assert(FW_RX_RING_BYTES >= TSA_LINK_WINDOW * 103u, "rx ring holds a full host window");

#endif
