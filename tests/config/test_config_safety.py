"""Configs cannot silently switch safety off: non-finite numbers, duplicate keys, unbounded
durations, non-regular or huge files are all one-line errors."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import types
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated, Any, Union, get_args, get_origin

import numpy as np
import pytest
import yaml
from pydantic import BaseModel

from acrobot_hil.config import AcrobotConfig, ConfigError, load_config, parse_config
from acrobot_hil.config.base import MAX_RUN_DURATION, MAX_SIM_DURATION
from acrobot_hil.config.loader import MAX_CONFIG_BYTES
from acrobot_hil.config.models import TipForce
from acrobot_hil.runtime.stats import CycleStats

REPO = Path(__file__).resolve().parents[2]

# Models with required fields, and a valid value for each, so a case can hold one of them.
REQUIRED: dict[type[BaseModel], dict[str, Any]] = {TipForce: {"t_start": 0.0, "t_end": 1.0}}

Maker = Callable[[Any], Any]


def _leaf(bad: Any) -> Any:
    return bad


def _one_item(make: Maker) -> Maker:
    def build(bad: Any) -> Any:
        return [make(bad)]

    return build


def _tuple_item(make: Maker, i: int, n: int) -> Maker:
    def build(bad: Any) -> Any:
        return [make(bad) if j == i else 1.0 for j in range(n)]

    return build


def _model_field(model: type[BaseModel], name: str, make: Maker) -> Maker:
    def build(bad: Any) -> Any:
        return {**REQUIRED.get(model, {}), name: make(bad)}

    return build


def _float_leaves(tp: Any) -> Iterator[tuple[tuple[str, ...], Maker]]:
    """Every float reachable in type ``tp``: (path below it, a builder of a valid value with the leaf = bad)."""
    if get_origin(tp) is Annotated:
        yield from _float_leaves(get_args(tp)[0])
    elif get_origin(tp) in (Union, types.UnionType):
        for arg in get_args(tp):
            if arg is not type(None):
                yield from _float_leaves(arg)
    elif tp is float:
        yield (), _leaf
    elif isinstance(tp, type) and issubclass(tp, BaseModel):
        yield from _model_leaves(tp)
    elif get_origin(tp) is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            for sub, make in _float_leaves(args[0]):
                yield ("0", *sub), _one_item(make)
        else:
            for i, arg in enumerate(args):
                assert _bare(arg) is float, f"fixed tuple of {arg}: give it a valid sample here"
                for sub, make in _float_leaves(arg):
                    yield (str(i), *sub), _tuple_item(make, i, len(args))
    elif get_origin(tp) in (list, dict):
        raise AssertionError(f"{tp}: extend the walk to lists and dicts before adding such a field")


def _bare(tp: Any) -> Any:
    return get_args(tp)[0] if get_origin(tp) is Annotated else tp


def _model_leaves(model: type[BaseModel]) -> Iterator[tuple[tuple[str, ...], Maker]]:
    required = {name for name, f in model.model_fields.items() if f.is_required()}
    assert required <= set(REQUIRED.get(model, {})), f"{model.__name__}: add valid values for {required}"
    for name, field in model.model_fields.items():
        for sub, make in _float_leaves(field.annotation):
            yield (name, *sub), _model_field(model, name, make)


FLOAT_FIELDS = sorted(((".".join(p), m) for p, m in _model_leaves(AcrobotConfig)), key=lambda c: c[0])
# YAML spellings of NaN and ±inf; PyYAML reads `1e999` as a string, which pydantic would turn into inf.
BAD_TOKENS = (".nan", ".NaN", ".inf", "-.inf", "+.Inf", "1e999", "-1e999", "1.0e+999", "nan", "-Infinity")


def test_the_walk_finds_every_section_and_kind_of_float() -> None:
    paths = {p for p, _ in FLOAT_FIELDS}
    for expected in (
        "limits.torque",
        "limits.joint_velocity",
        "controller.lqr.q.2",
        "controller.mpc.torque_limit",
        "controller.model.friction.coulomb_a",  # Optional nested model
        "sim.disturbances.0.fx",  # variadic tuple of models
        "emulator.disturbances.0.t_end",  # Optional variadic tuple
        "emulator.plant.com_p",  # Optional float in an Optional model
        "runtime.proximal.offset_deg",
        "audit.torque_off_tolerance",
        "bus.rated_torque",
    ):
        assert expected in paths, expected
    assert len(paths) > 150, len(paths)  # measured 166


def test_every_float_field_rejects_nan_and_inf_with_one_line_naming_it(tmp_path: Path) -> None:
    f = tmp_path / "bad.yaml"
    validated = []
    for path, make in FLOAT_FIELDS:
        text = yaml.safe_dump(make("__BAD__"), sort_keys=False)  # e.g. {"sim": {"disturbances": [{..}]}}
        assert text.count("__BAD__") == 1, text
        for token in BAD_TOKENS:
            f.write_text(text.replace("__BAD__", token))
            try:
                load_config(f)
            except ConfigError as err:
                lines = str(err).splitlines()
                assert f"{f}: {path}: Input should be a finite number" in lines, (token, lines)
                assert all(line.startswith(f"{f}: ") for line in lines), lines
            else:
                validated.append((path, token))
    assert validated == []
    assert len(FLOAT_FIELDS) * len(BAD_TOKENS) > 1500  # the 250 configs, and more


def test_non_finite_python_values_are_rejected_too() -> None:
    # Configs built in code (bench scripts, the CLI's overrides) take the same path as files.
    for bad in (float("nan"), float("inf"), -float("inf"), np.float64("nan")):
        with pytest.raises(ConfigError, match=r"limits\.torque: Input should be a finite number"):
            parse_config({"limits": {"torque": bad}})
        with pytest.raises(ConfigError, match=r"controller\.kapitza\.k_d_r: Input should be a finite number"):
            parse_config({"controller": {"kapitza": {"k_d_r": bad}}})


@pytest.mark.parametrize(
    ("text", "line", "key"),
    [
        ("limits:\n  torque: 100.0\n  torque: 900.0\n", 3, "torque"),
        ("limits: {torque: 1}\nsim: {}\nlimits: {torque: 2}\n", 3, "limits"),
        ("sim:\n  disturbances:\n    - t_start: 0\n      t_end: 1\n      t_end: 9\n", 5, "t_end"),
        ("controller:\n  kind: lqr\n  lqr: {r: 1, r: 2}\n", 3, "r"),
    ],
)
def test_duplicate_keys_are_one_line_errors(tmp_path: Path, text: str, line: int, key: str) -> None:
    f = tmp_path / "dup.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(f)
    assert str(info.value) == f"{f}: line {line}: duplicate key {key!r}"


def test_a_merge_key_may_override_what_it_merges(tmp_path: Path) -> None:
    # `<<: *x` then an explicit key is YAML's documented override, not a repeated key.
    f = tmp_path / "merge.yaml"
    f.write_text("plant: &p {l_p: 0.75, m_p: 7.0}\ncontroller:\n  model:\n    <<: *p\n    m_p: 7.5\n")
    cfg = load_config(f)
    assert cfg.controller.model is not None
    assert (cfg.controller.model.l_p, cfg.controller.model.m_p) == (0.75, 7.5)


def _load_within(path: Path, seconds: float) -> str:
    """load_config(path)'s error, failing the test (not hanging it) if it does not return in time."""
    out: list[str] = []

    def target() -> None:
        try:
            load_config(path)
            out.append("loaded")
        except ConfigError as err:
            out.append(str(err))

    th = threading.Thread(target=target, daemon=True)
    th.start()
    th.join(seconds)  # generous: a correct load returns in milliseconds; a hang never returns
    assert out, f"load_config({path}) did not return within {seconds} s"
    return out[0]


def test_a_fifo_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "cfg.fifo"
    os.mkfifo(fifo)
    assert _load_within(fifo, 60.0) == f"{fifo}: cannot read: not a regular file"


@pytest.mark.parametrize("path", ["/dev/zero", "/dev/null"])
def test_devices_are_refused(path: str) -> None:
    assert _load_within(Path(path), 60.0) == f"{path}: cannot read: not a regular file"


def test_a_directory_is_refused(tmp_path: Path) -> None:
    assert _load_within(tmp_path, 60.0) == f"{tmp_path}: cannot read: a directory"


def test_file_size_is_bounded(tmp_path: Path) -> None:
    line = b"# padding\n"
    body = b"limits: {torque: 100.0}\n"
    at_limit = tmp_path / "big.yaml"
    at_limit.write_bytes(body + line * ((MAX_CONFIG_BYTES - len(body)) // len(line)) + b"#" * 0)
    pad = MAX_CONFIG_BYTES - at_limit.stat().st_size
    at_limit.write_bytes(at_limit.read_bytes() + b"#" * pad)
    assert at_limit.stat().st_size == MAX_CONFIG_BYTES
    assert load_config(at_limit).limits.torque == 100.0
    over = tmp_path / "over.yaml"
    over.write_bytes(at_limit.read_bytes() + b"\n")
    assert _load_within(over, 60.0) == f"{over}: cannot read: larger than {MAX_CONFIG_BYTES} bytes, not a config"


def test_deep_nesting_and_binary_are_one_line(tmp_path: Path) -> None:
    deep = tmp_path / "deep.yaml"
    deep.write_text("plant: " + "[" * 50_000 + "]" * 50_000 + "\n")
    msg = _load_within(deep, 60.0)
    assert len(msg.splitlines()) == 1 and msg.startswith(f"{deep}: "), msg
    binary = tmp_path / "bin.yaml"
    binary.write_bytes(b"plant:\n  l_p: \xff\xfe\n")
    assert _load_within(binary, 60.0) == f"{binary}: cannot read: not UTF-8 text (byte 14)"


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        ({"runtime": {"duration": MAX_RUN_DURATION * 1.0001}}, "runtime.duration: Input should be less than or equal"),
        ({"runtime": {"duration": 1e7}}, "runtime.duration: Input should be less than or equal to 86400"),
        ({"sim": {"duration": MAX_SIM_DURATION + 1.0}}, "sim.duration: Input should be less than or equal to 3600"),
        ({"runtime": {"boot_timeout": 1e9}}, "runtime.boot_timeout: Input should be less than or equal to 60"),
        ({"runtime": {"stop_timeout": 61}}, "runtime.stop_timeout: Input should be less than or equal to 60"),
        ({"runtime": {"torque_off_cycles": 10**9}}, "runtime.torque_off_cycles: Input should be less than or equal"),
        ({"emulator": {"lockstep_sync_timeout_s": 1e6}}, "emulator.lockstep_sync_timeout_s: Input should be less"),
        ({"bus": {"cycle_rate": 100.0, "rpdo_timeout_cycles": 6554}}, "bus: Value error, rpdo_timeout_cycles"),
        (
            {"sim": {"step": 1e-300, "control_rate": 1e-6}},
            "sim.step: Input should be greater than or equal to 0.000001",
        ),
        ({"controller": {"mpc": {"horizon_steps": 10**9}}}, "controller.mpc.horizon_steps: Input should be less"),
    ],
)
def test_durations_waits_and_sizes_are_bounded(data: dict[str, Any], expected: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse_config(data, "x.yaml")
    assert f"x.yaml: {expected}" in str(info.value)


def test_the_largest_allowed_durations_validate() -> None:
    cfg = parse_config({"runtime": {"duration": MAX_RUN_DURATION}, "sim": {"duration": MAX_SIM_DURATION}})
    assert (cfg.runtime.duration, cfg.sim.duration) == (86_400.0, 3_600.0)


def test_cycle_stats_preallocate_a_bounded_buffer_and_grow() -> None:
    # The run loop sizes CycleStats from runtime.duration; 24 h at 1 MHz must not preallocate 2 GiB.
    stats = CycleStats(10**11)
    assert stats.jitter_s().size == 0
    cap = stats._jitter.size  # private, but the buffer size is what this test is about
    assert cap <= 1 << 20
    for k in range(cap + 3):
        stats.record(k, 2 * k, k % 7 == 0)
    assert stats.n == cap + 3
    np.testing.assert_allclose(stats.jitter_s(), np.arange(cap + 3) * 1e-9, rtol=1e-12, atol=0)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "acrobot_hil.cli", *args], capture_output=True, text=True, timeout=120, cwd=REPO
    )


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (
            ("run", "--duration", "1e7"),
            "error: command line: runtime.duration: Input should be less than or equal to 86400",
        ),
        (
            ("sim", "--duration", "3601"),
            "error: command line: sim.duration: Input should be less than or equal to 3600",
        ),
    ],
)
def test_cli_overrides_past_the_bounds_are_one_line_errors(args: tuple[str, ...], expected: str) -> None:
    res = _cli(*args)
    assert res.returncode == 2, res.stderr
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error: ")]
    assert errors == [expected], res.stderr
    assert "Traceback" not in res.stderr


def test_cli_config_with_inf_torque_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "inf.yaml"
    bad.write_text("limits:\n  torque: .inf\n  joint_velocity: 1e999\n")
    res = _cli("config", "validate", str(bad))
    assert res.returncode == 2
    assert res.stderr.splitlines()[-2:] == [
        f"error: {bad}: limits.torque: Input should be a finite number",
        f"error: {bad}: limits.joint_velocity: Input should be a finite number",
    ]
