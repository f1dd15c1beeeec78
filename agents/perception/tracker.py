"""Multi-object tracker: constant-velocity Kalman filters, optimal assignment.

Each track filters its world position with a constant-velocity model (the
three axes independent, white-noise acceleration), so velocities are in the
world frame, m/s, from the frames' stamps (never the wall clock). Detections
are assigned to predicted tracks by `scipy.optimize.linear_sum_assignment`
on the distance, gated by the track's uncertainty. A track is tentative until
it has been seen `confirm_hits` times, confirmed after, coasting while it is
missed (it keeps its id and predicted motion through a short occlusion), and
deleted after `max_coast_s` unseen. Ids are never reused.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from scipy.optimize import linear_sum_assignment

from agents.perception.geometry import FloatArray


class TrackState(StrEnum):
    TENTATIVE = "tentative"
    CONFIRMED = "confirmed"
    COASTING = "coasting"


@dataclass(frozen=True, slots=True)
class TrackerParams:
    gate_m: float = 0.25  # m: base gate between a prediction and a detection
    max_gate_m: float = 0.6  # m: a coasting track's gate never grows past this
    gate_sigmas: float = 3.0  # the gate widens by this many predicted position std
    confirm_hits: int = 3  # detections before a track is reported
    tentative_max_misses: int = 1  # a tentative track missed more often is noise
    max_coast_s: float = 1.5  # s unseen before a confirmed track is dropped
    accel_std: float = 0.5  # m/s^2: how hard objects change speed; more is noisier velocity
    meas_std: float = 0.015  # m: position noise of one detection
    init_vel_std: float = 0.5  # m/s: prior on a new track's speed
    # s: a frame this much older than the last means the camera's clock started again (a
    # new simulator episode, a restarted driver); less is a late frame, ignored for prediction
    clock_jump_s: float = 1.0


@dataclass(slots=True)
class ConstantVelocityFilter:
    """x = [p, v] per axis; the 2x2 covariance is shared by the three axes (same model)."""

    position: FloatArray
    velocity: FloatArray
    cov: FloatArray  # 2x2: var p, cov pv, var v
    stamp: float

    @staticmethod
    def start(position: FloatArray, stamp: float, p: TrackerParams) -> ConstantVelocityFilter:
        cov = np.diag([p.meas_std**2, p.init_vel_std**2])
        return ConstantVelocityFilter(
            np.asarray(position, dtype=np.float64).copy(), np.zeros(3), cov, stamp
        )

    def predicted(self, stamp: float, p: TrackerParams) -> tuple[FloatArray, FloatArray]:
        dt = max(0.0, stamp - self.stamp)
        F = np.array([[1.0, dt], [0.0, 1.0]])
        q = p.accel_std**2
        Q = q * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
        return self.position + dt * self.velocity, F @ self.cov @ F.T + Q

    def predict(self, stamp: float, p: TrackerParams) -> None:
        self.position, self.cov = self.predicted(stamp, p)
        self.stamp = max(self.stamp, stamp)

    def correct(self, measured: FloatArray, p: TrackerParams) -> None:
        S = self.cov[0, 0] + p.meas_std**2
        gain = self.cov[:, 0] / S
        innovation = np.asarray(measured, dtype=np.float64) - self.position
        self.position = self.position + gain[0] * innovation
        self.velocity = self.velocity + gain[1] * innovation
        self.cov = self.cov - np.outer(gain, self.cov[0, :])


@dataclass(slots=True)
class Track:
    id: int
    filter: ConstantVelocityFilter
    state: TrackState = TrackState.TENTATIVE
    hits: int = 1
    misses: int = 0
    last_seen: float = 0.0
    age: int = 1

    @property
    def position(self) -> FloatArray:
        return self.filter.position

    @property
    def velocity(self) -> FloatArray:
        return self.filter.velocity


@dataclass(slots=True)
class Tracker:
    params: TrackerParams = field(default_factory=TrackerParams)
    tracks: list[Track] = field(default_factory=list)
    next_id: int = 1
    stamp: float | None = None

    def update(
        self, stamp: float, positions: FloatArray, extra_cost: FloatArray | None = None
    ) -> list[int]:
        """Advance to `stamp` with (N, 3) world positions; the track id of each detection.

        `extra_cost` (tracks x detections, metres-equivalent) adds appearance
        disagreement to the distance; `inf` forbids a pairing. A frame older than
        the last one is ignored for prediction (its detections still get ids).
        """
        p = self.params
        positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        if self.stamp is not None and stamp < self.stamp:
            stamp = self.stamp
        self.stamp = stamp
        for tr in self.tracks:
            tr.filter.predict(stamp, p)
        n_t, n_d = len(self.tracks), len(positions)
        assigned = np.full(n_d, -1, dtype=np.int64)
        if n_t and n_d:
            pred = np.array([tr.position for tr in self.tracks])
            std = np.sqrt(np.array([tr.filter.cov[0, 0] for tr in self.tracks]))
            gate = np.minimum(p.max_gate_m, p.gate_m + p.gate_sigmas * std)
            dist = np.linalg.norm(pred[:, None, :] - positions[None, :, :], axis=-1)
            cost = dist if extra_cost is None else dist + extra_cost
            allowed = (dist <= gate[:, None]) & np.isfinite(cost)
            big = 1e6
            rows, cols = linear_sum_assignment(np.where(allowed, cost, big))
            for r, c in zip(rows, cols, strict=True):
                if allowed[r, c]:
                    assigned[c] = r
        seen = set()
        for d, r in enumerate(assigned):
            if r < 0:
                continue
            tr = self.tracks[int(r)]
            tr.filter.correct(positions[d], p)
            tr.hits += 1
            tr.misses = 0
            tr.last_seen = stamp
            if tr.state is TrackState.COASTING or tr.hits >= p.confirm_hits:
                tr.state = TrackState.CONFIRMED
            seen.add(int(r))
        kept: list[Track] = []
        for i, tr in enumerate(self.tracks):
            tr.age += 1
            if i not in seen:
                tr.misses += 1
                if tr.state is TrackState.TENTATIVE:
                    if tr.misses > p.tentative_max_misses:
                        continue
                elif stamp - tr.last_seen > p.max_coast_s:
                    continue
                else:
                    tr.state = TrackState.COASTING
            kept.append(tr)
        ids = [self.tracks[int(r)].id if r >= 0 else -1 for r in assigned]
        for d in range(n_d):
            if assigned[d] < 0:
                tr = Track(
                    id=self.next_id,
                    filter=ConstantVelocityFilter.start(positions[d], stamp, p),
                    last_seen=stamp,
                )
                if p.confirm_hits <= 1:
                    tr.state = TrackState.CONFIRMED
                self.next_id += 1
                kept.append(tr)
                ids[d] = tr.id
        self.tracks = kept
        return ids

    def clock_went_back(self, stamp: float) -> bool:
        """Whether `stamp` lies more than `clock_jump_s` before the last frame's."""
        return self.stamp is not None and stamp < self.stamp - self.params.clock_jump_s

    def restart(self) -> None:
        """Forget every track and the clock (ids go on counting: never reused)."""
        self.tracks = []
        self.stamp = None

    def get(self, track_id: int) -> Track | None:
        for tr in self.tracks:
            if tr.id == track_id:
                return tr
        return None
