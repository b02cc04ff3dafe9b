"""The optimal policy as a time-aware vectorised policy, saved as npz + JSON (no pickles).

A saved policy is a folder with ``optimal.npz`` (the grids, the post-decision values of every
step as float32, ``V_0``), ``optimal.json`` (model, grid sizes, nodes, run time, the check
by simulation, the command, and the SHA-256 of the npz so that a mismatched pair is
refused) and ``manifest.json``, written all or nothing by
:func:`pdgc_core.core.artifacts.write_folder`.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from pdgc_core.core.artifacts import (
    jsonable,
    read_json,
    read_manifest,
    require,
    spec_from_metadata,
    write_folder,
)
from pdgc_core.core.models import ModelSpec
from pdgc_core.optimal.kernels import policy_1d, policy_3d, policy_noisy_3d, post_values_1d, post_values_3d
from pdgc_core.optimal.solve import Solution, gauss_hermite
from pdgc_core.utils.files import sha256_bytes, sha256_file

__all__ = ["ARRAYS", "FORMAT", "META", "OptimalPolicy", "load_optimal"]

FORMAT = "pdgc-optimal-1"
ARRAYS = "optimal.npz"
META = "optimal.json"


class OptimalPolicy:
    """Greedy in the dynamic programme's post-decision values: ``policy(pop, t) -> M``.

    At step ``t`` and populations ``s`` it picks the post-harvest levels ``u <= s`` (grid
    points below ``s``, or ``s`` itself for no harvest) maximising ``sum(s - u) + W_t(u)``,
    and returns ``M = 1 - u / s``. ``time_aware = True`` tells the simulator to pass ``t``.
    """

    label = "Optimal (DP)"
    time_aware = True

    def __init__(self, solution: Solution, metadata: dict[str, Any] | None = None) -> None:
        self.solution = solution
        self.spec = solution.spec
        self.metadata = dict(metadata or {})
        self._grids = [np.ascontiguousarray(g, dtype=float) for g in solution.grids]
        self._w = np.ascontiguousarray(solution.w, dtype=np.float32)

    def __call__(self, pop: np.ndarray, t: np.ndarray | int | None = None) -> np.ndarray:
        if t is None:
            raise ValueError("the optimal policy depends on time: call it as policy(pop, t)")
        pop = np.asarray(pop, dtype=float)
        n, k = self.spec.n_species, self.spec.n_harvested
        if pop.shape[-1:] != (n,):
            raise ValueError(f"populations have shape {pop.shape}; last axis must be {n}")
        flat = np.ascontiguousarray(pop.reshape(-1, n))
        tt = np.asarray(t, dtype=np.int64)
        if tt.ndim == 0 or tt.size == 1:
            steps = np.full(flat.shape[0], int(tt.reshape(-1)[0]), dtype=np.int64)
        else:  # one step per episode (the last axis before species), shared by leading copies
            steps = np.ascontiguousarray(np.broadcast_to(tt, pop.shape[:-1]).reshape(-1))
        if np.any(steps < 0):
            raise ValueError("time steps must be non-negative")
        s_i, n_impl = float(self.spec.impl_noise), self.solution.impl_nodes
        noisy = (s_i, *gauss_hermite(n_impl)) if s_i > 0.0 and n_impl > 0 else ()
        if n == 1:
            out = np.empty(flat.shape[0])
            policy_1d(
                self._grids[0], self._w, steps, flat[:, 0].copy(), *(noisy or (0.0, *gauss_hermite(1))), out
            )
            out = out[:, None]
        else:
            out = np.zeros((flat.shape[0], k))
            gx, gy, gz = self._grids
            if noisy:
                policy_noisy_3d(gx, gy, gz, self._w, steps, flat, k == 2, *noisy, out)
            else:
                policy_3d(gx, gy, gz, self._w, steps, flat, k == 2, out)
        return out.reshape(pop.shape[:-1] + (k,))

    def value_to_go(self, pop: np.ndarray, t: np.ndarray) -> np.ndarray:
        """``V_t(s)`` of the programme at rows ``pop`` ``(n, n_species)`` and steps ``t``
        ``(n,)``: the catch of this policy's decision plus ``W_t`` of the level it leaves,
        the quantity the decision maximises (without implementation error only: with it the
        value is an expectation over the realised level)."""
        if self.spec.impl_noise > 0:
            raise ValueError("value_to_go is the value without implementation error")
        pop = np.ascontiguousarray(pop, dtype=float).reshape(-1, self.spec.n_species)
        steps = np.ascontiguousarray(np.broadcast_to(np.asarray(t, dtype=np.int64), pop.shape[:1]))
        m = self(pop, steps)
        post = pop.copy()
        post[:, list(self.spec.harvested)] *= 1.0 - m
        out = np.empty(pop.shape[0])
        if len(self._grids) == 1:
            post_values_1d(self._grids[0], self._w, steps, np.ascontiguousarray(post[:, 0]), out)
        else:
            post_values_3d(*self._grids, self._w, steps, post, out)
        return (pop - post).sum(axis=1) + out

    # -- files -------------------------------------------------------------------------------
    def save(self, folder: str | Path, **metadata: Any) -> Path:
        """Write the folder all or nothing, with a manifest
        (:func:`pdgc_core.core.artifacts.write_folder`)."""
        sol = self.solution
        buf = io.BytesIO()
        arrays = {f"grid_{i}": g for i, g in enumerate(sol.grids)}
        np.savez_compressed(buf, w=self._w, v0=sol.v0, **arrays)
        data = buf.getvalue()
        meta = {
            "format": FORMAT,
            "label": self.label,
            "model": self.spec.key,
            "model_spec": self.spec.to_dict(),
            "grid": list(sol.grid_shape),
            "nodes": sol.nodes,
            **({"impl_nodes": sol.impl_nodes} if sol.impl_nodes else {}),
            "steps": int(self._w.shape[0]),
            "solve_seconds": round(sol.seconds, 3),
            "memory_mb": round(sol.nbytes / 1e6, 2),
            **{**self.metadata, **metadata},
            "arrays_sha256": sha256_bytes(data),
        }
        write_folder(folder, {ARRAYS: data, META: json.dumps(meta, indent=2, default=jsonable)})
        self.metadata = meta
        return Path(folder)

    @classmethod
    def load(cls, folder: str | Path, spec: ModelSpec | None = None) -> OptimalPolicy:
        """Load a folder written by :meth:`save` (``pdgc optimal``); checks format and checksums.
        ``spec``, the model the caller holds, must be the recorded one (default: from the file)."""
        folder = Path(folder)
        if not folder.is_dir():
            raise FileNotFoundError(f"no optimal policy in {folder}: the folder is missing")
        paths = read_manifest(folder, [META, ARRAYS])
        for name in (META, ARRAYS):
            if name not in paths:
                raise FileNotFoundError(f"no optimal policy in {folder}: {name} is missing")
        meta = read_json(paths[META])
        if meta.get("format") != FORMAT:
            raise ValueError(f"{folder / META} is not a {FORMAT} policy file")
        require(meta, {"model_spec": dict, "grid": list, "arrays_sha256": str}, folder / META)
        if sha256_file(paths[ARRAYS]) != meta["arrays_sha256"]:
            raise ValueError(f"{folder / ARRAYS} does not match {folder / META} (checksum differs)")
        spec = spec_from_metadata(meta, folder / META, spec)
        try:
            with np.load(paths[ARRAYS], allow_pickle=False) as data:
                grids = [data[f"grid_{i}"] for i in range(spec.n_species)]
                w, v0 = data["w"], data["v0"]
        except (OSError, KeyError, ValueError) as err:
            raise ValueError(f"cannot read {folder / ARRAYS}: {err}") from None
        if w.shape != (spec.max_steps, *(g.size for g in grids)) or v0.shape != w.shape[1:]:
            raise ValueError(f"{folder / ARRAYS}: values of shape {w.shape} do not fit the grids")
        sol = Solution(
            spec,
            grids,
            w,
            v0,
            int(meta.get("nodes", 0)),
            float(meta.get("solve_seconds", 0.0)),
            int(meta.get("impl_nodes", 0)),
        )
        return cls(sol, meta)


def load_optimal(args: str, spec: ModelSpec) -> OptimalPolicy:
    """Builder for ``optimal:DIR`` and ``optimal:pretrained`` specs."""
    if not args:
        raise ValueError("policy 'optimal:' needs a folder or 'pretrained' (e.g. optimal:pretrained)")
    if args == "pretrained":
        if spec.variant is not None or spec.overrides:
            raise ValueError(f"a shipped optimal policy exists for the base models only, not {spec.name}")
        folder = Path(__file__).resolve().parent.parent / "pretrained" / spec.key / "optimal"
        if not folder.is_dir():
            raise FileNotFoundError(
                f"no shipped optimal policy for {spec.name}; "
                f"compute one with 'pdgc optimal {spec.key} --out DIR'"
            )
    else:
        folder = Path(args)
    policy = OptimalPolicy.load(folder)
    if (policy.spec.key, policy.spec.variant) != (spec.key, spec.variant):
        raise ValueError(f"optimal policy in {args} was computed for {policy.spec.name}, not {spec.name}")
    return policy
