"""`acrobot-hil analyze LOG.mcap [--out DIR] [--json]`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from acrobot_hil.cli.errors import fail


def analyze(
    log: Annotated[Path, typer.Argument(help="MCAP log of a run or simulation.")],
    out: Annotated[
        Path | None, typer.Option("--out", help="Output folder (default: LOG without .mcap + '.analysis').")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the JSON summary to stdout.")] = False,
    f_sep: Annotated[
        float | None, typer.Option("--f-sep", help="Separation frequency (Hz); default 3 × pendulum frequency.")
    ] = None,
    window: Annotated[float | None, typer.Option("--window", help="Sliding-window length (s).")] = None,
    no_plots: Annotated[bool, typer.Option("--no-plots", help="Skip the PNG plots.")] = False,
) -> None:
    """Kapitza analysis (paper section III): spectra, fast/slow split, effective potential, assumption check."""
    # Imports here keep `acrobot-hil --help` fast (numpy/scipy/matplotlib are heavy).
    from acrobot_hil.analysis.analyze import AnalysisOptions, analyze_log, dumps
    from acrobot_hil.analysis.data import AnalysisError
    from acrobot_hil.recorder.reader import LogError

    for name, value in (("--f-sep", f_sep), ("--window", window)):
        if value is not None and not value > 0:
            fail(f"{name} must be positive, got {value}")
    out_dir = out if out is not None else log.with_name(log.stem + ".analysis")
    opts = AnalysisOptions(f_sep=f_sep, window_s=window, plots=not no_plots)
    try:
        summary = analyze_log(log, out_dir, opts)
    except (LogError, AnalysisError) as err:
        fail(str(err))
    except (OSError, ValueError, MemoryError, RecursionError) as err:
        fail(f"{log}: analysis failed: {type(err).__name__}: {err}")
    if as_json:
        typer.echo(dumps(summary))
    else:
        typer.echo(summary["kapitza"]["verdict"])
        typer.echo(f"report: {out_dir / 'report.md'}")
