"""Paper mode against an independent, plain-loop transcription of the appendix MATLAB."""

from __future__ import annotations

import math

import numpy as np

from companion.law.paper import paper_converged, paper_step, robot_separation
from companion.law.params import PaperParams


def matlab_iteration(
    loc: list[list[float]], path_point: list[float]
) -> tuple[list[list[float]], bool]:
    """One pass of the MATLAB ``while`` body, written loop for loop as printed."""
    Rc = 300.0
    Rd = 0.5 * Rc
    M = 10.0
    N = len(loc)
    C_C = Rd
    Sep = 2 * math.pi * C_C / (N - 1)
    TH11 = TH22 = TH33 = TH44 = TH55 = 0.15 * Sep
    Vmax = 5.0
    Distance_M_CE = [0.0] * N
    Force_G = [[0.0, 0.0] for _ in range(N)]
    for i in range(N):
        Distance_M_CE[i] = math.sqrt(
            (path_point[0] - loc[i][0]) ** 2 + (path_point[1] - loc[i][1]) ** 2
        )
        for c in range(2):
            Force_G[i][c] = (path_point[c] - loc[i][c]) * (Distance_M_CE[i] - C_C)
    Distance_M = [0.0] * N
    F_attr = [[0.0, 0.0] for _ in range(N)]
    F_repu = [[0.0, 0.0] for _ in range(N)]
    for i in range(N):
        j = (i + 1) % N  # i with i+1, and N with 1
        Distance_M[i] = math.sqrt((loc[i][0] - loc[j][0]) ** 2 + (loc[i][1] - loc[j][1]) ** 2)
        if Distance_M[i] > Sep:
            F_attr[i] = [loc[i][0] - loc[j][0], loc[i][1] - loc[j][1]]
            F_repu[i] = [0.0, 0.0]
        elif Distance_M[i] == Sep:
            F_attr[i] = [0.0, 0.0]
            F_repu[i] = [0.0, 0.0]
        else:
            F_attr[i] = [0.0, 0.0]
            k = -(M / Distance_M[i] ** 2 - M / Sep**2) / Distance_M[i]
            F_repu[i] = [k * (loc[i][0] - loc[j][0]), k * (loc[i][1] - loc[j][1])]
    Avr = sum(Distance_M) / N
    SD = math.sqrt(sum((d - Avr) ** 2 for d in Distance_M) / N)
    Force_T = [[0.0, 0.0] for _ in range(N)]
    for i in range(N):
        if Avr - Sep > TH11:
            Alpha_A, Alpha_R = 0.9, 0.1
        elif Sep - Avr > TH22:
            Alpha_A, Alpha_R = 0.1, 0.9
        else:
            Alpha_A, Alpha_R = 0.5, 0.5
        Force_T[i] = [Alpha_A * F_attr[i][c] + Alpha_R * F_repu[i][c] for c in range(2)]
    Result_Force = [[0.0, 0.0] for _ in range(N)]
    for i in range(N):
        if SD < TH33 and Sep - Avr > TH44:
            Beta_G, Beta_T = 0.9, 0.1
        elif SD > TH55:
            Beta_G, Beta_T = 0.1, 0.9
        else:
            Beta_G, Beta_T = 0.5, 0.5
        Result_Force[i] = [Beta_G * Force_G[i][c] + Beta_T * Force_T[i][c] for c in range(2)]
    new = [row[:] for row in loc]
    for i in range(N):
        TTT = math.sqrt(Result_Force[i][0] ** 2 + Result_Force[i][1] ** 2)
        V_i = math.atan(TTT) * 2 / math.pi * Vmax
        for c in range(2):
            new[i][c] = loc[i][c] + Result_Force[i][c] / TTT * V_i
    Avr_C = sum(Distance_M_CE) / N
    SD_C = math.sqrt(sum((d - Avr_C) ** 2 for d in Distance_M_CE) / N)
    mins = []
    for j in range(N):
        col = []
        for i in range(N):
            if i != j:
                col.append(math.sqrt((new[i][0] - new[j][0]) ** 2 + (new[i][1] - new[j][1]) ** 2))
            else:
                col.append(1000.0)
        mins.append(min(col))
    Avr_SEB = sum(mins) / N
    check = (
        SD < TH33 and abs(Sep - Avr_SEB) < 0.5 * TH44 and SD_C < TH33 and abs(Avr_C - C_C) < TH33
    )
    return new, check


def test_paper_mode_matches_plain_transcription_over_many_iterations() -> None:
    rng = np.random.default_rng(7)
    start = np.round(rng.random((6, 2)) * 100)  # the appendix's round(rand(N,2)*100)
    start[1] += 0.5  # keep the small case free of exact coincidences
    params = PaperParams()
    ours = start.copy()
    ref = start.tolist()
    centre = np.array([0.0, 0.0])
    for _ in range(60):
        step = paper_step(ours, centre, params)
        moved = ours + step.velocity
        ref, ref_check = matlab_iteration(ref, centre.tolist())
        assert paper_converged(step, moved, params) == ref_check
        ours = moved
        np.testing.assert_allclose(ours, np.array(ref), rtol=1e-9, atol=1e-9)


def test_separation_is_printed_formula() -> None:
    assert robot_separation(PaperParams(), 25) == 2 * math.pi * 150 / 24


def test_printed_attraction_pushes_away_from_successor() -> None:
    """The printed code's 'attraction' points from i+1 to i (the text says the opposite)."""
    params = PaperParams()
    # 25 robots on the circle, index neighbours 7 slots (about 100°) apart: every ring
    # distance exceeds the separation, and on the circle the guidance force is zero.
    bearings = np.radians((np.arange(25) * 7 % 25) * 360 / 25)
    pos = 150.0 * np.stack([np.cos(bearings), np.sin(bearings)], axis=1)
    step = paper_step(pos, np.zeros(2), params)
    assert step.alpha == "attract"
    assert np.dot(step.velocity[0], pos[1] - pos[0]) < 0
