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

from .data import hankel, pe_rank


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


HANDOVER_TOLERANCE = 0.1
"""How far (in amplitudes, per channel) a shift's ending may be from the nearest one and
still be a candidate of :func:`handover_shift`."""


def pe_margin(inputs: np.ndarray, order: int, scale: np.ndarray) -> float:
    """Smallest singular value of ``H_order`` of ``inputs`` (T, m), centred and divided by
    ``scale`` (m,): how well the weakest input direction is excited, which bounds how much
    measurement noise a least-squares fit on these data amplifies."""
    centred = (inputs - inputs.mean(axis=0)) / np.asarray(scale, dtype=float)
    return float(np.linalg.svd(hankel(centred, order), compute_uv=False)[-1])


def handover_shift(signal: np.ndarray, target: np.ndarray, scale: np.ndarray, settle: int,
                   order: int, tolerance: float = HANDOVER_TOLERANCE) -> np.ndarray:
    """The periodic ``signal`` (T, m) shifted circularly to end near ``target`` (m,).

    A multi-sine of harmonics of 1 / T is T-periodic, so a shift keeps its samples, its
    spectrum and its PE rank; it moves where the collection ends and which windows form the
    Hankel columns, and with them the data's :func:`pe_margin`. A shift's distance is the
    largest over the channels of ``|mean of its last settle samples - target|`` in
    amplitudes (``scale``, (m,)). The candidates are the shifts within ``tolerance`` of the
    nearest; of them the one with the largest margin of order ``order`` is returned: the
    nearest alone can be among the worst excited, and a data model fitted to it amplifies
    measurement noise. Ending at the reference's initial input hands the robot over to
    tracking at about the speed the reference starts at.
    """
    signal = np.asarray(signal, dtype=float)
    scale = np.asarray(scale, dtype=float)
    samples = signal.shape[0]
    settle = max(1, min(int(settle), samples))
    wrapped = np.concatenate([signal, signal])
    sums = np.vstack([np.zeros((1, signal.shape[1])), np.cumsum(wrapped, axis=0)])
    target = np.asarray(target, dtype=float)
    ends = np.arange(samples) + samples + 1  # past the ending sample j of each shift
    means = (sums[ends] - sums[ends - settle]) / settle
    distance = np.max(np.abs(means - target) / scale, axis=1)
    candidates = np.flatnonzero(distance <= distance.min() + tolerance)
    shifted = [np.roll(signal, samples - 1 - last, axis=0) for last in candidates]
    margins = [pe_margin(candidate, order, scale) for candidate in shifted]
    return shifted[int(np.argmax(margins))]


def handover_blend(signal: np.ndarray, target: np.ndarray, samples: int,
                   hold: int) -> np.ndarray:
    """``signal`` (T, m) whose last ``samples`` inputs cross-fade to ``target`` (m,).

    u_k = (1 - w_k) s_k + w_k target over the last ``samples`` steps, with w_k rising
    linearly from 1 / (samples - hold) to 1 and staying 1 for the last ``hold``: the robot
    is brought to the reference's initial input and holds it for an initial window, so that
    tracking starts at the reference's speed even where no shift of the multi-sine ends
    there (a reference that starts near the top of the collection's range). The blended
    samples are data like any other; the rest of the window keeps the multi-sine's
    excitation. ``samples`` 0 returns ``signal``.
    """
    signal = np.array(signal, dtype=float)
    samples = min(max(int(samples), 0), signal.shape[0])
    if samples == 0:
        return signal
    ramp = max(1, samples - max(int(hold), 0))
    weight = np.minimum(1.0, np.arange(1, samples + 1) / ramp)[:, None]
    signal[-samples:] = (1.0 - weight) * signal[-samples:] + weight * np.asarray(target, float)
    return signal


def excitation_report(inputs: np.ndarray, order: int) -> dict[str, int | bool]:
    """PE check of ``inputs`` (T, m) for order K: rank of H_K(u) against m K."""
    rank = pe_rank(inputs, order)
    required = order * inputs.shape[1]
    return {"order": order, "rank": rank, "required": required,
            "persistently_exciting": rank >= required}
