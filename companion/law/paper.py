"""The seed paper's algorithm, as its appendix MATLAB prints it (``mode: paper``).

Faithful to the printed code, including where it disagrees with the paper's text:

* **Attraction direction.** Text (eq. 2): f_A pulls robot i toward neighbour j. Code:
  ``F_attr(i,:) = Robot_Location_C(i,:) − Robot_Location_C(i+1,:)``, which points from
  i+1 to i, i.e. pushes i *away* from its neighbour, with magnitude D. Printed code kept.
* **Repulsion direction and scale.** Text (eq. 3): M/D² − M/Rd², pushing apart. Code:
  ``−(M/D² − M/Sep²)/D·(x_i − x_{i+1})``: the sign makes it pull i *toward* i+1, and it
  uses the robot separation, not Rd. Printed code kept.
* **Topology is one-sided.** Robot i feels only i+1 (and N feels 1), not i−1.
* **β rule.** Text: ``SD ≤ TH3 & Rc − Avr > TH4``. Code: ``SD < TH33 &&
  Robot_Seperation − Avr > TH44``. Printed code kept.
* **Global quantities.** Avr and SD are the mean and population std of all N ring
  distances, so every robot uses the same α and β (the MATLAB loops compute them once).
* **Guards added** (MATLAB would produce NaN): coincident neighbours give zero topology
  force, and a zero or non-finite resultant force gives zero velocity.

One call is one iteration of the MATLAB ``while`` loop: positions move by the velocity
times ``dt`` (``dt = 1`` is the paper's iteration).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from companion.law.params import PaperParams
from companion.law.speed import saturate_rows

FloatArray = NDArray[np.float64]

_ALPHA = {"attract": (0.9, 0.1), "repel": (0.1, 0.9), "balanced": (0.5, 0.5)}
_BETA = {"guidance": (0.9, 0.1), "topology": (0.1, 0.9), "balanced": (0.5, 0.5)}


def robot_separation(params: PaperParams, n: int) -> float:
    """``Robot_Seperation = 2·π·C_C/(N−1)``."""
    return 2.0 * np.pi * params.radius / max(n - 1, 1)


@dataclass(frozen=True)
class PaperStep:
    """One iteration's velocity (N, 2) and the quantities its convergence test needs."""

    velocity: FloatArray
    ring_distance: FloatArray  # Distance_M (N,)
    centre_distance: FloatArray  # Distance_M_CE (N,)
    avr: float
    sd: float
    alpha: str
    beta: str


def paper_step(positions: FloatArray, path_point: FloatArray, params: PaperParams) -> PaperStep:
    """Velocities of all N robots (index order is the ring order) toward ``path_point``."""
    x = np.asarray(positions, dtype=np.float64)
    n = x.shape[0]
    sep = robot_separation(params, n)
    th = params.threshold_fraction * sep
    M = params.repulsion_constant

    to_centre = path_point[None, :] - x
    centre_distance = np.hypot(to_centre[:, 0], to_centre[:, 1])
    force_g = to_centre * (centre_distance - params.radius)[:, None]

    diff = x - np.roll(x, -1, axis=0)  # x_i − x_{i+1}, and x_N − x_1
    d = np.hypot(diff[:, 0], diff[:, 1])
    far = d > sep
    near = (d < sep) & (d > 0.0)
    f_attr = np.where(far[:, None], diff, 0.0)
    safe_d = np.where(near, d, 1.0)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        # Nearly coincident robots overflow here; saturate_rows() turns that into zero velocity.
        scale = -(M / safe_d**2 - M / sep**2) / safe_d
        f_repu = np.where(near[:, None], scale[:, None] * diff, 0.0)

    avr = float(np.mean(d))
    sd = float(np.std(d))  # std(Distance_M, 1, 2): population
    if avr - sep > th:
        alpha = "attract"
    elif sep - avr > th:
        alpha = "repel"
    else:
        alpha = "balanced"
    a_a, a_r = _ALPHA[alpha]
    force_t = a_a * f_attr + a_r * f_repu

    if sd < th and sep - avr > th:
        beta = "guidance"
    elif sd > th:
        beta = "topology"
    else:
        beta = "balanced"
    b_g, b_t = _BETA[beta]
    force = b_g * force_g + b_t * force_t
    return PaperStep(
        velocity=saturate_rows(np.ascontiguousarray(force), params.v_max),
        ring_distance=d,
        centre_distance=centre_distance,
        avr=avr,
        sd=sd,
        alpha=alpha,
        beta=beta,
    )


def paper_converged(step: PaperStep, new_positions: FloatArray, params: PaperParams) -> bool:
    """The appendix's test to move on to the next path point (``Check1 = 1``).

    ``SD < TH3``, ``|Sep − mean nearest-neighbour distance| < 0.5·TH4`` (after the move),
    ``std(distance to centre) < TH3`` and ``|mean distance to centre − C_C| < TH3``.
    """
    n = new_positions.shape[0]
    sep = robot_separation(params, n)
    th = params.threshold_fraction * sep
    diff = new_positions[:, None, :] - new_positions[None, :, :]
    pair = np.hypot(diff[..., 0], diff[..., 1])
    np.fill_diagonal(pair, 1000.0)  # Distance_M_TestR(i,i) = 1000
    avr_seb = float(np.mean(pair.min(axis=0)))
    avr_c = float(np.mean(step.centre_distance))
    sd_c = float(np.std(step.centre_distance))
    return bool(
        step.sd < th
        and abs(sep - avr_seb) < 0.5 * th
        and sd_c < th
        and abs(avr_c - params.radius) < th
    )
