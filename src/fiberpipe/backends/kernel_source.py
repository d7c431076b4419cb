"""The CUDA sources of the GPU backends as NVRTC sees them, without importing cupy.

Kept apart from cupy_backend so that the sources can be checked where no GPU (and no cupy) is:
tests/test_gpu_compile.py compiles exactly this text, with the same options and the same template
instantiations, for the H100/H200 architecture with nvcc.
"""
from __future__ import annotations

import importlib.resources
import re

import numpy as np

TEMPLATED = ("k_bin", "k_build_list", "k_cell_key")
TEMPLATED_MERGED = ("k_integrate", "k_stiff_share", "k_forces")  # <T, MERGED>: rebuild inside the step (true) or in k_build_list (false)
FLEXIBLE_KERNELS = ("k_frames", "k_pairs", "k_gather", "k_joints", "k_rates", "k_add_loads", "k_joint_velocity", "k_joint_solve")
"""The extern "C" kernels of flexible.cu (float64 only)."""
FLEXIBLE_STEP_KERNELS = ("k_flexible_layout", "k_flexible_advance")
"""The extern "C" kernels of flexible_step.cu, the whole linked-fiber step on the device (float64 only)."""


def kernel_source(main: str = "rigid.cu") -> str:
    """``main`` (rigid.cu; flexible.cu for backends/cupy_flexible.py; flexible_step.cu for the device step) with what
    it includes inlined, each file once (read from the installed package)."""
    root = importlib.resources.files("fiberpipe").joinpath("kernels")
    done: set[str] = set()

    def inline(name: str) -> str:
        done.add(name)
        text = root.joinpath(name).read_text().replace("#pragma once", "")
        return re.sub(r'#include\s+"([^"]+)"', lambda m: "" if m.group(1) in done else inline(m.group(1)), text)

    src = inline(main)
    if re.search(r'#include\s+"', src):
        raise RuntimeError("an unresolved #include remains in the kernel source")
    return src


def compile_options(dtype, extra=()) -> tuple[str, ...]:
    """NVRTC options: float64 keeps NumPy's rounding (no fused multiply-add); float32 may contract."""
    opts = ["-std=c++17"]
    if np.dtype(dtype) == np.float64:
        opts.append("--fmad=false")
    return tuple(opts) + tuple(extra)


def rigid_name_expressions(dtype) -> dict[str, str]:
    """Key -> C++ name expression of each templated kernel of rigid.cu for one real type (the keys the backend
    calls them by: k_integrate_merged / k_integrate_split (k_stiff_share_..., k_forces_...) for the two step layouts, with _inertial for the inertial
    model's)."""
    ctype = "double" if np.dtype(dtype) == np.float64 else "float"
    names = {k: f"fp::{k}<{ctype}>" for k in TEMPLATED}
    for k in TEMPLATED_MERGED:
        names[f"{k}_merged"] = f"fp::{k}<{ctype}, true>"
        names[f"{k}_split"] = f"fp::{k}<{ctype}, false>"
    for layout, merged in (("merged", "true"), ("split", "false")):  # the inertial model's step (appendix A)
        names[f"k_integrate_{layout}_inertial"] = f"fp::k_integrate<{ctype}, {merged}, true>"
    return names
