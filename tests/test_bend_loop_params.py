"""The bending space's IMU loop block (tsa_params_bend_t, block "bend") on the host: its defaults
(off), the [bend] section of parameter files with the descriptor table's ranges and the rule
text, and the text of the device's refusal while its fault is latched."""

from __future__ import annotations

import pytest

from tsactl.device import paramfile
from tsactl.device import protocol as p


def test_defaults_are_off_with_a_bounded_correction() -> None:
    d = p.param_defaults("bend")
    assert d["enabled"] == 0 and 0.0 < d["limit_deg"] <= 30.0 and d["ki_per_s"] > 0.0
    assert p.validate_params("bend", p.pack_params("bend", {})).ok


def test_bend_section_is_read_and_checked() -> None:
    ps = paramfile.parse("[bend]\nenabled = 1\nki_per_s = 0.5\nlimit_deg = 4.0\n")
    assert ps.bend == {"enabled": 1, "ki_per_s": 0.5, "limit_deg": 4.0} and not ps.is_empty()
    with pytest.raises(paramfile.ParamFileError, match="ki_per_s"):
        paramfile.parse("[bend]\nki_per_s = 50.0\n")
    bad = paramfile.parse("[bend]\nenabled = 1\nlimit_deg = 0.0\n")
    with pytest.raises(paramfile.ParamFileError, match="a loop allowed no correction corrects nothing"):
        paramfile.validate(bad, {}, {}, "f.toml", base_bend=p.param_defaults("bend"))


def test_latched_fault_refusal_is_explained() -> None:
    nak = {"cmd_type": p.msg_id("set_setpoint"), "error": int(p.lib.TSA_ERR_STATE),
           "field": int(p.lib.TSA_BEND_LOOP_FAULT_STALE), "block": int(p.lib.TSA_NAK_BLOCK_BEND_LOOP)}
    text = p.nak_description(nak)
    assert "IMU loop" in text and "stale_ms" in text and "CLEAR_FAULTS" in text


def test_the_loop_file_is_valid_and_switches_the_loop_on() -> None:
    ps = paramfile.load("params/arm_imu_loop.toml")
    assert ps.bend["enabled"] == 1 and set(ps.bend) == {f.name for f in paramfile.fields("bend")}
    assert not ps.global_ and not any(ps.channels.values())
    paramfile.validate(ps, {}, {}, "params/arm_imu_loop.toml", base_bend=p.param_defaults("bend"))
    # the file's values are the device's defaults but for enabled
    assert {k: v for k, v in ps.bend.items() if k != "enabled"} == pytest.approx(
        {k: v for k, v in p.param_defaults("bend").items() if k in ps.bend and k != "enabled"})


def test_status_line_names_the_state_and_the_correction() -> None:
    from tsactl.commands.status import bend_loop_text

    bits = p.BEND_LOOP_BITS
    line = bend_loop_text({"state": bits["enabled"] | bits["fault_stale"], "correction_centideg": [150, -25],
                           "error_centideg": [0, 0], "updates": 7})
    assert "fault_stale" in line and "enabled" in line and "active" not in line
    assert "(1.50, -0.25) deg" in line and "7 reports" in line
    assert set(bits) == {"enabled", "active", "integrating", "saturated", "fault_stale", "fault_absent"}


def test_params_check_counts_the_bend_section_and_refuses_a_bad_one(tmp_path) -> None:
    from click.testing import CliRunner

    from tsactl.cli import main

    res = CliRunner().invoke(main, ["params", "check", "params/arm_imu_loop.toml"])
    n = len(paramfile.fields("bend"))
    assert res.exit_code == 0 and f"0 global fields, 0 channel fields, {n} bend fields" in res.output
    bad = tmp_path / "bad.toml"
    bad.write_text("[bend]\nenabled = 1\nlimit_deg = 0.0\n")
    res = CliRunner().invoke(main, ["params", "check", str(bad)])
    assert res.exit_code != 0 and "a loop allowed no correction corrects nothing" in res.output
