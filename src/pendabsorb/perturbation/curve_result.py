"""The result of a resonance curve: its branches, their stability, folds and branch points."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model.parameters import Parameters


@dataclass(frozen=True)
class ResonanceBranch:
    """One continued branch: arrays along it (``values`` = the varied parameter).

    Attributes
    ----------
    values, phi_amp, u_amp, a1, a2 : ndarray
        Varied parameter; half peak-to-peak of phi (rad) and u - u_s (m) over the common period;
        scaled amplitudes.
    stable, stable_rh : ndarray of bool
        Eigenvalue and Routh-Hurwitz verdicts (both False at a located branch point, where an
        eigenvalue is zero).
    labels : list of str
        Per point: ``""``, ``"fold"`` or ``"BP"`` (simple branch point, located).
    kind : list of str
        ``trivial``, ``semi-trivial`` or ``coupled`` per point.
    status, message : str
        How the continuation ended (``done`` when it reached the ends of the range, or a branch
        point for a switched branch).
    index : int
        The branch's number (the ``branch`` column).
    parent : int
        Number of the branch it bifurcates from (-1: seeded from a fixed point).
    origin : str
        ``seed`` (fixed points at the ends and a few interior values), ``switch`` (started at a
        branch point) or ``search`` (found by the global search at sampled values: not connected
        to the seeds, e.g. an isola).
    depth : int
        Switching level (0 for seeded branches).
    valid : ndarray of bool
        Per point: the scaled amplitudes are inside the expansion's range (:data:`AMPLITUDE_RANGE`).
    notes : list of dict
        Each stretch outside the range: ``from``, ``to`` (point indices, inclusive) and
        ``reason`` in words, e.g. "a1 = 4.4: amplitude beyond the expansion's range (a1 ≲ 2)".
    x : ndarray (n, 4)
        The fixed points ``(Re B1, Im B1, Re B2, Im B2)``.
    """

    values: np.ndarray
    phi_amp: np.ndarray
    u_amp: np.ndarray
    a1: np.ndarray
    a2: np.ndarray
    stable: np.ndarray
    stable_rh: np.ndarray
    labels: list  # one string per point: "", "fold" or "BP"
    kind: list
    status: str
    message: str
    index: int = 0
    parent: int = -1
    origin: str = "seed"
    depth: int = 0
    valid: np.ndarray | None = None
    notes: list | None = None
    x: np.ndarray | None = None


@dataclass(frozen=True)
class ResonanceCurve:
    """Every traced branch of the steady states along ``vary``.

    Attributes
    ----------
    branches : list of ResonanceBranch
        Numbered by ``ResonanceBranch.index`` (its position in the list).
    branch_points : list of dict
        One per located simple branch point: ``value`` (of ``vary``), ``x`` (Re B1, Im B1, Re B2,
        Im B2), ``a1``, ``a2``, ``phi_amp``, ``u_amp``, ``branch`` (where it was found), ``index``
        (its point on that branch), ``on`` (every (branch, index) that passes through it) and
        ``children`` (branches switched onto there).
    validity : list of str
        Plain-words warnings for the whole curve (parameters, and amplitude beyond the range):
        the ``words`` of ``findings``.
    findings : tuple of validity.Finding
        The same, structured (docs/physics.md §6).
    counts : dict
        ``branches``, ``points``, ``steps``, ``branch_points``.
    """

    vary: str
    start: float
    stop: float
    branches: list
    status: str
    message: str
    params: Parameters
    model: str
    resonance: str
    validity: list = field(default_factory=list)
    counts: dict = field(default_factory=dict)
    branch_points: list = field(default_factory=list)
    depth: int = 0
    findings: tuple = ()

    def rows(self) -> list:
        out = []
        for bi, br in enumerate(self.branches):
            valid = br.valid if br.valid is not None else np.ones(len(br.values), bool)
            for i in range(len(br.values)):
                out.append({self.vary: float(br.values[i]), "branch": bi, "phi_amp": float(br.phi_amp[i]),
                            "u_amp": float(br.u_amp[i]), "a1": float(br.a1[i]), "a2": float(br.a2[i]),
                            "stable": bool(br.stable[i]), "label": br.labels[i], "valid": bool(valid[i])})
        return out

    def summary(self) -> dict:
        return {"vary": self.vary, "start": self.start, "stop": self.stop, "model": self.model,
                "resonance": self.resonance, "status": self.status, "message": self.message,
                "branches": len(self.branches), "validity": list(self.validity), "counts": dict(self.counts),
                "depth": self.depth,
                "branch_info": [{"branch": b.index, "parent": b.parent, "origin": b.origin, "depth": b.depth,
                                 "status": b.status, "message": b.message} for b in self.branches],
                "branch_points": [{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in bp.items()}
                                  for bp in self.branch_points]}
