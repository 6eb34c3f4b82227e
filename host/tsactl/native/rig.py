"""The rig description of ``shared/include/tsa/rig.h``, read through cffi: which channel drives
which plant, the sensors' wiring and transfers, the TCS maximum turns, the soft arm's IMU and
FSRs, the compliant rig's load cell, the SCP actuator's sense circuit and the bicep's cam and
potentiometer.

The firmware (parameter defaults, ADS1115 set-up) and the simulator (plant sensors) compile the
same header, so the experiments, the simulated board's rig layout and the tests read the values
the C side uses. Channels here are 0-based, as in the simulator's API; people (the CLI, logs and
the experiments' API) number them 1..4, one more.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Rig:
    """The rig's channel roles (0-based), sensor wiring and transfers, and limits (``tsa/rig.h``)."""

    arm_channels: tuple[int, ...]  # the three TSAs of the soft arm (ch. 2)
    finger_channel: int            # the TSA soft finger (ch. 3), angle sensor on an ADC pin
    tcs_channel: int               # the TCS (ch. 5-7), length sensor on the ADS1115
    finger_adc_pin: int            # ATmega2560 ADC pin of the finger's angle sensor
    ads1115_address: int           # 7-bit TWI address
    ads1115_pga: int               # PGA code the firmware configures
    ads1115_fsr_v: float           # full scale of that PGA code
    tcs_ads_input: int             # ADS1115 input (AINk) of the SPS-L225-HALS
    finger_v_at_0deg: float        # finger angle sensor: volts at 0 deg ...
    finger_v_at_max_deg: float     # ... and at finger_max_deg (linear in between, clamped outside)
    finger_max_deg: float
    sps_v_at_0mm: float            # SPS-L225-HALS: volts at 0 mm ...
    sps_v_at_range: float          # ... and at sps_range_mm
    sps_range_mm: float
    tcs_max_turns: float           # the TCS channel's soft limit (limit_max_rev): near full coiling the string breaks
    imu_address: int               # the arm's BNO080: 7-bit TWI address
    fsr_adc_pins: tuple[int, ...]  # ATmega2560 ADC pin of the FSR-404 under each arm string
    fsr_rm_ohm: float              # FSR divider: the resistor to ground (the FSR from 5 V to the pin)
    fsr_curve_n: tuple[float, ...]    # the FSR's force-resistance curve: forces (N) ...
    fsr_curve_ohm: tuple[float, ...]  # ... and resistances (straight in log-log between the points)
    hx711_counts_per_n: float      # the compliant rig's load cell through the HX711 at gain 128
    scp_sense_ohm: float           # the SCP actuator's series sense resistor ...
    scp_sense_gain: float          # ... and the gain of its amplifier onto ADC0
    bicep_cam_mm: tuple[float, float, float]  # L0, L1, L2 of L(phi) = L0 - L1 phi + L2 phi^2 (mm, rad)
    bicep_pot_v_at_0deg: float     # the bicep's joint potentiometer: volts at 0 deg ...
    bicep_pot_v_at_180deg: float   # ... and at 180 deg (linear)

    @property
    def plants(self) -> dict[int, str]:
        """The simulated board's rig layout: plant kind per channel (unlisted: "motor_tsa")."""
        return {self.finger_channel: "finger", self.tcs_channel: "tcs"}

    @property
    def finger_v_per_deg(self) -> float:
        return (self.finger_v_at_max_deg - self.finger_v_at_0deg) / self.finger_max_deg

    @property
    def sps_v_per_mm(self) -> float:
        return (self.sps_v_at_range - self.sps_v_at_0mm) / self.sps_range_mm

    def finger_volts(self, angle_deg: np.ndarray | float) -> np.ndarray:
        """The finger's angle sensor output, the angle clamped to 0..finger_max_deg."""
        return self.finger_v_at_0deg + self.finger_v_per_deg * np.clip(angle_deg, 0.0, self.finger_max_deg)

    def sps_volts(self, position_mm: np.ndarray | float) -> np.ndarray:
        """The SPS-L225-HALS output, the position clamped to its range."""
        return self.sps_v_at_0mm + self.sps_v_per_mm * np.clip(position_mm, 0.0, self.sps_range_mm)

    def sps_position_mm(self, volts: np.ndarray | float) -> np.ndarray:
        """The position of an SPS-L225-HALS output (the inverse of sps_volts inside the range)."""
        return (np.asarray(volts, dtype=float) - self.sps_v_at_0mm) / self.sps_v_per_mm


def _as_written(value: float) -> float:
    """A float constant of tsa/rig.h as its declaration writes it (the shortest decimal of the
    float32: 235.376, not 235.37600708)."""
    return float(str(np.float32(value)))


def _read() -> Rig:
    from tsactl.native._tsa_c import ffi, lib  # noqa: PLC0415 - the built extension

    floats = ffi.new("tsa_rig_t *")
    if lib.tsa_rig_get(floats) != lib.TSA_OK:
        raise RuntimeError("tsa_rig_get failed")
    first, count = int(lib.TSA_RIG_ARM_FIRST_CHANNEL), int(lib.TSA_RIG_ARM_CHANNELS)
    return Rig(
        arm_channels=tuple(range(first, first + count)),
        finger_channel=int(lib.TSA_RIG_FINGER_CHANNEL),
        tcs_channel=int(lib.TSA_RIG_TCS_CHANNEL),
        finger_adc_pin=int(lib.TSA_RIG_FINGER_ADC_PIN),
        ads1115_address=int(lib.TSA_RIG_ADS1115_ADDRESS),
        ads1115_pga=int(lib.TSA_RIG_ADS1115_PGA),
        ads1115_fsr_v=float(floats.ads1115_fsr_v),
        tcs_ads_input=int(lib.TSA_RIG_TCS_ADS_INPUT),
        finger_v_at_0deg=float(floats.finger_v_at_0deg),
        finger_v_at_max_deg=float(floats.finger_v_at_max_deg),
        finger_max_deg=float(floats.finger_max_deg),
        sps_v_at_0mm=float(floats.sps_v_at_0mm),
        sps_v_at_range=float(floats.sps_v_at_range),
        sps_range_mm=float(lib.TSA_RIG_SPS_RANGE_MM),
        tcs_max_turns=float(floats.tcs_max_turns),
        imu_address=int(lib.TSA_RIG_IMU_ADDRESS),
        fsr_adc_pins=tuple(int(lib.TSA_RIG_FSR_ADC_FIRST) + k for k in range(count)),
        fsr_rm_ohm=_as_written(floats.fsr_rm_ohm),
        fsr_curve_n=tuple(_as_written(v) for v in floats.fsr_curve_n),
        fsr_curve_ohm=tuple(_as_written(v) for v in floats.fsr_curve_ohm),
        hx711_counts_per_n=_as_written(floats.hx711_counts_per_n),
        scp_sense_ohm=_as_written(floats.scp_sense_ohm),
        scp_sense_gain=_as_written(floats.scp_sense_gain),
        bicep_cam_mm=(_as_written(floats.bicep_cam_l0_mm), _as_written(floats.bicep_cam_l1_mm_per_rad),
                      _as_written(floats.bicep_cam_l2_mm_per_rad2)),
        bicep_pot_v_at_0deg=_as_written(floats.bicep_pot_v_at_0deg),
        bicep_pot_v_at_180deg=_as_written(floats.bicep_pot_v_at_180deg),
    )


#: the rig (tsa/rig.h)
RIG: Rig = _read()
