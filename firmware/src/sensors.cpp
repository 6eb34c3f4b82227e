#include "sensors.h"

#include "control_internal.h"
#include "current.h"
#include "pins.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include <math.h>
#include <util/atomic.h>

#include "imu.h"
#include "twi_bus.h"

namespace {

// ADS1115 config register (datasheet table 8): OS = 0, MUX = 1xx (AINx - GND, the rig's input),
// PGA = the rig's gain, MODE = 0 (continuous), DR = parameter, COMP_QUE = 11 (comparator off).
const uint8_t ADS_CONFIG_HI = (uint8_t)(((4u | TSA_RIG_TCS_ADS_INPUT) << 4) | (TSA_RIG_ADS1115_PGA << 1));
const uint8_t ADS_CONFIG_LO_BASE = 0x03u;  // | DR << 5
const float ADS_VOLTS_PER_CODE = TSA_RIG_ADS1115_FSR_V / 32768.0f;
const float ADC0_VOLTS_PER_CODE = 5.0f / 1024.0f;
static_assert(TSA_RIG_FINGER_ADC_PIN == 0, "the firmware samples ADC0 (pins.h, the adc0_* parameters)");
// FSR-404 dividers (tsa/rig.h, docs/simulator.md "FSR-404", docs/firmware.md): FSR from 5 V to
// ADCn, TSA_RIG_FSR_RM_OHM to ground; force from the rig's force-resistance curve, straight in
// log-log between its points and continued past the last; below the first the part is open.
const float FSR_RM_OHM = (float)TSA_RIG_FSR_RM_OHM;
const uint8_t FSR_POINTS = TSA_RIG_FSR_POINTS;
const float FSR_CURVE_N[FSR_POINTS] PROGMEM = TSA_RIG_FSR_CURVE_N;
const float FSR_CURVE_OHM[FSR_POINTS] PROGMEM = TSA_RIG_FSR_CURVE_OHM;
static_assert(TSA_RIG_FSR_ADC_FIRST == 1 && FW_FSR_COUNT == TSA_RIG_ARM_CHANNELS,
              "the firmware samples the FSRs on ADC1..ADC3 (pins.h, ADC_INPUT_FSRS)");
static_assert(PIN_G2_CS_ADC_FIRST == TSA_RIG_G2_CS_ADC_FIRST && PIN_G2_CS_ADC_FIRST + TSA_NUM_CHANNELS <= 8,
              "the G2 CS lines are ADC4..7 (tsa/rig.h, pins.h)");
const uint16_t ADS_SPS[8] PROGMEM = {8, 16, 32, 64, 128, 250, 475, 860};  // flash: read at configuration only

enum Phase : uint8_t {
    PH_CONFIG = 0,   // write config (pointer 1, two bytes)
    PH_POINTER = 1,  // set the pointer to the conversion register (0)
    PH_READ = 2,     // read two bytes (pointer stays at 0)
};

volatile uint8_t ads_busy;    // an ADS1115 transaction is in flight
volatile uint8_t phase;
uint8_t ads_buf[3];           // the transaction's bytes (written, or read into)
uint8_t config_lo;

uint8_t adc_on, ads_on;
uint8_t ads_due;              // a read is due and waits for the bus (tick only)
// ADC round robin, one conversion a tick over the enabled inputs, each in turn (n inputs: each
// every n ticks). An input is its ADC channel: 0 ADC0, 1..3 the FSRs (ADC1..ADC3), 4 + c channel
// c's G2 CS line (ADC4..ADC7). ADC_INPUT_DISCARD: the inputs changed while a conversion may have
// been under way: its result is dropped.
const uint8_t ADC_INPUT_DISCARD = 0x80;
const uint8_t ADC_INPUT_FSRS = 0x0E;  // ADC1..ADC3
uint8_t adc_input;
uint16_t read_period_ticks;   // ADS reads every this many ticks (its conversion period)
uint16_t read_countdown;

volatile uint16_t adc_code;
volatile uint8_t adc_valid;
volatile uint16_t fsr_code[FW_FSR_COUNT];
volatile uint8_t fsr_valid;    // bit k: FSR k has a conversion since enabling
uint8_t fsr_on;
volatile int16_t ads_code;
volatile uint16_t ads_samples, ads_errors;
volatile uint8_t ads_valid;

// From the TWI ISR: the step's result.
void ads_done(bool ok, uint8_t)
{
    if (!ok) {
        ads_errors = (uint16_t)(ads_errors + 1u);
        ads_valid = 0;
        phase = PH_CONFIG;  // start over (device absent, reset or bus error)
    } else if (phase == PH_READ) {
        ads_code = (int16_t)(((uint16_t)ads_buf[0] << 8) | ads_buf[1]);
        ads_samples = (uint16_t)(ads_samples + 1u);
        ads_valid = 1;
    } else {
        phase = (uint8_t)(phase + 1u);
    }
    ads_busy = 0;
}

// The next step of the sequence, if the bus is idle (tick).
bool start_transaction()
{
    uint8_t ph = phase;
    bool ok;
    ads_busy = 1;
    if (ph == PH_CONFIG) {
        ads_buf[0] = 1;
        ads_buf[1] = ADS_CONFIG_HI;
        ads_buf[2] = config_lo;
        ok = twi::start(FW_ADS1115_ADDRESS, false, ads_buf, 3, ads_done);
    } else if (ph == PH_POINTER) {
        ads_buf[0] = 0;
        ok = twi::start(FW_ADS1115_ADDRESS, false, ads_buf, 1, ads_done);
    } else {
        ok = twi::start(FW_ADS1115_ADDRESS, true, ads_buf, 2, ads_done);
    }
    if (!ok) {
        ads_busy = 0;
    }
    return ok;
}

// The ADC's multiplexer on one round-robin input (AVCC reference, right adjusted).
inline void adc_select(uint8_t input)
{
    ADMUX = (uint8_t)(_BV(REFS0) | (input & 7u));
    ADCSRB = 0;
}

// Inputs of the round robin: bit n ADC channel n.
inline uint8_t adc_inputs()
{
    return (uint8_t)((adc_on ? 1u : 0u) | (fsr_on ? ADC_INPUT_FSRS : 0u) |
                     (uint8_t)(current::g2_mask() << PIN_G2_CS_ADC_FIRST));
}

// Powers the ADC when an input needs it, off when none does (interrupts off).
void adc_configure()
{
    uint8_t inputs = adc_inputs();
    if (inputs == 0) {
        ADCSRA = 0;
        return;
    }
    uint8_t g2 = current::g2_mask();
    if (g2) {
        // PF4..PF7 are the JTAG pins: JTD (written twice within four cycles) frees them
        uint8_t jtd = (uint8_t)(MCUCR | _BV(JTD));
        MCUCR = jtd;
        MCUCR = jtd;
    }
    DIDR0 = (uint8_t)((DIDR0 & ~(0x0Fu << PIN_G2_CS_ADC_FIRST)) | (g2 << PIN_G2_CS_ADC_FIRST));
    if (!(ADCSRA & _BV(ADEN)) || !(inputs & (1u << (adc_input & ~ADC_INPUT_DISCARD)))) {
        adc_input = 0;
        while (!(inputs & (1u << adc_input))) {
            adc_input++;
        }
        adc_select(adc_input);
        adc_input |= ADC_INPUT_DISCARD;  // a conversion under way read the previous input
        ADCSRA = _BV(ADEN) | _BV(ADSC) | _BV(ADPS2) | _BV(ADPS1) | _BV(ADPS0);  // 125 kHz: 104 us
    }
}

}  // namespace

namespace sensors {

void apply(const tsa_params_global_t &g)
{
    uint8_t dr = g.ads_data_rate & 7u;
    // Read once per conversion (or per configured interval): ceil(interval / tick), at least every tick.
    uint32_t conv_us = g.ads_read_interval_ms != 0 ? (uint32_t)g.ads_read_interval_ms * 1000UL
                                                   : (1000000UL + pgm_read_word(&ADS_SPS[dr]) - 1u) / pgm_read_word(&ADS_SPS[dr]);
    uint16_t period = (uint16_t)((conv_us + g.tick_period_us - 1u) / g.tick_period_us);
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        adc_on = (g.sensors_enabled & TSA_SENSOR_ADC0) ? 1 : 0;
        fsr_on = (g.sensors_enabled & TSA_SENSOR_FSR) ? 1 : 0;
        fsr_valid = 0;
        ads_on = (g.sensors_enabled & TSA_SENSOR_ADS1115) ? 1 : 0;
        read_period_ticks = period == 0 ? 1 : period;
        read_countdown = 1;
        config_lo = (uint8_t)(ADS_CONFIG_LO_BASE | (dr << 5));
        if (!ads_busy) {
            phase = PH_CONFIG;  // (re)write the data rate before the next read
        }
        ads_due = 0;
        ads_valid = 0;
        if (adc_on) {
            DIDR0 |= _BV(ADC0D);
        } else {
            adc_valid = 0;
        }
        if (fsr_on) {
            DIDR0 |= (uint8_t)(_BV(ADC1D) | _BV(ADC2D) | _BV(ADC3D));
        }
        adc_configure();
        if (ads_on) {
            twi::init();
        }
    }
    imu::apply(g);
}

void adc_reconfigure()
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { adc_configure(); }
}

void tick()
{
    uint8_t inputs = adc_inputs();
    if (inputs != 0 && (ADCSRA & _BV(ADEN)) && !(ADCSRA & _BV(ADSC))) {
        uint16_t code = ADC;  // the conversion started one tick ago (104 us, long done)
        uint8_t in = adc_input;
        if (in & ADC_INPUT_DISCARD) {
            in = (uint8_t)(in & ~ADC_INPUT_DISCARD);
            adc_input = in;  // the next conversion is of this input: read it next tick
            inputs = (uint8_t)(1u << in);
        } else if (in == 0) {
            adc_code = code;
            adc_valid = 1;
        } else if (in < PIN_G2_CS_ADC_FIRST) {
            fsr_code[in - 1u] = code;
            fsr_valid = (uint8_t)(fsr_valid | (1u << (in - 1u)));
        } else {
            // the duty the bridge held over the last tick, while the CS line settled
            uint8_t c = (uint8_t)(in - PIN_G2_CS_ADC_FIRST);
            current::on_sample(c, code, control::internal::state[c].applied);
        }
        if (inputs != (1u << in)) {
            do {
                in = (uint8_t)((in + 1u) & 7u);
            } while (!(inputs & (1u << in)));
            adc_input = in;
            adc_select(in);
        }
        ADCSRA |= _BV(ADSC);
    }
    if (ads_on) {
        if (--read_countdown == 0) {
            read_countdown = read_period_ticks;
            ads_due = 1;
        }
        // A read due while the bus carries another transaction (the IMU's) waits a tick, not a
        // period: the reads keep the ADS1115's rate.
        if (ads_due && !ads_busy && start_transaction()) {
            ads_due = 0;
        }
    }
}

void sample(Raw *out)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        out->adc0_code = adc_code;
        out->adc0_valid = adc_valid;
        out->ads_code = ads_code;
        out->ads_samples = ads_samples;
        out->ads_errors = ads_errors;
        out->ads_valid = ads_valid;
        for (uint8_t k = 0; k < FW_FSR_COUNT; ++k) {
            out->fsr_code[k] = fsr_code[k];
        }
        out->fsr_valid = fsr_valid;
    }
}

float fsr_volts(const Raw &r, uint8_t k)
{
    if (k >= FW_FSR_COUNT || !(r.fsr_valid & (1u << k))) {
        return NAN;
    }
    return (float)r.fsr_code[k] * ADC0_VOLTS_PER_CODE;
}

float fsr_force_n(const Raw &r, uint8_t k)
{
    if (k >= FW_FSR_COUNT || !(r.fsr_valid & (1u << k))) {
        return NAN;
    }
    uint16_t code = r.fsr_code[k];
    if (code == 0) {
        return 0.0f;  // open: no force
    }
    // The divider inverted at the code's centre: R = Rm (1024 / (code + 1/2) - 1).
    float r_ohm = FSR_RM_OHM * (1024.0f / ((float)code + 0.5f) - 1.0f);
    if (r_ohm <= 0.0f) {
        r_ohm = 1.0f;
    }
    if (r_ohm >= pgm_read_float(&FSR_CURVE_OHM[0])) {
        return 0.0f;  // above the actuation resistance: below the curve's first force the part reads open
    }
    uint8_t i = 0;
    while (i + 2u < FSR_POINTS && r_ohm < pgm_read_float(&FSR_CURVE_OHM[i + 1u])) {
        ++i;
    }
    // F = F_i (R / R_i)^s, s = ln(F_i+1 / F_i) / ln(R_i+1 / R_i): the segment in log-log
    float f0 = pgm_read_float(&FSR_CURVE_N[i]), f1 = pgm_read_float(&FSR_CURVE_N[i + 1u]);
    float r0 = pgm_read_float(&FSR_CURVE_OHM[i]), r1 = pgm_read_float(&FSR_CURVE_OHM[i + 1u]);
    return f0 * expf(logf(r_ohm / r0) * (logf(f1 / f0) / logf(r1 / r0)));
}

uint16_t ads_sample_count()
{
    uint16_t n;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { n = ads_samples; }
    return n;
}

float adc0_value(const Raw &r, const tsa_params_global_t &g)
{
    if (!r.adc0_valid || !(g.sensors_enabled & TSA_SENSOR_ADC0)) {
        return NAN;
    }
    return ((float)r.adc0_code * ADC0_VOLTS_PER_CODE - g.adc0_offset_v) * g.adc0_units_per_v;
}

float length_mm(const Raw &r, const tsa_params_global_t &g)
{
    if (!r.ads_valid || !(g.sensors_enabled & TSA_SENSOR_ADS1115)) {
        return NAN;
    }
    float v = (float)r.ads_code * ADS_VOLTS_PER_CODE;
    return (v - g.sps_v_at_0mm) * ((float)TSA_RIG_SPS_RANGE_MM / (g.sps_v_at_225mm - g.sps_v_at_0mm));
}

}  // namespace sensors
