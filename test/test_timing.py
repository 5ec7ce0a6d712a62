"""The per-scan stage timings, and the CPU as benchmarks name it: model name, cores and the
instruction sets inference depends on."""

from __future__ import annotations

import os
import platform
from pathlib import Path

import pytest

from fmvnet_core.support.timing import (
    LABELLER_STAGES,
    PREPROCESS_STAGES,
    SCAN_STAGES,
    cpu_description,
    cpu_name,
    isa_features,
    labeller_timings,
    scan_timings,
    stage_ms,
)

# /proc/cpuinfo flags (abridged) of the two CPUs these machines have been: an AMD EPYC Zen 3 and
# an Intel Xeon Sapphire Rapids.
ZEN3 = {"fma", "avx", "avx2", "bmi2", "vaes", "sha_ni"}
SAPPHIRE_RAPIDS = ZEN3 | {"avx512f", "avx512bw", "avx512_vnni", "avx_vnni", "avx512_bf16", "amx_bf16", "amx_int8", "amx_tile"}


def test_isa_features_of_known_cpus():
    assert isa_features(ZEN3) == (["AVX2"], ["AVX-512", "VNNI", "AVX512-BF16", "AMX"])
    assert isa_features(SAPPHIRE_RAPIDS) == (["AVX2", "AVX-512", "VNNI", "AVX512-BF16", "AMX"], [])
    assert isa_features({"avx2", "avx_vnni"}) == (["AVX2", "VNNI"], ["AVX-512", "AVX512-BF16", "AMX"])  # Alder Lake


#: /proc/cpuinfo of a Raspberry Pi 5 (4 Cortex-A76 cores; abridged to two) and of an RK3588
#: (big.LITTLE: its Cortex-A55 cores listed first).
PI5_CPU = """processor\t: 0
BogoMIPS\t: 108.00
Features\t: fp asimd evtstrm aes pmull sha1 sha2 crc32 atomics fphp asimdhp cpuid asimdrdm lrcpc dcpop asimddp
CPU implementer\t: 0x41
CPU architecture: 8
CPU part\t: 0xd0b

processor\t: 1
Features\t: fp asimd evtstrm aes pmull sha1 sha2 crc32 atomics fphp asimdhp cpuid asimdrdm lrcpc dcpop asimddp
CPU implementer\t: 0x41
CPU part\t: 0xd0b
"""
RK3588_CPU = PI5_CPU.replace("0xd0b", "0xd05", 1) + "CPU implementer\t: 0x41\nCPU part\t: 0xd0b\n"


def test_an_arm_cpu_is_named_by_its_cores_and_described_by_its_features():
    assert cpu_name(PI5_CPU, "aarch64") == "Cortex-A76"
    assert cpu_name(RK3588_CPU, "aarch64") == "Cortex-A55 + Cortex-A76"
    assert cpu_name(PI5_CPU.replace("0xd0b", "0xd99"), "aarch64") == "ARM part 0x41/0xd99"
    assert cpu_description(PI5_CPU, "aarch64") == (
        f"Cortex-A76, {os.cpu_count()} cores (NEON, FP16, DOTPROD; no I8MM, BF16, SVE)")
    assert isa_features({"asimd", "asimddp", "i8mm", "bf16", "sve"}, "arm64") == (  # Neoverse-V1
        ["NEON", "DOTPROD", "I8MM", "BF16", "SVE"], ["FP16"])


def test_an_arm_machine_under_emulation_does_not_take_the_hosts_cpu_for_its_own():
    # qemu-user (the ARM64 check, docs/arm64.md) shows the x86-64 host's /proc/cpuinfo.
    host = "processor\t: 0\nmodel name\t: AMD EPYC 7B13\nflags\t: fpu avx avx2 fma\n"
    assert cpu_description(host, "aarch64") == f"aarch64 CPU, {os.cpu_count()} cores (no /proc/cpuinfo Features)"
    assert cpu_description(host, "x86_64") == (
        f"AMD EPYC 7B13, {os.cpu_count()} cores (AVX2; no AVX-512, VNNI, AVX512-BF16, AMX)")


@pytest.mark.skipif(platform.machine() != "x86_64", reason="reads an x86-64 CPU's model name and flags")
def test_this_cpu_is_described_from_proc_cpuinfo():
    cpuinfo = Path("/proc/cpuinfo")
    if not cpuinfo.is_file():
        pytest.skip("no /proc/cpuinfo on this system")
    lines = cpuinfo.read_text().splitlines()
    model = next(line.split(":", 1)[1].strip() for line in lines if line.startswith("model name"))
    flags = set(next(line.split(":", 1)[1] for line in lines if line.startswith("flags")).split())
    present, absent = isa_features(flags)
    assert cpu_name() == model
    assert cpu_description().startswith(f"{model}, {os.cpu_count()} cores (")
    assert ("AVX2" in present) == ("avx2" in flags) and set(present) | set(absent) == {
        "AVX2", "AVX-512", "VNNI", "AVX512-BF16", "AMX"}
    assert all(name in cpu_description() for name in present + absent)


def test_the_stage_timings_of_one_scan_add_up_as_the_node_publishes_them():
    preprocess = stage_ms(PREPROCESS_STAGES, (1.0, 1.001, 1.003, 1.006, 1.010))
    assert preprocess == pytest.approx({"rings": 1.0, "project": 2.0, "knni": 3.0, "tensor": 4.0})
    labelled = labeller_timings(5.0, preprocess, 20.0, 2.0)
    assert labelled == pytest.approx({"convert": 5.0, "project": 7.0, "knni": 3.0, "inference": 20.0, "nla": 2.0})
    assert tuple(labelled) == LABELLER_STAGES
    node = scan_timings(labelled, start=10.0, labelled=10.040, done=10.045, parsed=10.001)
    assert tuple(node) == SCAN_STAGES
    assert node == pytest.approx({**labelled, "convert": 6.0, "publish": 5.0, "total": 45.0})
    assert scan_timings(labelled, 10.0, 10.040, 10.045)["convert"] == 5.0  # nothing parsed (offline)
    with pytest.raises(ValueError):
        stage_ms(PREPROCESS_STAGES, (1.0, 2.0))
