"""Injected faults for robustness studies: sEMG electrodes, joint sensors, actuators.

A ``Fault`` names what breaks, on which channel, from when, and how badly:

- ``electrode_dropout``: sEMG channel ``channel`` reads only electrode noise from ``onset_s``;
- ``electrode_saturation``: that channel clips at ``magnitude`` (mV) from ``onset_s``;
- ``sensor_noise``: joint-angle sensor ``channel`` gets Gaussian noise of std ``magnitude`` (rad),
  sampled at 1 kHz and held, plus a bias of ``bias`` (rad), from ``onset_s``;
- ``sensor_freeze``: that joint-angle reading freezes at its value at ``onset_s``;
- ``actuator_loss``: actuator ``channel`` delivers only (1 - ``magnitude``) of its torque from
  ``onset_s``.

sEMG faults edit the raw recording before playback; the others are a ``SignalFault`` system placed
on the measured joint angles or on the applied torque. Everything is seeded.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.framework import LeafSystem

from exo_drake.params import check_choice, check_integer, check_range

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


class SignalFault(LeafSystem):
    """A faulty sensor or actuator on a vector signal: input ``nominal``, output ``faulty``.

    Modes (``Fault.kind``): sensor_noise (noise held at 1 kHz + bias), sensor_freeze, actuator_loss
    (scale by 1 - magnitude). The fault is inactive before ``onset_s``.
    """

    def __init__(self, size: int, fault: Fault, duration_s: float, period_s: float = 1e-3):
        super().__init__()
        if fault.channel >= size:
            raise ValueError(f"fault channel={fault.channel} but the signal has {size} entries")
        self.fault = fault
        self._u = self.DeclareVectorInputPort("nominal", size)
        n = int(np.ceil(duration_s / period_s)) + 2
        self._noise = np.random.default_rng(fault.seed).standard_normal(n) * fault.magnitude
        self._period = period_s
        self._frozen = self.DeclareDiscreteState(1) if fault.kind == "sensor_freeze" else None
        if self._frozen is not None:
            self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._latch)
        self.DeclareVectorOutputPort("faulty", size, self._calc)

    def _latch(self, context, state):
        if context.get_time() <= self.fault.onset_s:
            state.set_value(self._frozen, [self._u.Eval(context)[self.fault.channel]])

    def _calc(self, context, output):
        f, t = self.fault, context.get_time()
        y = np.array(self._u.Eval(context), copy=True)
        if t >= f.onset_s:
            j = f.channel
            if f.kind == "sensor_noise":
                y[j] += f.bias + self._noise[min(int(t / self._period), len(self._noise) - 1)]
            elif f.kind == "sensor_freeze":
                y[j] = context.get_discrete_state(self._frozen).get_value()[0]
            elif f.kind == "actuator_loss":
                y[j] *= 1.0 - f.magnitude
        output.SetFromVector(y)
