"""What the two compiled rigid backends share on the host: the layouts of kernels/rigid.cu (parameter vectors,
record rows), the cell geometry, the record rows -> SeriesRecords conversion and the blow-up diagnosis.

Used by backends/cupy_backend.py (the GPU) and backends/cpu_backend.py (the same per-fiber bodies compiled for
the host, kernels/host_engine.cpp). Imports neither cupy nor a compiler.
"""
from __future__ import annotations

import math

from dataclasses import dataclass

import numpy as np

from . import numpy_backend as _reference
from ..engine.errors import BlowUp, check_replica
from ..engine.integrator import INTEGRATOR_CODES, NOISE_SCHEME_CODES
from ..engine.neighbours import VerletList
from ..engine.series import SeriesRecord
from ..physics import stress as stress_mod
from ..physics.order import order_parameter

# ---- layouts (keep in sync with kernels/rigid.cu) ----------------------------------------------------------------
P_NAMES = ("dt", "l", "contact_gap", "list_gap", "cutoff", "f_rep", "a_rep", "f_att", "a_att", "torque_factor", "shape",
           "tm_perp", "tm_diff", "rm_perp", "rm_diff", "tn_perp", "tn_diff", "rn_perp", "rn_diff", "skin", "max_overlap",
           "list_cutoff", "stress_form", "XM", "YM", "ZM", "YH", "noise_scheme",
           "integrator")
RP_SHEAR, RP_FNOISE, RP_TNOISE, RP_LX, RP_LY, RP_LZ, RP_WX, RP_WY, RP_WZ, RP_MAX_TURN_COS, RP_FORCE_UNIT = range(11)
RP_STRIDE = 11
RI_NX, RI_NY, RI_NZ, RI_BASE, RI_BRUTE, RI_SEED, RI_STREAM = range(7)  # RI_SEED/STREAM: Scene.noise_key, uint32 bits
RI_STRIDE = 8
R_VIRIAL, R_MINGAP, R_CONTACTS, R_STEP_F, R_STRESSLET, R_PP, R_STEP_I, R_STRIDE = 0, 9, 10, 11, 12, 18, 24, 32
# the inertial model's coefficient row of a replica (kernels/inertial.cuh Inr): translation at 0, rotation at IN_ROT
IN_C, IN_DRIFT, IN_SIGMA_V, IN_A, IN_B, IN_ROT, IN_GYRO, IN_STRIDE = 0, 3, 6, 9, 12, 15, 30, 32
OU_BLOCKS = (IN_C, IN_DRIFT, IN_SIGMA_V, IN_A, IN_B)
"""Offsets of the five per-axis blocks, in the order of physics.langevin.ou_coefficients' results."""


@dataclass
class KernelConstants:
    """The parameter vectors of rigid.cu for one scene and its replicas' boxes, with the cell geometry:
    ``cell_geometry[r]`` = ((nx, ny, nz), brute) where brute means all pairs (fewer than 3 cells a side or
    N < 64, as neighbours.candidate_pairs); the cells of the replicas that use them are numbered consecutively."""

    prm: np.ndarray  # (len(P_NAMES),) float64
    rprm: np.ndarray  # (R, RP_STRIDE) float64
    rint: np.ndarray  # (R, RI_STRIDE) int32
    box: np.ndarray  # (R, 3)
    cell_geometry: list
    total_cells: int
    occupancy: float  # the largest mean number of fibers a cell


def kernel_constants(scene, model, box, n_fibers: int) -> KernelConstants:
    it = scene.interaction
    force_units = scene.force_unit_factors()
    list_gap = scene.contact_gap + scene.skin
    prm = {
        "dt": scene.dt, "l": scene.half_length, "contact_gap": scene.contact_gap, "list_gap": list_gap, "cutoff": it.cutoff,
        "f_rep": it.f_rep, "a_rep": it.a_rep, "f_att": it.f_att, "a_att": it.a_att,
        "torque_factor": model.torque_factor, "shape": model.shape_factor,
        "tm_perp": model.trans_mobility[0], "tm_diff": model.trans_mobility[1] - model.trans_mobility[0],
        "rm_perp": model.rot_mobility[0], "rm_diff": model.rot_mobility[1] - model.rot_mobility[0],
        "tn_perp": model.trans_noise_op[0], "tn_diff": model.trans_noise_op[1] - model.trans_noise_op[0],
        "rn_perp": model.rot_noise_op[0], "rn_diff": model.rot_noise_op[1] - model.rot_noise_op[0],
        "skin": scene.skin, "max_overlap": scene.max_overlap, "list_cutoff": 2.0 * scene.half_length + list_gap,
        "stress_form": float(stress_mod.STRESS_FORMS.index(model.stress_form)),
        "XM": scene.resistance.X_M, "YM": scene.resistance.Y_M, "ZM": scene.resistance.Z_M, "YH": scene.resistance.Y_H,
        "noise_scheme": float(NOISE_SCHEME_CODES[model.integrator.noise]),
        "integrator": float(INTEGRATOR_CODES[model.integrator.scheme]),
    }
    box = np.asarray(box, dtype=np.float64).reshape(-1, 3)
    R = box.shape[0]
    rprm = np.zeros((R, RP_STRIDE))
    rint = np.zeros((R, RI_STRIDE), dtype=np.int32)
    base = 0
    geometry = []
    lc = prm["list_cutoff"]
    for r in range(R):
        n_cells = np.floor(box[r] / lc).astype(int)
        brute = bool(np.any(n_cells < 3) or n_fibers < 64)
        if brute:
            n_cells = np.ones(3, dtype=int)
        rprm[r, RP_SHEAR] = model.shear_rates[r]
        rprm[r, RP_FNOISE] = model.force_noise[r]
        rprm[r, RP_TNOISE] = model.torque_noise[r]
        rprm[r, RP_LX:RP_LZ + 1] = box[r]
        rprm[r, RP_WX:RP_WZ + 1] = box[r] / n_cells
        rprm[r, RP_MAX_TURN_COS] = model.max_turn_cos[r]  # 0.5 rad + the replica's Brownian tail
        rprm[r, RP_FORCE_UNIT] = force_units[r]  # F_s per unit of prm f_rep, f_att (interaction.units)
        rint[r, RI_NX:RI_NZ + 1] = n_cells
        rint[r, RI_BASE] = base
        rint[r, RI_BRUTE] = int(brute)
        rint[r, RI_SEED:RI_STREAM + 1] = np.array(scene.noise_key(r), dtype=np.uint32).view(np.int32)
        geometry.append((tuple(int(v) for v in n_cells), brute))
        if not brute:
            base += int(np.prod(n_cells))
    occupancy = max((n_fibers / np.prod(nc) for nc, brute in geometry if not brute), default=1.0)
    return KernelConstants(np.array([prm[k] for k in P_NAMES], dtype=np.float64), rprm, rint, box, geometry, max(1, base),
                           float(occupancy))


def inertial_rows(scene, model) -> np.ndarray:
    """(R, IN_STRIDE) float64: per replica the OU coefficients of engine.inertial.InertialUpdate (the NumPy backend's
    own numbers, physics.langevin.ou_coefficients) per body axis, translation then rotation, and 1 - I_par/I_perp of
    the gyroscopic turn; zeros without inertia (scene.mass == 0)."""
    from ..engine.inertial import InertialUpdate

    rows = np.zeros((scene.replicas, IN_STRIDE))
    if scene.mass <= 0.0:
        return rows
    update = InertialUpdate(scene, model)
    i_perp, _, i_par = update.inertia
    for r in range(scene.replicas):
        for block, trans in zip(OU_BLOCKS, update.trans[r]):
            rows[r, block:block + 3] = trans
        for k, axis in enumerate(update.rot[r]):
            for block, value in zip(OU_BLOCKS, axis):
                rows[r, IN_ROT + block + k] = value
        rows[r, IN_GYRO] = 1.0 - i_par / i_perp
    return rows


_SYM6 = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def records_from_rows(scene, model, box, n_fibers: int, replicas, steps, rows: np.ndarray) -> list[SeriesRecord]:
    """The SeriesRecords of record rows of rigid.cu (raw sums: virial, stresslet bracket, pp; row k: replica
    replicas[k] at step steps[k]), in one NumPy pass for all of them (a batch's host work per chunk has no Python
    loop per replica but the records' construction); each record equals the one of its row alone, bit for bit."""
    replicas = np.asarray(replicas, dtype=np.int64)
    if len(replicas) == 0:
        return []
    rows = np.asarray(rows, dtype=np.float64).reshape(len(replicas), -1)
    rp = scene.aspect_ratio
    volume = np.prod(np.asarray(box, dtype=np.float64)[replicas], axis=-1)
    per = lambda x: np.asarray(x, dtype=np.float64)[:, None, None]  # noqa: E731  (one value a record)
    virial = rows[:, R_VIRIAL:R_VIRIAL + 9].reshape(-1, 3, 3)
    v = stress_mod.to_components(per(stress_mod.virial_prefactor(rp, volume)) * virial)
    bracket = np.empty((len(replicas), 3, 3))
    pp = np.empty((len(replicas), 3, 3))
    for k, (a, b) in enumerate(_SYM6):
        bracket[:, a, b] = bracket[:, b, a] = rows[:, R_STRESSLET + k]
        pp[:, a, b] = pp[:, b, a] = rows[:, R_PP + k]
    sl = stress_mod.to_components(per(stress_mod.stresslet_prefactor(model.stress_form, rp, volume)) * bracket)
    d_r = np.asarray(model.rotational_diffusivities, dtype=np.float64)[replicas]
    br = stress_mod.to_components(stress_mod.brownian_stress_from_sum(pp, n_fibers, rp, model.brownian_coefficient, d_r, volume))
    order = pp / n_fibers - np.eye(3) / 3.0  # Q from the summed pp (physics.order.q_tensor)
    s_order = order_parameter(np.linalg.eigvalsh(order)[:, -1])
    total = v + sl + br
    out = []
    for k, (r, step) in enumerate(zip(replicas.tolist(), steps)):
        min_gap = float(rows[k, R_MINGAP])
        out.append(SeriesRecord(
            replica=r, step=int(step), time=int(step) * scene.dt, stress=total[k], stress_virial=v[k], stress_stresslet=sl[k],
            stress_brownian=br[k], order_S=float(s_order[k]), max_overlap=max(0.0, -min_gap) if np.isfinite(min_gap) else 0.0,
            contacts=int(round(rows[k, R_CONTACTS]))))
    return out


def raise_blowup(scene, model, state, last_good, *, initial: bool = False, unexplained: str = "") -> None:
    """Raise the BlowUp NumpyBackend._check / _check_rotation would raise for ``state`` (same order, same text);
    ``unexplained`` is the message when the host check finds nothing (a flag raised by rounding near a threshold)."""
    p = state.orientation
    for r in range(state.n_replicas):
        check_replica(scene, state, r, math.inf, (), last_good, initial=initial)  # non-finite rows, before a pair search
        vl = VerletList(scene.half_length, scene.contact_gap, scene.skin)
        vl.build(state.position[r], p[r], state.box[r], state.le_offset[r])
        it = model.interactions(state.position[r], p[r], state.box[r], state.le_offset[r], vl.i, vl.j, r)
        check_replica(scene, state, r, it.min_gap, it.worst_pair, last_good, initial=initial)
    if last_good is not None:
        _reference.check_orientation_jump(model, scene.dt, np.sum(last_good.orientation * p, axis=-1), state.step, last_good)
    raise BlowUp(unexplained or f"a blow-up was flagged at step {state.step} that the host check does not reproduce",
                  step=state.step, replica=0, fibers=(), last_good=last_good, reason="unspecified")
