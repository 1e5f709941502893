"""./quad plot RUN_DIR: re-draw a run's plots from its MCAP bag."""
import sys
from pathlib import Path

from .flight_log import FlightLog


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: ./quad plot RUN_DIR", file=sys.stderr)
        return 2
    run = Path(argv[0])
    bag = run / "flight.mcap" if run.is_dir() else run
    if not bag.exists():
        print(f"no bag at {bag}", file=sys.stderr)
        return 1
    log = FlightLog.from_bag(bag)
    files = log.plot(bag.parent)
    m = log.metrics()
    print(f"{len(log.truth)} truth samples, RMSE over the whole run {m['rmse_m']}")
    print("\n".join(files))
    return 0


if __name__ == "__main__":
    sys.exit(main())
