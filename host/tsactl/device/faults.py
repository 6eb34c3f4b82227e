"""Channel fault bits by name (tsa/messages.h TSA_FAULT_*, read through cffi), and which of them
a new command may clear by itself.

A run, a move or a hold starts only when none of its channels has a fault in ``NEEDS_CLEAR``:
an e-stop, a soft limit passed by the measured position, a stall, a G2 driver's fault line. Those have a cause on the rig
that a person looks at first, so only an explicit ``tsactl stop --clear`` (``Board.clear_faults``)
clears them. ``lease`` means the last host went away: the host starting the command takes the
lease over and clears it, with the flags of the last command (``sp_clamped``, ``underrun``,
``encoder``, ``model``), so each run's telemetry flags its own events (docs/cli.md, "Faults").
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from tsactl.device import protocol as p

#: every fault bit by name, lowest bit first (tsa/messages.h TSA_FAULTS, through protocol.FAULTS)
BITS: dict[str, int] = {f.name: f.value for f in p.FAULTS}
#: the firmware's latched faults, that turn a channel's output off (LIMIT | STALL | LEASE | ESTOP | DRIVER)
STOPPING: int = sum(f.value for f in p.FAULTS if f.latched)
#: latched faults that only an explicit clear (tsactl stop --clear, Board.clear_faults) may clear:
#: every latched one but the lease expiry
NEEDS_CLEAR: int = sum(f.value for f in p.FAULTS if f.latched and f.name != "lease")
#: what a command that moves channels clears on them when nothing in NEEDS_CLEAR is set
CLEARED_BY_A_NEW_COMMAND: int = 0xFFFF & ~NEEDS_CLEAR


def names(bits: int) -> list[str]:
    """The names of the bits set in ``bits``, lowest bit first."""
    return p.fault_names(int(bits))


def text(bits: int) -> str:
    """``estop,lease`` (or ``-`` when none)."""
    return ",".join(names(bits)) or "-"


def blocking(faults_by_channel: Mapping[int, int], channels: Iterable[int]) -> dict[int, list[str]]:
    """Channel (1-based) -> names of its faults that need an explicit clear, for those of ``channels`` that have any."""
    out = {}
    for ch in channels:
        bits = int(faults_by_channel[ch]) & NEEDS_CLEAR
        if bits:
            out[ch] = names(bits)
    return out


def refusal(what: str, latched: Mapping[int, list[str]]) -> str:
    """The message of a command refused for latched faults: which, and the command that clears them."""
    where = "; ".join(f"channel {ch}: {','.join(n)}" for ch, n in sorted(latched.items()))
    return (f"{what} refused: latched faults ({where}); a run does not clear them. Check the rig, then clear them "
            "with `tsactl stop --clear` (Python: Board.clear_faults())")


def stopped_during(what: str, latched: Mapping[int, list[str]]) -> str:
    """The message of a command during which a latched fault stopped channels."""
    where = "; ".join(f"channel {ch}: {','.join(n)}" for ch, n in sorted(latched.items()))
    return (f"{what}: a latched fault stopped a channel during it ({where}). Check the rig, then clear it with "
            "`tsactl stop --clear` (Python: Board.clear_faults())")
