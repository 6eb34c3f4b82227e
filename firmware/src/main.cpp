// Boot and the main loop: the link (hostlink.cpp: frames, commands, replies), EEPROM saves, and
// sleep until there is work. Everything here runs outside interrupts; the control loop itself
// runs in the tick ISR (control.cpp).
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <avr/wdt.h>

#include "adaptive.h"
#include "bend_loop.h"
#include "commands.h"
#include "hx711.h"
#include "config.h"
#include "control.h"
#include "encoder.h"
#include "hostlink.h"
#include "imu.h"
#include "models.h"
#include "motor.h"
#include "storage.h"
#include "sysdiag.h"
#include "uart.h"
#include "wake.h"

extern "C" {
volatile uint8_t fw_wake_flag;
}

namespace {

// Sleep until there is work: a tick (periodic work: watchdog, receive timeout, telemetry),
// enough received bytes to complete the frame being decoded, or the TX ring running empty.
// Interrupts set fw_wake_flag for those only, so the main loop does not run once per byte or
// per encoder edge.
void idle()
{
    if (storage::busy()) {
        return;
    }
    fw_wake_flag = 0;
    uint8_t need = hostlink::rx_bytes_needed();
    uart::set_rx_wake_threshold(need);
    uint16_t tx_free = uart::tx_free();
    bool rx_work = need == 0 || uart::rx_count() >= need;
    if (rx_work && tx_free >= hostlink::reply_room_wanted()) {
        return;  // work is possible right now (service_link's test; a draining ring wakes us when empty, or the tick does)
    }
    uint32_t t0 = control::now_cycles();
    control::set_sleeping(true);
    for (;;) {
        cli();
        if (fw_wake_flag) {
            sei();
            break;
        }
        sleep_enable();
        sei();
        sleep_cpu();  // the instruction after sei always runs: no wake-up is lost
        sleep_disable();
    }
    control::set_sleeping(false);
    uint32_t t1 = control::now_cycles();
    uint32_t tick_cycles = 0;
    control::tick_ran_while_sleeping(&tick_cycles);
    control::note_sleep((uint32_t)(t1 - t0) - tick_cycles);
}

}  // namespace

int main()
{
    motor::init();
    encoder::init();
    commands::load_params();
    uint32_t baud = tsa_params_baud(commands::line_baud_code);
    uart::init(baud);
    hostlink::init(baud, commands::params_global.tick_period_us);
    models::init();
    adaptive::init();
    control::init(commands::params_global, commands::params_channel);
    commands::apply_spaces();
    set_sleep_mode(SLEEP_MODE_IDLE);
    wdt_enable(FW_WDT_TIMEOUT);
    sei();
    control::start();
    commands::announce_boot();
    for (;;) {
        if (!commands::starve_watchdog) {
            wdt_reset();
        }
        sysdiag::loop_passes++;
        control::note_loop_pass();
        hostlink::service_link();
        imu::poll();
        bend_loop::poll();
        storage::save_step();
#if TSA_FW_ADAPTIVE
        hx711::poll();
#endif
        idle();
    }
}
