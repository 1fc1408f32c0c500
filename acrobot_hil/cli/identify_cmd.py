"""`acrobot-hil identify`: the plant from sysid logs, with standard errors and a held-out validation."""

from __future__ import annotations

import datetime as _dt
from pathlib import Path
from typing import Annotated, Any

import typer

from acrobot_hil.cli.common import announce, resolve_config
from acrobot_hil.cli.errors import fail


def identify(
    logs: Annotated[list[Path], typer.Argument(help="Logs of sysid runs (controller.kind: sysid).")],
    out: Annotated[Path, typer.Option(help="Config to write: BASE with its plant section identified.")],
    config: Annotated[
        Path | None,
        typer.Option(help="BASE config (default configs/paper.yaml, else the packaged copy)."),
    ] = None,
    plot: Annotated[Path | None, typer.Option(help="Validation PNG (default: OUT with .png).")] = None,
    window: Annotated[float, typer.Option(help="Modulating window of the regression (s).")] = 0.4,
    holdout: Annotated[float, typer.Option(help="Share of each log kept for validation.")] = 0.25,
    logged_rates: Annotated[
        bool, typer.Option(help="Use the logged joint rates instead of deriving them from the angles.")
    ] = False,
) -> None:
    """Least squares on the base parameters; prints each with its standard error; validates on held-out data."""
    import math

    import yaml

    from acrobot_hil.config import ConfigError, load_config
    from acrobot_hil.config.loader import read_config_text
    from acrobot_hil.sysid.fit import IdentificationError
    from acrobot_hil.sysid.identify import identify as run_identify
    from acrobot_hil.sysid.logs import load_records
    from acrobot_hil.sysid.validate import plot_replay

    if not (math.isfinite(window) and 0.05 <= window <= 10.0):
        fail(f"--window must be in [0.05, 10] s, got {window}")
    if not (math.isfinite(holdout) and 0.05 <= holdout <= 0.75):
        fail(f"--holdout must be in [0.05, 0.75], got {holdout}")
    cfg, source = resolve_config(config)
    announce(source)
    try:
        records = load_records(logs, use_logged_rates=logged_rates)
        result = run_identify([r.record for r in records], cfg.plant, window_s=window, holdout=holdout)
    except IdentificationError as err:
        fail(str(err))
    typer.echo(f"torque: {records[0].torque_source}")
    for line in result.lines():
        typer.echo(line)
    try:
        # The same guarded read as the loader's (regular file, bounded size); it validated a moment ago.
        base: dict[str, Any] = yaml.safe_load(read_config_text(source.path)) or {}
    except (ConfigError, yaml.YAMLError) as err:
        fail(f"{source.path}: cannot read the base config again: {err}")
    base["plant"] = result.plant.model_dump(mode="json")
    controller = base.get("controller")
    if isinstance(controller, dict) and controller.get("model") is not None:
        controller.pop("model")
        typer.echo("note: the base set controller.model; it is dropped so that the controller uses the plant")
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    header = (
        f"# plant identified by `acrobot-hil identify` on {stamp} from {', '.join(str(p) for p in logs)}\n"
        f"# base config: {source.path}; condition number {result.fit.condition:.3g}; held-out torque-equation "
        f"error {result.equation_error * 100:.3g} %\n"
    )
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(header + yaml.safe_dump(base, sort_keys=False), encoding="utf-8")
    except OSError as err:
        fail(f"{out}: cannot write: {err}")
    try:
        load_config(out)  # what was written must load as a config
    except ConfigError as err:
        fail(f"{out}: the written config does not validate: {err}")
    png = plot if plot is not None else out.with_suffix(".png")
    try:
        plot_replay(result.replay, png, f"held-out {holdout:.0%} of {logs[0].name}: identified model replayed")
    except OSError as err:
        fail(f"{png}: cannot write: {err}")
    typer.echo(f"wrote {out} and {png}")
