"""The CPU a trial's file records tells machine types apart that share a model name."""
from __future__ import annotations

from ssrl_core.machine import cpu_model, describe_cpu

ZEN4 = "processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: 25\nmodel\t\t: 17\nmodel name\t: AMD EPYC\n" \
       "flags\t\t: fpu sse4_2 avx avx2 avx512f avx512bw\n\nprocessor\t: 1\nmodel name\t: other\n"
OLDER = "processor\t: 0\ncpu family\t: 23\nmodel\t\t: 49\nmodel name\t: AMD EPYC\nflags\t\t: fpu sse4_2 avx avx2\n"


def test_two_cpus_of_one_model_name_are_told_apart():
    assert describe_cpu(ZEN4) == "AMD EPYC (family 25, model 17, avx512f)", "the first processor's block, widest SIMD"
    assert describe_cpu(OLDER) == "AMD EPYC (family 23, model 49, avx2)"
    assert describe_cpu("model name\t: Some CPU\n") == "Some CPU", "fields the text lacks are left out"
    assert describe_cpu("") == ""
    assert cpu_model(), "this machine's CPU is named"
