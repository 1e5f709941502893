"""./quad plot RUN_DIR: re-draw a run's plots from its MCAP bag."""
import sys

from .flight_log import FlightLog


def _main(argv) -> int:
    from .cli.args import Parser
    from .cli.bag import resolve_bag

    p = Parser(prog="./quad plot", description=__doc__)
    p.add_argument("run", metavar="RUN_DIR", help="a run folder (its flight.mcap) or an .mcap file")
    a = p.parse_args(argv)
    bag = resolve_bag("RUN_DIR", a.run)
    log = FlightLog.from_bag(bag)
    files = log.plot(bag.parent)
    m = log.metrics()
    print(f"{len(log.truth)} truth samples, RMSE over the whole run {m['rmse_m']}")
    print("\n".join(files))
    return 0


def main(argv=None) -> int:
    from .cli.args import run_main

    return run_main("./quad plot", _main, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
