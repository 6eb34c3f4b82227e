#include "tsa/rig.h"

static const float FSR_CURVE_N[TSA_RIG_FSR_POINTS] = TSA_RIG_FSR_CURVE_N;
static const float FSR_CURVE_OHM[TSA_RIG_FSR_POINTS] = TSA_RIG_FSR_CURVE_OHM;
_Static_assert(sizeof(((tsa_rig_t *)0)->fsr_curve_n) == sizeof FSR_CURVE_N, "tsa_rig_t.fsr_curve_n: TSA_RIG_FSR_POINTS");
_Static_assert(sizeof(((tsa_rig_t *)0)->fsr_curve_ohm) == sizeof FSR_CURVE_OHM, "tsa_rig_t.fsr_curve_ohm: TSA_RIG_FSR_POINTS");

tsa_status_t tsa_rig_get(tsa_rig_t *out)
{
    if (out == 0) {
        return TSA_ERR_NULL;
    }
    out->ads1115_fsr_v = TSA_RIG_ADS1115_FSR_V;
    out->finger_v_at_0deg = TSA_RIG_FINGER_V_AT_0DEG;
    out->finger_v_at_max_deg = TSA_RIG_FINGER_V_AT_MAX_DEG;
    out->finger_max_deg = TSA_RIG_FINGER_MAX_DEG;
    out->sps_v_at_0mm = TSA_RIG_SPS_V_AT_0MM;
    out->sps_v_at_range = TSA_RIG_SPS_V_AT_RANGE;
    out->tcs_max_turns = TSA_RIG_TCS_MAX_TURNS;
    out->fsr_rm_ohm = (float)TSA_RIG_FSR_RM_OHM;
    for (int k = 0; k < TSA_RIG_FSR_POINTS; k++) {
        out->fsr_curve_n[k] = FSR_CURVE_N[k];
        out->fsr_curve_ohm[k] = FSR_CURVE_OHM[k];
    }
    out->hx711_counts_per_n = (float)TSA_RIG_HX711_COUNTS_PER_N;
    out->scp_sense_ohm = (float)TSA_RIG_SCP_SENSE_OHM;
    out->scp_sense_gain = (float)TSA_RIG_SCP_SENSE_GAIN;
    out->bicep_cam_l0_mm = (float)TSA_RIG_BICEP_CAM_L0_MM;
    out->bicep_cam_l1_mm_per_rad = (float)TSA_RIG_BICEP_CAM_L1_MM_PER_RAD;
    out->bicep_cam_l2_mm_per_rad2 = (float)TSA_RIG_BICEP_CAM_L2_MM_PER_RAD2;
    out->bicep_pot_v_at_0deg = (float)TSA_RIG_BICEP_POT_V_AT_0DEG;
    out->bicep_pot_v_at_180deg = (float)TSA_RIG_BICEP_POT_V_AT_180DEG;
    return TSA_OK;
}
