// The arm's IMU: a BNO080 (SparkFun breakout) on the shared TWI bus (tsa/rig.h), spoken to in SHTP
// (BNO080 datasheet 1000-3927 1.3.2, 1.4; docs/simulator.md "BNO080"). The driver runs in the
// main loop (poll), one non-blocking TWI transaction at a time (twi_bus.h): wait for the part
// (address NAKed while it boots), drain its start-up cargos, read its product ID, ask for the
// rotation vector every FW_IMU_INTERVAL_US, then read its input reports. The advertisement
// arriving again means the part reset: it asks again. NAKs are retried later; a part that stays
// away or stops reporting raises TSA_IMU_FAULT_* (tsa/messages.h), and the tick never waits.
// Angles from the quaternion (integers, main loop: imu.cpp): Tait-Bryan roll-pitch-yaw (intrinsic z-y'-x'',
// R = Rz(yaw) Ry(pitch) Rx(roll), as the SparkFun library), and the bend beta = the angle of the
// tip's z axis from the base's, its direction alpha = atan2(z_y, z_x) (docs/simulator.md).
#ifndef TSA_FW_IMU_H
#define TSA_FW_IMU_H

#include <stdint.h>

#include "tsa/params.h"
#include "tsa/rig.h"

// The core build (TSA_FW_MODELS=0, the RAM budget) leaves the driver out: TSA_SENSOR_IMU is then
// accepted and does nothing (state 0, telemetry fields TSA_TELEMETRY_NONE).
#ifndef TSA_FW_IMU
#if defined(TSA_FW_MODELS) && !TSA_FW_MODELS
#define TSA_FW_IMU 0
#else
#define TSA_FW_IMU 1
#endif
#endif

namespace imu {

#define FW_IMU_ADDRESS TSA_RIG_IMU_ADDRESS  // 7-bit TWI address (tsa/rig.h)
#define FW_IMU_INTERVAL_US 10000UL  // rotation vector report interval (100 Hz)

// What telemetry carries (atomic copy; angles in 0.01 deg, TSA_TELEMETRY_NONE before a report).
struct Angles {
    int16_t roll, pitch, yaw;
    int16_t q[4];          // the report's quaternion i, j, k, real (Q14): the bend and direction (tip)
    uint32_t sample_tick;  // control tick of the report's sample instant
    uint8_t state;         // TSA_IMU_* bits
    uint8_t valid;         // a report has been decoded since enabling
};

// Driver counters and the product ID (GET_MODELS).
struct Info {
    uint32_t part_number;  // 0: not identified
    uint32_t build;
    uint8_t sw_major, sw_minor, reset_cause, state;
    uint16_t naks, resets, reports, lost_reports, feature_requests;
};

void apply(const tsa_params_global_t &g);  // enable/disable (TSA_SENSOR_IMU), tick period
void poll();                               // main loop: advance the driver, decode reports
void angles(Angles *out);
// The bend beta and direction alpha (0.01 deg) of the tip's z axis from a report's quaternion;
// false before the first report (main loop: two atan2 and two square roots).
bool tip(const Angles &a, int16_t *bend, int16_t *direction);
void info(Info *out);
uint8_t state();

}  // namespace imu

#endif
