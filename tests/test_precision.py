"""`precision: auto` picks bf16 only where the CPU computes it natively; explicit settings are kept."""
import pytest

from vbcom.config import TrainCfg
from vbcom.precision import cpu_flags, resolve_precision


def test_auto_follows_the_cpu_flags():
    assert resolve_precision("auto", "cpu", {"avx512f", "amx_bf16", "amx_tile"})[0] == "bf16"
    assert resolve_precision("auto", "cpu", {"avx512f", "avx512_bf16"})[0] == "bf16"
    precision, why = resolve_precision("auto", "cpu", {"avx512f", "avx2"})
    assert precision == "float32" and "no native bf16" in why


def test_explicit_settings_are_kept_and_bad_values_named():
    assert resolve_precision("float32", "cpu", {"amx_bf16"}) == ("float32", "set explicitly")
    assert resolve_precision("bf16", "cpu", set()) == ("bf16", "set explicitly")
    with pytest.raises(ValueError, match="precision must be one of.*'fp16'"):
        resolve_precision("fp16", "cpu")


def test_cpu_flags_reads_the_flags_line(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nmodel name\t: Test CPU\nflags\t\t: fpu sse avx512_bf16 amx_tile\n\nprocessor\t: 1\n")
    assert cpu_flags(info) == {"fpu", "sse", "avx512_bf16", "amx_tile"}
    assert cpu_flags(tmp_path / "missing") == set()


def test_defaults_are_auto_precision_and_auto_update_threads():
    cfg = TrainCfg()
    assert cfg.precision == "auto" and cfg.update_threads == "auto"
