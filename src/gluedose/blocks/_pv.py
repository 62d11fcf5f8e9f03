"""PV validation of one loop: failed read, NaN/Inf, limits, spike, frozen (the status bits).

In this order, each a status bit (:class:`~gluedose.blocks.Status`); a sample with any of them
is bad and never reaches the controller:

1. read failed or timed out (``io_read``): nothing was read. The PV bits of the last period
   (``pv_limit``, ``pv_frozen``, ``pv_spike``, ``pv_nan``) and ``cv_readback`` are *held*, not
   cleared: a lost read says nothing about the sensor, so an alarm on it neither clears nor
   re-raises because a reply was late.
2. NaN or Inf (``pv_nan``).
3. outside [``pv_min``, ``pv_max``] (``pv_limit``).
4. spike (``pv_spike``): |pv − last good pv| > ``pv_rate_max``·T·(samples since it).
5. frozen (``pv_frozen``), by whichever of two rules fires first (:class:`FrozenDetector`):

   * **noise rule** — a real flowmeter's reading carries noise, so it never repeats exactly:
     a PV that repeats (|Δpv| ≤ q, q = max(``frozen_tolerance``, ``pv_resolution``/2)) for n
     samples in a row is frozen, with n the least number ≥ :data:`MIN_REPEATS` for which a
     healthy sensor would do it less than once in 10⁹ stretches: pⁿ ≤ 10⁻⁹, p the chance of
     one repeat. With the noise level σ known (``noise_std``: given in ``[loop]``, taken from
     the scenario on the twin) p = erf(q/(2σ)) (the difference of two readings is N(0, 2σ²));
     otherwise p is *estimated online* as the share of repeats among the good samples (a
     forgetting window of :data:`ESTIMATE_WINDOW` samples, Laplace's rule, usable from
     :data:`ESTIMATE_MIN` samples on). The rule is off while p > :data:`NOISY_P` (a PV that
     often repeats, e.g. a tag the PLC updates slower than the loop runs, is not "noisy").
     ``frozen_repeats`` > 0 fixes n.
   * **model rule** (a noiseless PV, or before the estimate is ready): unchanged for
     ``frozen_samples`` samples while the applied output moved by more than
     ``frozen_output_move`` — the plant should have moved by more than its resolution for the
     output applied; the default ``frozen_samples`` is two dead times plus one second (a plant
     at rest during its dead time reads a constant PV while the pump moves).

   Flagged until the PV changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gluedose.blocks._status import Status

MIN_REPEATS = 5  #: fewest repeats the noise rule ever calls frozen
FALSE_ALARM = 1e-9  #: p**n at most this: a healthy sensor's chance of n repeats
NOISY_P = 0.9  #: the noise rule is off while a repeat is more likely than this
ESTIMATE_WINDOW = 10_000  #: [samples] forgetting window of the online repeat estimate
ESTIMATE_MIN = 200  #: [samples] the online estimate is used from this many samples on
HOLD_ON_IO = Status.PV_LIMIT | Status.PV_FROZEN | Status.PV_SPIKE | Status.PV_NAN \
    | Status.CV_READBACK


def repeats_needed(p: float, fixed: int = 0) -> int | None:
    """Repeats n that make a PV frozen for a repeat chance ``p`` (None: the rule is off).

    Examples
    --------
    >>> repeats_needed(0.0), repeats_needed(0.5), repeats_needed(0.95)
    (5, 30, None)
    """
    if fixed > 0:
        return fixed
    if p > NOISY_P:
        return None
    if p <= 0.0:
        return MIN_REPEATS
    return max(MIN_REPEATS, math.ceil(math.log(FALSE_ALARM) / math.log(p)))


def repeat_chance(noise_std: float, q: float) -> float:
    """Chance that two readings with noise σ agree within q: erf(q/(2σ)) (1 for σ = 0)."""
    if not noise_std > 0:
        return 1.0
    return math.erf(q / (2.0 * noise_std))


@dataclass(slots=True)
class FrozenDetector:
    """The frozen-PV rules (module docstring) over the raw good readings of one loop.

    Parameters
    ----------
    samples : int
        Model rule: samples unchanged while the output moved (0: model rule off).
    output_move : float
        Model rule: the applied output must have moved by more than this [output units].
    tolerance : float
        |Δpv| up to this is a repeat [PV units].
    resolution : float
        The PV's resolution [PV units] (0: a floating-point value).
    noise_std : float or None
        The PV's noise σ [PV units] (None: not known).
    estimate : bool
        Without ``noise_std``: estimate the repeat chance online (False: noise rule off).
    fixed_repeats : int
        Noise rule's n when > 0 (0: from the chance of a repeat).
    """

    samples: int = 0
    output_move: float = 0.0
    tolerance: float = 0.0
    resolution: float = 0.0
    noise_std: float | None = None
    estimate: bool = False
    fixed_repeats: int = 0
    run: int = 0  # repeats in a row so far
    frozen: bool = False
    _last: float | None = None
    _u0: float = 0.0
    _n_eff: float = 0.0
    _r_eff: float = 0.0

    @property
    def q(self) -> float:
        """The repeat tolerance [PV units]."""
        return max(self.tolerance, 0.5 * self.resolution)

    def repeat_p(self) -> float | None:
        """The chance of one repeat in healthy operation (None: not known yet)."""
        if self.noise_std is not None:
            return repeat_chance(self.noise_std, self.q)
        if not self.estimate or self._n_eff < ESTIMATE_MIN:
            return None
        return (self._r_eff + 1.0) / (self._n_eff + 2.0)

    def repeats_needed(self) -> int | None:
        """n of the noise rule now (None: the rule is off)."""
        p = self.repeat_p()
        return None if p is None else repeats_needed(p, self.fixed_repeats)

    def lost(self) -> None:
        """A NaN/Inf reading: the stretch restarts."""
        self._last = None
        self.run = 0
        self.frozen = False

    def update(self, pv: float, u_applied: float) -> bool:
        """Feed one finite reading and the output applied now; return whether it is frozen."""
        repeat = self._last is not None and abs(pv - self._last) <= self.q
        self._last = pv
        if not repeat:
            self.run = 0
            self._u0 = u_applied
            self.frozen = False
        else:
            self.run += 1
        if self.estimate and self.noise_std is None and not self.frozen:  # healthy samples only
            lam = 1.0 - 1.0 / ESTIMATE_WINDOW
            self._n_eff = self._n_eff * lam + 1.0
            self._r_eff = self._r_eff * lam + (1.0 if repeat else 0.0)
        if not self.frozen and self.run > 0:
            n = self.repeats_needed()
            if n is not None and self.run >= n:
                self.frozen = True
            elif self.samples and self.run >= self.samples \
                    and abs(u_applied - self._u0) > self.output_move:
                self.frozen = True
        return self.frozen
