"""``orchardnav route rows``: a drivable route from a block's surveyed row ends.

Attaches to the ``route`` command group of :mod:`orchardnav.cli_field`. Heavy imports
happen inside the command. Bad input is one ``error:`` line and exit code 2.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

_OUT = (
    "Output prefix: PREFIX.csv (route), PREFIX.geojson (with a datum), PREFIX.png, "
    "PREFIX.segments.csv (segment -> row id / turn), PREFIX.report.txt."
)


def register(app: typer.Typer) -> None:
    """Add ``route rows`` to the ``route`` group (the app argument is not used: the group
    is ``cli_field.route_app``)."""
    try:
        from orchardnav.cli_field import _prefix, route_app
    except ImportError:  # field tools not built
        return

    @route_app.command("rows")
    def route_rows(
        rows_csv: Annotated[
            Path,
            typer.Argument(
                help="ROWS.csv: one line per row (id, start and end as lat/lon or x/y), or "
                "one line per point (id, x, y / lat, lon; more than 2 points: a spline).",
                show_default=False,
            ),
        ],
        out: Annotated[Path, typer.Option("--out", help=_OUT, show_default=False)],
        order: Annotated[
            str,
            typer.Option("--order", help="serpentine, skip-N or custom:ID,ID,... (row ids)."),
        ] = "serpentine",
        turn: Annotated[
            str,
            typer.Option(
                "--turn", help="auto, omega, bulb, pivot or three-point (docs/routes.md)."
            ),
        ] = "auto",
        r_min: Annotated[float, typer.Option("--r-min", help="Minimum turning radius [m].")] = 2.5,
        boundary: Annotated[
            Path | None,
            typer.Option(
                "--headland-boundary",
                help="GeoJSON polygon (fence, ditch) every turn must stay inside.",
                show_default=False,
            ),
        ] = None,
        clearance: Annotated[
            float,
            typer.Option("--clearance", help="Smallest distance of a turn to the boundary [m]."),
        ] = 0.5,
        extension: Annotated[
            float,
            typer.Option(
                "--extension", help="Straight beyond the deeper row end before a turn [m]."
            ),
        ] = 0.0,
        lead_in: Annotated[
            float, typer.Option("--lead-in", help="Straight before the first row [m].")
        ] = 5.0,
        lead_out: Annotated[
            float, typer.Option("--lead-out", help="Straight after the last row [m].")
        ] = 5.0,
        crs: Annotated[
            str | None,
            typer.Option(
                "--crs",
                help="x/y are in this projected CRS (e.g. EPSG:32632; needs pyproj, extra 'crs').",
                show_default=False,
            ),
        ] = None,
        ds: Annotated[float, typer.Option("--ds", help="Sample spacing [m].")] = 0.05,
        strict: Annotated[
            bool,
            typer.Option(
                "--strict", help="A turn that does not fit is an error (exit 2, no files)."
            ),
        ] = False,
    ) -> None:
        """Route through a real block: rows from their ends, row order, turn types, geofence."""

        def run() -> None:
            from orchardnav.errors import UserError
            from orchardnav.io.route_io import write_route_csv, write_route_geojson
            from orchardnav.io.rows_io import (
                read_boundary,
                read_rows,
                write_segments_csv,
            )
            from orchardnav.paths.block import block_route
            from orchardnav.report.console import echo_wrapped, width, wrote
            from orchardnav.report.routes import plot_block_route

            rows, datum = read_rows(rows_csv, crs=crs)
            poly = None if boundary is None else read_boundary(boundary, datum, crs)
            br = block_route(
                rows,
                order=order,
                turn=turn,
                r_min=r_min,
                boundary=poly,
                clearance=clearance,
                headland=extension,
                lead_in=lead_in,
                lead_out=lead_out,
                ds=ds,
            )
            report = br.report_text(width())
            typer.echo(report)
            bad = br.misfits
            if bad and strict:
                t = bad[0]
                raise UserError(
                    f"turn {t.index} (row {t.from_row} -> row {t.to_row}, {t.side} headland): "
                    f"{t.chosen.type} does not fit: {t.chosen.reason} "
                    f"({len(bad)} turn(s) do not fit; no files written)"
                )
            prefix = _prefix(out)

            def named(suffix: str) -> Path:
                return prefix.with_name(prefix.name + suffix)

            files = [write_route_csv(br.path, named(".csv"), datum)]
            if datum is not None:
                props = {
                    "r_min_m": r_min,
                    "turns": [t.chosen.type for t in br.turns],
                    "rows": [r.id for r in br.rows],
                }
                files.append(write_route_geojson(br.path, named(".geojson"), datum, props))
            title = (
                f"{len(br.rows)} rows, {order}, --turn {turn}: {br.path.length:.1f} m, "
                f"{len(br.turns)} turns"
            )
            files.append(plot_block_route(br, named(".png"), title))
            files.append(write_segments_csv(br, named(".segments.csv")))
            rep = named(".report.txt")
            rep.write_text(br.report_text() + "\n", encoding="utf-8")
            files.append(rep)
            if bad:
                echo_wrapped(
                    f"warning: {len(bad)} turn(s) do not fit (first: turn {bad[0].index}); "
                    "use --strict to make this an error",
                    err=True,
                )
            wrote(files)

        run()


__all__ = ["register"]
