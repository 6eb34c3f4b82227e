"""The dissertation's models on the host, evaluated by the shared C (``tsactl.native._tsa_c``).

Modules: ``kinematics`` (TSA, ch. 2.3.2; compliant kinetostatics, ch. 4), ``manipulator`` (the
soft manipulator, ch. 2), ``dynamics`` ((2.35), (4.3)-(4.4)), ``robot_params`` (the parameter
sets, Table 2.2 and ch. 4), ``preisach`` (the expanded Preisach operator and its identification,
ch. 3), ``tcs`` (the coil models of the twisted and coiled string and their identification,
ch. 7), ``adaptive`` (the estimator, MRAC and baselines of ch. 4.3-4.4). This package re-exports the kinematics, manipulator and dynamics functions, so
``tsactl.models.contraction(turns)`` works as it reads.

Units: kinematic inputs are motor angles in turns (revolutions, the unit of the seed and of
the firmware), outputs are SI (m, rad, m/rad). Dynamics use SI states [theta_rad, omega_rad_s].
Array arguments broadcast against each other. C computes in float32; results are float64
arrays holding float32 values.

A status error from C raises :class:`ModelDomainError` (a ``ValueError``) naming the function,
the argument, the index, the value and the allowed domain. Equations: ``docs/models.md``.
"""

from tsactl.models._c_arrays import TWO_PI, ArrayLike, FloatArray, ModelDomainError, status_name
from tsactl.models.dynamics import compliant_deriv, compliant_simulate, reduced_deriv, reduced_simulate
from tsactl.models.kinematics import (
    compliant_kinetostatic,
    contraction,
    jacobian,
    jacobian_lin,
    length,
    lin_tolerance,
    lin_turns_limit,
    lin_utilisation,
    radius,
    radius_from_length,
    radius_rate,
    recursive_length,
    turns_from_contraction,
    turns_from_length,
)
from tsactl.models.manipulator import (
    BEND_DOMAIN,
    DIRECTION_DOMAIN,
    RateModel,
    bend_angle,
    bend_angle_alt,
    bend_rate,
    single_tsa_inverse,
    three_tsa_forward,
    three_tsa_inverse,
    three_tsa_inverse_device,
)
from tsactl.models.robot_params import TABLE_2_2, CompliantParams, RobotParams, TSAParams

__all__ = [
    "ArrayLike", "BEND_DOMAIN", "CompliantParams", "DIRECTION_DOMAIN", "FloatArray", "ModelDomainError", "RateModel",
    "RobotParams", "TABLE_2_2", "TSAParams", "TWO_PI", "bend_angle", "bend_angle_alt", "bend_rate",
    "compliant_deriv", "compliant_kinetostatic", "compliant_simulate", "contraction", "jacobian", "jacobian_lin",
    "length", "lin_tolerance", "lin_turns_limit", "lin_utilisation", "radius", "radius_from_length", "radius_rate",
    "recursive_length", "reduced_deriv", "reduced_simulate", "single_tsa_inverse", "status_name",
    "three_tsa_forward", "three_tsa_inverse", "three_tsa_inverse_device", "turns_from_contraction", "turns_from_length",
]
