"""The CUDA sources compile for the cards the GPU backends run on (sm_90: H100, H200), without a GPU.

cupy compiles kernel_source() with NVRTC at the first GPU run; a compile error there would cost a device call.
This compiles the same text, with the same options and every template instantiation the backend asks NVRTC for,
with nvcc for sm_90 (nvcc's device front end is NVRTC's; the sources include no header, so nvcc's implicit
runtime header hides nothing NVRTC lacks: checked below). Skipped where nvcc is absent.
"""
from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest

from fiberpipe.backends.kernel_source import FLEXIBLE_KERNELS, FLEXIBLE_STEP_KERNELS, compile_options, kernel_source, rigid_name_expressions
from gpu_probes import PLAIN, name_expressions, probe_source

NVCC = shutil.which("nvcc")
pytestmark = pytest.mark.skipif(NVCC is None, reason="nvcc is not available")
ARCH = "sm_90"
# what NVRTC does not provide without headers (cupy passes none): host library names and header macros
NOT_IN_NVRTC = re.compile(r"\b(M_PI|INFINITY|NAN|HUGE_VALF?|DBL_\w+|FLT_\w+|CUDART_\w+|u?int(8|16|32|64)_t|std::\w+|printf|assert)\b")


def _compile(tmp_path, source: str, options, name: str) -> dict[str, int]:
    """Compile to a cubin; returns the registers per thread of each entry point (ptxas -v)."""
    path = tmp_path / f"{name}.cu"
    path.write_text(source)
    cmd = [NVCC, f"-arch={ARCH}", "-cubin", *options, "-Xptxas", "-v", "-o", str(tmp_path / f"{name}.cubin"), str(path)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-4000:]
    entries = re.findall(r"Compiling entry function '(\w+)'.*?Used (\d+) registers", done.stderr, re.DOTALL)
    return {entry: int(regs) for entry, regs in entries}


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_rigid_kernels_compile_with_every_instantiation(tmp_path, dtype):
    source = kernel_source("rigid.cu")
    assert not NOT_IN_NVRTC.search(source)
    names = rigid_name_expressions(dtype)
    # taking each kernel's address instantiates it, as NVRTC's name expressions do
    source += "\nvoid* fp_instances[] = {" + ", ".join(f"(void*)&{expr}" for expr in names.values()) + "};\n"
    registers = _compile(tmp_path, source, compile_options(dtype), "rigid")
    mangled = [e for e in registers if e.startswith("_ZN2fp")]
    assert len(mangled) == len(names), sorted(registers)
    assert not any(e.startswith("k_") for e in registers), sorted(registers)  # the package's source has no probe


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_probe_kernels_compile_after_the_rigid_source(tmp_path, dtype):
    """tests/kernels/probes.cu appended to rigid.cu, as tests/gpu_probes.py hands it to NVRTC."""
    source = probe_source()
    assert not NOT_IN_NVRTC.search(source)
    names = name_expressions(dtype)
    source += "\nvoid* fp_probe_instances[] = {" + ", ".join(f"(void*)&{expr}" for expr in names.values()) + "};\n"
    registers = _compile(tmp_path, source, compile_options(dtype), "probes")
    assert set(PLAIN) <= set(registers), sorted(registers)
    assert all(any(k in e for e in registers) for k in names), sorted(registers)


def test_flexible_kernels_compile(tmp_path):
    source = kernel_source("flexible.cu")
    assert not NOT_IN_NVRTC.search(source)
    registers = _compile(tmp_path, source, compile_options(np.float64), "flexible")
    assert set(FLEXIBLE_KERNELS) <= set(registers), sorted(registers)


@pytest.mark.slow  # ~30 s: the whole step is one kernel
def test_the_device_step_of_the_flexible_model_compiles(tmp_path):
    source = kernel_source("flexible_step.cu")
    assert not NOT_IN_NVRTC.search(source)
    registers = _compile(tmp_path, source, compile_options(np.float64), "flexible_step")
    assert set(FLEXIBLE_STEP_KERNELS) <= set(registers), sorted(registers)
