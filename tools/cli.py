"""The ``lta`` command: one entry point, one subcommand per job.

User errors (a bad vehicle file, an impossible trim, a bad scenario) are printed as one line
on stderr with exit status 2; ``-v`` raises the logging level.
"""

from __future__ import annotations

import logging
import sys

from firmware.can.database import CanDatabaseError
from firmware.can.transport import TransportError
from firmware.parameters import ParameterError
from groundstation import cli as gs_cli
from groundstation.vehicle import GroundStationError
from plant_sim.errors import PlantError
from tools.cli_args import OneLineParser, UsageError
from tools.design import (
    compare_designs,
    design_cli,
    force_ratio_report,
    paper,
    prediction_model,
    sensitivity,
    split_tuning_search,
    trim_report,
)
from tools.design.control_design import DesignError
from tools.experiments import bench, campaign, campaign_compare, soak, turbulence
from tools.experiments import fault_table as faults
from tools.rig import bus_load, demo, hil, open_loop, replay
from tools.rig.can_hub import HubError

USER_ERRORS = (
    PlantError,
    CanDatabaseError,
    TransportError,
    ParameterError,
    HubError,
    DesignError,
    GroundStationError,
    UsageError,
)


class _Hil:
    add_parser = staticmethod(hil.add_parsers)


SUBCOMMANDS = (
    trim_report,
    force_ratio_report,
    design_cli,
    prediction_model,
    paper,
    open_loop,
    _Hil,
    gs_cli,
    replay,
    bus_load,
    bench,
    campaign,
    campaign_compare,
    faults,
    soak,
    turbulence,
    sensitivity,
    compare_designs,
    split_tuning_search,
    demo,
)


def build_parser() -> OneLineParser:
    parser = OneLineParser(prog="lta", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    for module in SUBCOMMANDS:
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * args.verbose
    logging.basicConfig(
        level=max(level, logging.DEBUG), format="%(levelname)s %(name)s: %(message)s"
    )
    try:
        return int(args.func(args) or 0)
    except USER_ERRORS as exc:
        sys.stderr.write(f"lta {args.command}: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"lta {args.command}: interrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
