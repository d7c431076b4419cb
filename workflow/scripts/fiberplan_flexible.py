"""Plan of the chapter-4 figures (Figs. 4.3-4.10): suspensions of linked-spherocylinder fibers, never dried (ND) or
dried and rehydrated (DR), sheared and then at rest (thesis Secs. 4.2.2-4.3).

One config entry, ``figures.chapter4``, serves all eight figures (``fiberplan.expand_config`` copies it onto
fig4_3 ... fig4_10), so the (mu, A_N) grid is simulated once: every grid point is an ND point and a DR point, each
with its own seeds. Times (the t1..t6 schedule of Eq. 4.6, the ND run length, the averaging windows, frame and
series spacings, block lengths) are written in thesis units and multiplied by ``time_scale``; the drying and
rehydration rates follow, alpha' = alpha^(1/time_scale), so that drying still just reaches Phi_max between the
scaled t1 and t2 and every box change (each scaled ``box_every``) is the thesis's Phi step. Every time is put on
the dt grid; the averaging windows hold the frames inside the scaled thesis windows.

Each point carries its analysis windows (``point_meta[point]["analysis"]``): Sec. 4.3 averages eta_r and I over
1000-1500 (ND) and t4-t5 (DR), clusters over 1200-1500 (ND) and t4-t5 (DR), E_elas over 1900-2000 (ND) and
t6 - 100 to t6 (DR); the contact separations of Fig. 4.10 are taken with E_elas, at rest at the end of the runs.
"""
from __future__ import annotations

import copy
import math

from fiberpipe.scene import FLEXIBLE_DEFAULTS
from plan_model import Plan, figure_input, fmt, row, short_hash, sig

FIGURE_IDS = ("fig4_3", "fig4_4", "fig4_5", "fig4_6", "fig4_7", "fig4_8", "fig4_9", "fig4_10")
WINDOW_KINDS = ("stress", "segregation", "clusters", "elastic")
"""The analyses of the chapter-4 figures, each averaged over its own window."""


def on_grid(t: float, step: float, how=round) -> float:
    """t rounded (``how``: round, math.floor or math.ceil, to within 1e-9 steps) to a multiple of ``step``."""
    x = t / step
    k = round(x) if abs(x - round(x)) < 1e-9 else how(x)
    return float(f"{k * step:.12g}")


class Chapter4:
    """The ND and DR points of one ``figures.chapter4`` entry (built once per plan, shared by the eight figures)."""

    def __init__(self, plan: Plan, spec: dict):
        self.plan, self.spec = plan, spec
        self.scale = float(spec["time_scale"])
        self.dt = float(spec["dt"])
        self.frame_every = max(self.dt, on_grid(spec["frame_every"] * self.scale, self.dt))
        self.series_every = max(1, round(spec["series_every"] * self.scale / self.dt))
        self.nd, self.dr = {}, {}  # (mu, A_N) -> point
        for mu in spec["friction"]:
            for a_n in spec["attraction"]:
                self.add(mu, a_n)
        for mu, a_n in spec["snapshots"]["cases"]:  # normally grid points already
            self.add(mu, a_n)

    def time(self, t_thesis: float, how=round) -> float:
        """A thesis time, scaled, on the dt grid."""
        return on_grid(t_thesis * self.scale, self.dt, how)

    # ---- points ---------------------------------------------------------------------------------------------
    def schedule(self) -> dict:
        """The scaled dry-rehydrate protocol (Eq. 4.6) on the dt grid; t6 is the run's end. The starts of drying
        and rehydration (t1, t3) are rounded down and their ends (t2, t4) up, so that each still lasts at least
        its scaled length and the scaled rates reach Phi_max and Phi_min."""
        p = self.spec["protocol"]
        rounding = (math.floor, math.ceil, math.floor, math.ceil, round, round)
        t = [self.time(x, how) for x, how in zip(p["t"], rounding)]
        return {"kind": "dry_rehydrate", "t": t, "alpha": sig(p["alpha"] ** (1.0 / self.scale), 12),
                "beta": sig(p["beta"] ** (1.0 / self.scale), 12), "ratio": p["ratio"],
                "box_every": max(self.dt, on_grid(p["box_every"] * self.scale, self.dt))}

    def windows(self, dried: bool, schedule: dict | None) -> dict:
        """Per analysis kind: ``start``, ``end`` (on the frame grid) and ``block`` (t_s), Sec. 4.3."""
        w = self.spec["windows"]["dried" if dried else "never_dried"]
        blocks = self.spec["block"]
        out = {}
        for kind in WINDOW_KINDS:  # the frames inside the scaled window
            start, end = (on_grid(x * self.scale, self.frame_every, how) for x, how in zip(w[kind], (math.ceil, math.floor)))
            out[kind] = {"start": start, "end": end,
                         "block": sig(max(blocks[kind] * self.scale, self.frame_every if kind != "stress" else 0.0), 9)}
        if schedule and not out["stress"]["end"] <= schedule["t"][4]:
            raise ValueError(f"figures.chapter4.windows.dried.stress must end by t5 = {self.spec['protocol']['t'][4]}")
        return out

    def add(self, mu: float, a_n: float) -> None:
        for dried in (False, True):
            table = self.dr if dried else self.nd
            if (mu, a_n) not in table:
                table[(mu, a_n)] = self.add_point(float(mu), float(a_n), dried)

    def add_point(self, mu: float, a_n: float, dried: bool) -> str:
        plan, spec = self.plan, self.spec
        if dried:
            protocol = self.schedule()
            t_end = protocol["t"][5]
        else:
            nd = spec["never_dried"]
            protocol = {"kind": "none", "rest_from": self.time(nd["rest_from"])}
            t_end = self.time(nd["t_end"])
        scene = {
            **copy.deepcopy(spec["scene"]), "model": "flexible", "friction": mu, "attraction": a_n, "protocol": protocol,
            "shear_rate": 1.0, "brownian": False, "dt": self.dt, "t_end": t_end,
            "output": {"every": self.frame_every, "series_every": self.series_every}, "replicas": 1,
            "backend": spec.get("backend", plan.config["backend"]), "precision": "float64",  # the linked model runs in float64 only
        }  # fmt: skip
        key = {k: v for k, v in scene.items() if k not in ("backend", "precision")}
        sc = spec["scene"]
        word = "dr" if dried else "nd"
        point = (f"flex_rp{fmt(sc['aspect_ratio'])}_n{sc['segments']}_mu{fmt(mu)}_an{fmt(a_n)}_{word}"
                 f"-{short_hash(key)}")  # fmt: skip
        rp, n_fib, phi = float(sc["aspect_ratio"]), int(sc["n_fibers"]), float(sc["volume_fraction"])
        windows = self.windows(dried, protocol if dried else None)
        seg_l = rp / int(sc["segments"])
        analysis = {
            "stress": windows["stress"],
            "segregation": {**windows["segregation"], "bin_side": seg_l},  # Sec. 4.2.4: cubic bins of side r_ps b
            "clusters": {**windows["clusters"], "major_fraction": spec["major_fraction"]},
            "elastic": windows["elastic"],
        }
        meta = {
            "model": "flexible", "protocol": word, "friction": mu, "attraction": a_n, "aspect_ratio": rp,
            "segments": int(sc["segments"]), "n_fibers": n_fib, "volume_fraction": phi, "dt": self.dt, "t_end": t_end,
            "frame_every": self.frame_every, "schedule": protocol, "interaction": sc.get("interaction", {}),
            "seeds": list(spec["seeds"]["dried" if dried else "never_dried"]), "analysis": analysis,
        }  # fmt: skip
        return plan.register_point(point, scene, meta, meta["seeds"])

    # ---- rows of the figure inputs -----------------------------------------------------------------------------
    def rows(self, kinds, dried_only: bool = False, frictions=None, traj: bool = False) -> list[dict]:
        """Per mu (``frictions``, default all), the ND rows over the A_N grid, then the DR rows (only the DR rows
        with ``dried_only``); a row's ``protocol`` column (nd, dr) says which."""
        out = []
        for mu in self.spec["friction"] if frictions is None else frictions:
            for table in ((self.dr,) if dried_only else (self.nd, self.dr)):
                out += [row(self.plan, table[(mu, a)], kinds, traj=traj) for a in self.spec["attraction"]]
        return out

    def scale_note(self) -> str:
        sc, s = self.spec["scene"], self.spec["seeds"]
        it = {**FLEXIBLE_DEFAULTS["interaction"], **sc.get("interaction", {})}
        t = self.schedule()["t"]
        return (f"{self.plan.config['label']} scale: N_fib = {sc['n_fibers']} x {sc['segments']} segments, "
                f"r_p = {fmt(sc['aspect_ratio'])}, Phi_min = {fmt(sc['volume_fraction'])}, S_eff = {fmt(sc.get('stiffness', 0.05))}, "
                f"f_rep = {fmt(it['f_rep'])}, a_rep = {fmt(it['a_rep'])}, a_att = {fmt(it['a_att'])}, dt* = {fmt(self.dt)}, "
                f"t1..t6 = {', '.join(fmt(x) for x in t)} (thesis x {fmt(sig(self.scale))}), "
                f"seeds ND {len(s['never_dried'])} / DR {len(s['dried'])}, "
                f"backend = {self.spec.get('backend', self.plan.config['backend'])}")  # fmt: skip

    def figure(self, title: str, points: list[dict], **options) -> dict:
        """A chapter-4 figure input: its rows and the grid's options (friction, attraction, time_scale)."""
        return figure_input(title, self.scale_note(), points, friction=list(self.spec["friction"]),
                            attraction=list(self.spec["attraction"]), time_scale=self.scale, **options)


def chapter4(plan: Plan, spec: dict) -> Chapter4:
    """The shared Chapter4 of a plan (built on first use; the eight figures get the same spec)."""
    if "chapter4" not in plan.shared:
        plan.shared["chapter4"] = Chapter4(plan, spec)
    return plan.shared["chapter4"]


def fig4_3(plan: Plan, spec: dict) -> dict:
    ch = chapter4(plan, spec)
    mu = spec["transient_friction"]
    if mu not in spec["friction"]:
        raise ValueError(f"figures.chapter4.transient_friction = {mu} is not one of figures.chapter4.friction")
    return ch.figure(f"Fig. 4.3: Delta eta_r vs t* (mu = {fmt(mu)})", ch.rows(["stress"], frictions=[mu]), transient_friction=mu)


def fig4_4(plan: Plan, spec: dict) -> dict:
    ch = chapter4(plan, spec)
    return ch.figure("Fig. 4.4: eta_r vs A_N, ND, DR and their difference", ch.rows(["stress"]))


def fig4_5(plan: Plan, spec: dict) -> dict:
    """The snapshot cases (column ``case``: their index; option ``cases``: their (mu, A_N)), ND and DR rows each, and
    the times of their panels (option ``times``)."""
    ch = chapter4(plan, spec)
    snap = spec["snapshots"]
    t = ch.schedule()["t"]
    points = []
    for k, (mu, a_n) in enumerate(snap["cases"]):
        points += [row(plan, ch.nd[(mu, a_n)], [], traj=True, case=k), row(plan, ch.dr[(mu, a_n)], [], traj=True, case=k)]
    times = {"never_dried": [{"label": f"ND (thesis t* {fmt(snap['never_dried_time'])})", "time": ch.time(snap["never_dried_time"])}],
             "dried": [{"label": f"DR {name}", "time": t[int(name[1]) - 1]} for name in snap["dried_times"]]}  # fmt: skip
    return ch.figure("Fig. 4.5: snapshots of ND and DR suspensions", points, times=times, cases=snap["cases"])


def fig4_6(plan: Plan, spec: dict) -> dict:
    ch = chapter4(plan, spec)
    return ch.figure("Fig. 4.6: stored elastic energy vs A_N", ch.rows(["elastic"]))


def fig4_7(plan: Plan, spec: dict) -> dict:
    ch = chapter4(plan, spec)
    return ch.figure("Fig. 4.7: intensity of segregation vs A_N", ch.rows(["segregation"]))


def fig4_8(plan: Plan, spec: dict) -> dict:
    ch = chapter4(plan, spec)
    return ch.figure("Fig. 4.8: largest-cluster fraction vs A_N", ch.rows(["clusters"]))


def fig4_9(plan: Plan, spec: dict) -> dict:
    ch = chapter4(plan, spec)
    return ch.figure("Fig. 4.9: R_g and volume of the DR clusters vs A_N", ch.rows(["clusters"], dried_only=True),
                     major_fraction=spec["major_fraction"])


def fig4_10(plan: Plan, spec: dict) -> dict:
    ch = chapter4(plan, spec)
    return ch.figure("Fig. 4.10: contact separation vs A_N", ch.rows(["elastic"]))


FIGURES = {f: globals()[f] for f in FIGURE_IDS}
"""Figure id -> builder (fiberplan.FIGURES holds them with the chapter-3 ones)."""
