/* ATmega2560 program timing the shared model functions in simavr (tests/c/simavr_cycles.c).
 * Before each call it writes the call's id to GPIOR0, after it writes 0; the harness records the
 * CPU cycle of each write. Inputs come from volatile variables so nothing is constant-folded. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <stdint.h>

#include "tsa/dynamics.h"
#include "tsa/manipulator.h"
#include "tsa/tsa_kin.h"

volatile float in_contraction = 0.012f, in_turns = 12.5f, in_beta = 0.8f, in_alpha = 2.0f, in_theta = 80.0f;
volatile float in_load = 5.0f, in_volts = 6.0f;
volatile float sink;
volatile uint8_t status_sink;

#define MARK(id) (GPIOR0 = (uint8_t)(id))

int main(void)
{
    tsa_kin_params_t kin, kin_var;
    tsa_manip_params_t manip;
    tsa_reduced_params_t red;
    tsa_compliant_params_t comp;
    tsa_kin_recursive_t rec;
    tsa_manip_inverse3_plan_t plan;
    float out, a, c, b;
    float th3[3];
    float x[2];
    const int8_t dir[3] = {1, 1, 1};
    tsa_kin_params_default(&kin);
    kin_var = kin;
    kin_var.variable_radius = 1u;
    tsa_manip_params_default(&manip);
    tsa_reduced_params_default(&red);
    tsa_compliant_params_default(&comp);
    tsa_kin_recursive_init(&rec, &kin);

    MARK(1); MARK(0); /* marker overhead */
    MARK(2); status_sink = tsa_kin_turns_from_contraction(&kin, in_contraction, 1, &out); MARK(0); sink = out;
    MARK(3); status_sink = tsa_kin_turns_from_contraction(&kin_var, in_contraction, 1, &out); MARK(0); sink = out;
    MARK(4); status_sink = tsa_kin_contraction_from_turns(&kin, in_turns, &out); MARK(0); sink = out;
    MARK(5); status_sink = tsa_kin_contraction_from_turns(&kin_var, in_turns, &out); MARK(0); sink = out;
    MARK(6); status_sink = tsa_kin_recursive_update(&rec, &kin, in_theta, &out); MARK(0); sink = out;
    MARK(7); status_sink = tsa_kin_jacobian(&kin, in_theta, &out); MARK(0); sink = out;
    MARK(8); status_sink = tsa_manip_inverse3(&manip, in_beta, in_alpha, dir, th3); MARK(0); sink = th3[0];
    th3[0] = in_theta; th3[1] = 0.5f * in_theta; th3[2] = 0.0f;
    MARK(9); status_sink = tsa_manip_forward3(&manip, th3, &a, &c, &b); MARK(0); sink = a + b + c;
    x[0] = in_theta; x[1] = 1.0f;
    MARK(10); status_sink = tsa_reduced_deriv(&red, x, in_volts, th3); MARK(0); sink = th3[1];
    MARK(11); status_sink = tsa_rk4_step(tsa_reduced_deriv_fn, &red, x, 2u, in_volts, 1e-3f); MARK(0); sink = x[0];
    MARK(12); status_sink = tsa_compliant_kinetostatic(&comp, in_theta, in_load, &out, &a); MARK(0); sink = out;
    status_sink = tsa_manip_inverse3_prepare(&manip, dir, &plan);
    MARK(13); status_sink = tsa_manip_inverse3_turns(&plan, in_beta, in_alpha, th3); MARK(0); sink = th3[0];
    GPIOR1 = 1; /* done */
    cli();
    sleep_enable();
    sleep_cpu();
    return 0;
}
