"""The potentiometer's ADC: offset, gain, noise, resolution, and injected noise spikes."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cts_core.rig import PotCalibration


@dataclass(frozen=True)
class AdcParams:
    """Errors of the simulated ADC relative to the rig file's calibration, in counts."""

    offset_counts: float = 0.0
    gain: float = 1.0
    noise_counts_rms: float = 0.5
    spike_probability: float = 0.0  # per sample: an injected noise spike
    spike_counts: float = 2000.0
    drift_counts_per_h: float = 0.0  # slow drift of the offset with the rig's time


class Adc:
    """Counts = clip(round(gain * ideal + offset + drift * t + noise), 0, 2**bits - 1)."""

    def __init__(
        self,
        calibration: PotCalibration,
        params: AdcParams,
        seed: int,
        transfer: Callable[[float], float] | None = None,
    ) -> None:
        """`transfer`: the potentiometer's real counts for a position (a `SimTruth`'s),
        instead of the rig file's calibration; gain and offset then still apply."""
        self.calibration = calibration
        self.transfer = transfer
        self.params = params
        self._full_scale = (1 << calibration.adc_bits) - 1
        self._rng = np.random.default_rng(seed)

    def sample(self, position_mm: float, time_s: float = 0.0) -> int:
        """One reading at a position; `time_s` (the rig's clock) for the drift."""
        p = self.params
        if self.transfer is not None:
            ideal = self.transfer(position_mm)
        else:
            ideal = self.calibration.mm_to_counts(position_mm)
        value = p.gain * ideal + p.offset_counts + p.drift_counts_per_h * time_s / 3600.0
        if p.noise_counts_rms > 0:
            value += self._rng.normal(0.0, p.noise_counts_rms)
        if p.spike_probability > 0 and self._rng.random() < p.spike_probability:
            value += p.spike_counts * (1 if self._rng.random() < 0.5 else -1)
        return int(min(max(round(value), 0), self._full_scale))
