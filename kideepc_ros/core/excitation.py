"""Multi-sine excitation for the offline data collection (Algorithm 1, offline step).

Each input channel is a sum of harmonics of ``1 / (T Ts)`` with random phases; the channels
share the band below Nyquist by interleaving (u_v gets harmonics 1, 3, 5, ..., u_omega
2, 4, 6, ...) so that their Hankel rows are independent. A channel with s harmonics has Hankel
rank up to 2 s, so s >= K / 2 makes it persistently exciting of order K = L + n in exact
arithmetic; harmonics bunched at low frequencies make that Hankel numerically rank deficient
(a Vandermonde matrix of clustered nodes), which is why the whole band is used.
"""

from __future__ import annotations

import math

import numpy as np

from .data import pe_rank


def multisine(samples: int, offset: np.ndarray, amplitude: np.ndarray, order: int,
              seed: int = 0) -> np.ndarray:
    """Multi-sine input sequence for the collection phase.

    Args:
        samples: number of steps T.
        offset: mean of each channel, shape (m,).
        amplitude: peak deviation of each channel from its offset, shape (m,); the signal
            stays within ``offset +- amplitude``.
        order: persistency-of-excitation order K it is designed for (L + n).
        seed: seed of the random phases.

    Returns:
        Inputs, shape (samples, m).
    """
    offset = np.asarray(offset, dtype=float)
    amplitude = np.asarray(amplitude, dtype=float)
    channels = offset.size
    highest = (samples - 1) // 2
    if highest // channels < math.ceil(order / 2):
        raise ValueError(f"{samples} samples cannot hold {channels} x {math.ceil(order / 2)} "
                         f"harmonics below Nyquist (PE order {order})")
    rng = np.random.default_rng(seed)
    k = np.arange(samples)
    signal = np.empty((samples, channels))
    for c in range(channels):
        harmonics = np.arange(c + 1, highest + 1, channels)
        phases = rng.uniform(0.0, 2.0 * np.pi, harmonics.size)
        wave = np.sin(2.0 * np.pi * np.outer(k, harmonics) / samples + phases).sum(axis=1)
        signal[:, c] = offset[c] + amplitude[c] * wave / np.max(np.abs(wave))
    return signal


def centre_range(amplitude: float, u_min: float, u_max: float) -> tuple[float, float]:
    """Where u_v's centre may lie (low, high) so that ``centre +- amplitude`` is >= 0 and
    within ``[u_min, u_max]``; empty (low > high) when the amplitude does not fit."""
    return max(float(u_min), 0.0) + float(amplitude), float(u_max) - float(amplitude)


def centred_offset(offset: np.ndarray, amplitude: np.ndarray, u_min: np.ndarray,
                   u_max: np.ndarray, speed: float) -> np.ndarray:
    """The collection's mean input (m,) with u_v at ``speed`` (m/s), the reference's mean.

    A linear data model fitted around one speed is a local model there: a drive whose gain
    changes with speed (slip, drag) is best learnt at the speed it will be driven at. u_v is
    kept within ``[max(u_min, 0) + amplitude, u_max - amplitude]`` so that the multi-sine
    never reverses and stays within the bounds; the other channels keep ``offset``. u_v is
    a command: this assumes the drive's gain near 1, the data model learns the true one.
    """
    centred = np.array(offset, dtype=float)
    low, high = centre_range(amplitude[0], u_min[0], u_max[0])
    centred[0] = min(max(float(speed), low), high)
    return centred


def excitation_report(inputs: np.ndarray, order: int) -> dict[str, int | bool]:
    """PE check of ``inputs`` (T, m) for order K: rank of H_K(u) against m K."""
    rank = pe_rank(inputs, order)
    required = order * inputs.shape[1]
    return {"order": order, "rank": rank, "required": required,
            "persistently_exciting": rank >= required}
