// Pin map of the controller board (ATmega2560 / Arduino Mega 2560), the one declaration the
// firmware uses; docs/wiring.md describes the wiring and tests/test_sim_pins.py checks the
// simulated board (host/sim/board.c) against it. Chosen so simavr can exercise every line:
//  - all eight encoder lines on PORTB, one PCINT0 vector decodes the four channels by table;
//  - DRV8871 IN1/IN2 on 16-bit timers 3/4/5, fast PWM mode 14 (TOP = ICRn), about 20 kHz;
//  - control tick on timer 1, CTC (OCR1A compare), no output pins connected.
#ifndef TSA_FW_PINS_H
#define TSA_FW_PINS_H

#include <avr/io.h>

// c is the firmware's channel index 0..3: channel c + 1 in the CLI, logs and docs/wiring.md.
// Encoder channel c uses PB(2c) as A and PB(2c+1) as B (Mega header: D53 D52 D51 D50 D10 D11 D12 D13).
#define PIN_ENC_PORT PORTB
#define PIN_ENC_PIN PINB
#define PIN_ENC_DDR DDRB
#define PIN_ENC_A(c) (2 * (c))
#define PIN_ENC_B(c) (2 * (c) + 1)

// PWM: F_CPU / (TOP + 1) = 16 MHz / 800 = 20 kHz, prescaler 1.
#define PWM_TOP 799u

// DRV8871 inputs, IN1 forward PWM and IN2 reverse PWM, each on an output-compare pin:
// X(channel, IN1 timer, IN1 compare unit, IN1 port, IN1 bit, IN2 timer, IN2 unit, IN2 port, IN2 bit)
// names OCR<timer><unit>, COM<timer><unit>1:0 in TCCR<timer>A, and pin P<port><bit>:
//  ch 0: IN1 OC3A PE3 (D5)   IN2 OC3B PE4 (D2)
//  ch 1: IN1 OC4A PH3 (D6)   IN2 OC4B PH4 (D7)
//  ch 2: IN1 OC5A PL3 (D46)  IN2 OC5B PL4 (D45)
//  ch 3: IN1 OC3C PE5 (D3)   IN2 OC4C PH5 (D8)
#define PIN_MOTOR_CHANNELS(X) \
    X(0, 3, A, E, 3, 3, B, E, 4) \
    X(1, 4, A, H, 3, 4, B, H, 4) \
    X(2, 5, A, L, 3, 5, B, L, 4) \
    X(3, 3, C, E, 5, 4, C, H, 5)
// What else a channel's two pins can drive (driver_kind, tsa/params.h):
//  - TSA_DRIVER_HEATER (heater.h): the gate of an SCP actuator's MOSFET from IN1 (same pin, same
//    20 kHz PWM), IN2 kept low;
//  - TSA_DRIVER_G2 (Pololu G2 24v13, current.h): PWM on the IN1 pin (output compare, duty =
//    |effort|; low = the G2 brakes low) and DIR on the IN2 pin (a plain output: high = reverse).
#define PIN_G2_CS_ADC_FIRST 4
// A G2 channel's SLP and FLT lines, all on PORTC (Mega D37..D30, nothing else there):
//  SLP of channel c on PC(c): output, high = awake (the G2 pulls it high when unconnected), low =
//    asleep, outputs high impedance (a coast); awake while the channel drives or brakes;
//  FLT of channel c on PC(4 + c): input with the internal pull-up (FLT is open drain), low while
//    the G2 reports a fault (short circuit / over-current, under-voltage, over-temperature).
//  ch 0: SLP PC0 (D37)  FLT PC4 (D33)    ch 1: SLP PC1 (D36)  FLT PC5 (D32)
//  ch 2: SLP PC2 (D35)  FLT PC6 (D31)    ch 3: SLP PC3 (D34)  FLT PC7 (D30)
#define PIN_G2_PORT PORTC
#define PIN_G2_PIN PINC
#define PIN_G2_DDR DDRC
#define PIN_G2_SLP(c) (c)
#define PIN_G2_FLT(c) (4 + (c))
// The timers those pins use, each set up once (fast PWM mode 14, TOP = PWM_TOP).
#define PIN_PWM_TIMERS(X) X(3) X(4) X(5)

// UART0 PE0 RXD0 (D0), PE1 TXD0 (D1): the USB link.
// Analog inputs (sensors.cpp, one ADC round robin; no two uses share a line):
//  ADC0 PF0 (A0): the finger angle sensor, or a heater channel's sense resistor (the rig has one or
//                 the other: both are the hysteretic output's analog input, the adc0_* parameters);
//  ADC1..ADC3 PF1..PF3 (A1..A3): the arm's FSR-404 dividers under strings 1-3 (TSA_SENSOR_FSR);
//  ADC4..ADC7 PF4..PF7 (A4..A7): the G2 CS line of channel 0..3 (PIN_G2_CS_ADC_FIRST + c); these are
//                 the JTAG pins (the Mega's fuses leave JTAG off; the firmware also sets JTD).
// TWI SDA PD1 (D20), SCL PD0 (D21): the ADS1115 (0x48) reading the SPS-L225-HALS length sensor
// (sensors.cpp), the arm's BNO080 IMU (imu.cpp).

// HX711 load-cell amplifier (hx711.cpp): PD_SCK on PA0 (D22, output), DOUT on PA1 (D23, input).
#define PIN_HX711_PORT PORTA
#define PIN_HX711_PIN PINA
#define PIN_HX711_DDR DDRA
#define PIN_HX711_SCK 0
#define PIN_HX711_DOUT 1

#endif
