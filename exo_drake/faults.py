"""Injected faults for robustness studies: sEMG electrodes, joint sensors, actuators.

A ``Fault`` names what breaks, on which channel, from when, and how badly:

- ``electrode_dropout``: sEMG channel ``channel`` reads only electrode noise from ``onset_s``;
- ``electrode_saturation``: that channel clips at ``magnitude`` (mV) from ``onset_s``;
- ``sensor_noise``: joint-angle sensor ``channel`` gets Gaussian noise of std ``magnitude`` (rad),
  sampled at 1 kHz and held, plus a bias of ``bias`` (rad), from ``onset_s``;
- ``sensor_freeze``: that joint-angle reading freezes at its value at ``onset_s``;
- ``actuator_loss``: actuator ``channel`` delivers only (1 - ``magnitude``) of its torque from
  ``onset_s``.

sEMG faults edit the raw recording before playback; the others are a ``SignalFault`` block placed
on the measured joint angles or on the applied torque, sampled at 1 kHz: they act from the first
sample at or after ``onset_s``. Everything is seeded.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from exo_drake.block import (
    STATE,
    Block,
    DiscreteState,
    InputPort,
    KernelCall,
    OutputPort,
    block_system,
)
from exo_drake.kernels import kernel
from exo_drake.params import check_choice, check_integer, check_range
from exo_drake.scalar import greater, less_equal, result_array, select, table_entry

FAULT_KINDS = ("none", "electrode_dropout", "electrode_saturation", "sensor_noise",
               "sensor_freeze", "actuator_loss")
SEMG_FAULTS = ("electrode_dropout", "electrode_saturation")
SENSOR_FAULTS = ("sensor_noise", "sensor_freeze")


@dataclasses.dataclass(frozen=True)
class Fault:
    """One injected fault (``kind="none"``: nominal run)."""

    kind: str = "none"
    channel: int = 0
    onset_s: float = 0.0
    magnitude: float = 0.0
    bias: float = 0.0
    seed: int = 0

    def __post_init__(self):
        check_choice("kind", self.kind, set(FAULT_KINDS))
        check_integer("channel", self.channel, 0)
        check_integer("seed", self.seed, 0)
        check_range("onset_s", self.onset_s, 0.0)
        check_range("magnitude", self.magnitude, 0.0)
        if self.kind == "actuator_loss":
            check_range("magnitude", self.magnitude, 0.0, 1.0)


def apply_semg_fault(raw: np.ndarray, fs: float, fault: Fault) -> np.ndarray:
    """The raw sEMG with an electrode fault applied (a copy; other faults: unchanged)."""
    if fault.kind not in SEMG_FAULTS:
        return raw
    if fault.channel >= raw.shape[1]:
        raise ValueError(f"fault channel={fault.channel} but the recording has {raw.shape[1]}")
    out = np.array(raw, copy=True)
    k = min(int(round(fault.onset_s * fs)), raw.shape[0])
    if fault.kind == "electrode_dropout":
        rng = np.random.default_rng(fault.seed)
        out[k:, fault.channel] = 0.01 * rng.standard_normal(out.shape[0] - k)
    else:
        out[k:, fault.channel] = np.clip(out[k:, fault.channel], -fault.magnitude,
                                         fault.magnitude)
    return out


NOISE, FREEZE, LOSS = 0, 1, 2
"""``faulty_signal_kernel``'s codes of the ``SignalFault`` kinds (any other kind: -1, no fault)."""
_KIND_CODES = {"sensor_noise": NOISE, "sensor_freeze": FREEZE, "actuator_loss": LOSS}


def onset_sample(fault: Fault, period_s: float) -> int:
    """The first sample k (at t = k period_s) at or after ``fault.onset_s``: the one the fault
    acts from."""
    return max(int(np.ceil(fault.onset_s / period_s - 1e-9)), 0)


@kernel
def fault_sample_kernel(u, x, channel, first):
    """One sample of ``SignalFault``'s state x = [samples taken, held reading]: the count goes
    up by one and the reading of ``channel`` is latched at every sample up to and including the
    onset sample ``first`` (what a frozen sensor then keeps)."""
    out = result_array(2, u, x)
    out[0] = x[0] + 1.0
    out[1] = select(less_equal(x[0], first), u[channel], x[1])
    return out


@kernel
def faulty_signal_kernel(u, x, kind, channel, first, bias, loss, noise):
    """``SignalFault``'s output: u with entry ``channel`` faulty once the onset sample ``first``
    has been taken (x[0] > first): plus ``bias`` and the noise of the latest sample
    (``sensor_noise``, rad), the held reading x[1] (``sensor_freeze``), or scaled by
    1 - ``loss`` (``actuator_loss``)."""
    y = result_array(u.shape[0], u, x)
    for i in range(u.shape[0]):
        y[i] = u[i]
    active = greater(x[0], first)
    j = channel
    if kind == NOISE:
        y[j] = select(active, u[j] + bias + table_entry(noise, x[0] - 1.0), u[j])
    elif kind == FREEZE:
        y[j] = select(active, x[1], u[j])
    elif kind == LOSS:
        y[j] = select(active, (1.0 - loss) * u[j], u[j])
    return y


@block_system("SignalFault_")
def SignalFault_(size: int = 1, fault: Fault = Fault(), duration_s: float = 0.0,
                 period_s: float = 1e-3) -> Block:
    """A faulty sensor or actuator on a vector signal: input ``nominal``, output ``faulty``.

    Modes (``Fault.kind``): sensor_noise (Gaussian noise of std ``magnitude`` drawn per sample
    and held, plus ``bias``), sensor_freeze, actuator_loss (scale by 1 - magnitude); any other
    kind passes the signal through. The fault's electronics are sampled at ``period_s``: it acts
    from the first sample at or after ``onset_s`` (``onset_sample``), so every change of the
    output falls on that grid, where the 1 kHz control samples fall too (an integrator then
    never steps across a jump). Discrete state [samples taken, held reading].
    """
    if fault.channel >= size:
        raise ValueError(f"fault channel={fault.channel} but the signal has {size} entries")
    n = int(np.ceil(duration_s / period_s)) + 2
    noise = np.random.default_rng(fault.seed).standard_normal(n) * fault.magnitude
    first = float(onset_sample(fault, period_s))
    output = KernelCall(faulty_signal_kernel, ("nominal", STATE),
                        (_KIND_CODES.get(fault.kind, -1), fault.channel, first,
                         float(fault.bias), float(fault.magnitude), noise))
    return Block(inputs=(InputPort("nominal", size),),
                 state=DiscreteState(np.zeros(2), period_s, KernelCall(
                     fault_sample_kernel, ("nominal", STATE), (fault.channel, first))),
                 outputs=(OutputPort("faulty", size, call=output),))


SignalFault = SignalFault_[None]
