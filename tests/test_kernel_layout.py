"""The layouts of kernels/rigid.cu's parameter vectors (and of kernels/inertial.cuh's coefficient rows) equal the
Python tuples that fill them (backends/rigid_layout.py, used by the cupy and the cpu backends): an index that drifted
would feed one parameter into another's slot without any error."""
import re
from pathlib import Path

import fiberpipe
from fiberpipe.backends import rigid_layout as L

KERNELS = Path(fiberpipe.__file__).parent / "kernels"
RIGID_CU = (KERNELS / "rigid.cu").read_text()
INERTIAL_CUH = (KERNELS / "inertial.cuh").read_text()


def enum(name: str, source: str = RIGID_CU) -> dict[str, int]:
    """Entries of ``enum name { A = 0, B, C = 5, ... }`` with their values."""
    body = re.search(r"enum\s+" + name + r"\s*\{(.*?)\};", source, re.S).group(1)
    body = re.sub(r"//[^\n]*", "", body)
    out, value = {}, -1
    for item in (x.strip() for x in body.split(",")):
        if not item:
            continue
        key, _, val = (p.strip() for p in item.partition("="))
        value = int(val) if val else value + 1
        out[key] = value
    return out


def test_parameter_vector_matches_p_names():
    prm = enum("Prm")
    names = [k for k in prm if k != "P_COUNT"]
    assert prm["P_COUNT"] == len(L.P_NAMES)
    assert [k[2:].replace("_", "").lower() for k in names] == [n.replace("_", "").lower() for n in L.P_NAMES]
    assert list(prm.values())[:-1] == list(range(len(L.P_NAMES)))


def test_per_replica_and_record_layouts_match():
    for cname, prefix in (("RPrm", "RP_"), ("RInt", "RI_"), ("Rec", "R_")):
        for key, value in enum(cname).items():
            assert getattr(L, key) == value, (cname, key)
        assert any(k.startswith(prefix) for k in enum(cname))


def test_inertial_row_layout_matches():
    """kernels/inertial.cuh's coefficient row = rigid_layout's IN_* (and its blocks in ou_coefficients' order)."""
    inr = enum("Inr", INERTIAL_CUH)
    assert inr == {k: getattr(L, k) for k in inr}
    assert L.OU_BLOCKS == (L.IN_C, L.IN_DRIFT, L.IN_SIGMA_V, L.IN_A, L.IN_B)
    assert L.IN_ROT == 5 * 3 and L.IN_GYRO == 2 * L.IN_ROT < L.IN_STRIDE


def test_inertial_rows_hold_the_numpy_coefficients():
    """Row r holds InertialUpdate's per-axis OU coefficients of replica r (translation, rotation) and 1 - I_par/I_perp."""
    import numpy as np

    from fiberpipe.engine.inertial import InertialUpdate
    from fiberpipe.engine.rigid import RigidModel
    from fiberpipe.scene import build_scene

    config = dict(n_fibers=10, peclet=[1.0, 2.0], replicas=2, dt=1e-3, t_end=1.0, mass=0.05, allow_small_box=True,
                  box=[100, 100, 100], output=dict(every=0.1))
    scene = build_scene(config)
    model = RigidModel(scene)
    rows, update = L.inertial_rows(scene, model), InertialUpdate(scene, model)
    assert not np.array_equal(rows[0], rows[1])  # D_R* differs between the replicas
    for r in range(2):
        for m, block in enumerate(L.OU_BLOCKS):
            assert np.array_equal(rows[r, block:block + 3], update.trans[r][m])
            assert np.array_equal(rows[r, L.IN_ROT + block:L.IN_ROT + block + 3], [update.rot[r][k][m] for k in range(3)])
        assert rows[r, L.IN_GYRO] == 1.0 - update.inertia[2] / update.inertia[0]
    assert not np.any(L.inertial_rows(build_scene({**config, "mass": 0.0}), model))


def _record_alone(scene, model, box, n_fibers, r, step, row):
    """One record row by the scalar formulas of physics/stress.py (what the compiled backends' host side computes)."""
    import math

    import numpy as np

    from fiberpipe.physics import stress
    from fiberpipe.physics.order import order_parameter

    rp, volume = scene.aspect_ratio, float(np.prod(box[r]))
    sym = lambda v: np.array([[v[0], v[1], v[2]], [v[1], v[3], v[4]], [v[2], v[4], v[5]]])  # noqa: E731
    v = stress.to_components(stress.virial_prefactor(rp, volume) * row[L.R_VIRIAL:L.R_VIRIAL + 9].reshape(3, 3))
    sl = stress.to_components(stress.stresslet_prefactor(model.stress_form, rp, volume) * sym(row[L.R_STRESSLET:L.R_STRESSLET + 6]))
    pp, d_r = sym(row[L.R_PP:L.R_PP + 6]), model.rotational_diffusivities[r]
    br = np.zeros(6) if d_r == 0.0 else stress.to_components(
        24.0 * math.pi * rp**3 * model.brownian_coefficient * d_r / volume * (pp - n_fibers * np.eye(3) / 3.0))
    s = float(order_parameter(np.linalg.eigvalsh(pp / n_fibers - np.eye(3) / 3.0)[-1]))
    return v + sl + br, v, sl, br, s


def test_records_of_a_batch_in_one_pass_equal_each_row_alone():
    """records_from_rows (all of a chunk's record rows at once, the host side of the cupy and cpu backends) = the
    scalar formulas row by row, bit for bit, with different D_R* and boxes per replica, both stress forms, D_R* = 0."""
    import numpy as np

    from fiberpipe.engine.rigid import RigidModel
    from fiberpipe.scene import build_scene

    rng = np.random.default_rng(5)
    for extra in ({"peclet": [0.5, 2.0, 40.0]}, {"peclet": [1.0, 3.0, 9.0], "stress": "spheroid"}, {"brownian": False, "peclet": 1.0}):
        scene = build_scene(dict(n_fibers=400, replicas=3, dt=1e-4, t_end=1e-2, output=dict(every=1e-3), **extra))
        model = RigidModel(scene)
        box = np.asarray(scene.box, dtype=float) * np.array([[1.0], [1.1], [0.9]])
        n_rows = 7
        replicas, steps = rng.integers(0, 3, n_rows), rng.integers(0, 10_000, n_rows)
        rows = rng.normal(size=(n_rows, L.R_STRIDE))
        rows[:, L.R_CONTACTS] = rng.integers(0, 40, n_rows)
        rows[0, L.R_MINGAP] = np.inf
        got = L.records_from_rows(scene, model, box, 400, replicas, steps, rows)
        for rec, r, step, row in zip(got, replicas, steps, rows):
            total, v, sl, br, s = _record_alone(scene, model, box, 400, r, step, row)
            assert (rec.replica, rec.step, rec.time, rec.contacts) == (r, step, step * scene.dt, int(row[L.R_CONTACTS]))
            for name, want in (("stress", total), ("stress_virial", v), ("stress_stresslet", sl), ("stress_brownian", br)):
                assert np.array_equal(getattr(rec, name), want), name
            assert rec.order_S == s
            assert rec.max_overlap == (0.0 if not np.isfinite(row[L.R_MINGAP]) else max(0.0, -row[L.R_MINGAP]))
        assert L.records_from_rows(scene, model, box, 400, [], [], np.zeros((0, L.R_STRIDE))) == []
