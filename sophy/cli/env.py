"""``sophy env describe``: the observation features and the reward table of a track."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table

from sophy.cli.args import Parser
from sophy.env.features import FeatureSpec
from sophy.env.rewards import COMPONENTS, load_reward
from sophy.sim.car import get_car
from sophy.sim.track_io import get_track


def run(argv: list[str]) -> int:
    parser = Parser(prog="sophy env")
    sub = parser.add_subparsers(dest="action", required=True)
    describe = sub.add_parser("describe", help="list the observation features and reward components")
    describe.add_argument("--track", default="maggiore", help="track whose car and reward table to show")
    describe.add_argument("--reward", default=None, help="reward table (default: the track's)")
    args = parser.parse_args(argv)
    track = get_track(args.track)
    car = get_car(track.default_car)
    reward = load_reward(args.reward or track.default_reward)
    spec = FeatureSpec.default(car=car)
    console = Console(width=max(120, Console().width))
    table = Table(title=f"sophy/Race-v0 observation: {spec.size} float32, standardised from each range "
                        f"(uniform: mean 0, std 1), clipped to +-5; car {car.name}")
    for col in ("feature", "slice", "size", "range", "unit", "description"):
        table.add_column(col)
    for row in spec.table():
        table.add_row(row["name"], row["slice"], str(row["size"]), f"[{row['lo']:g}, {row['hi']:g}]",
                      row["unit"], row["description"])
    console.print(table)
    rt = Table(title=f"reward table {reward.name!r} (passing window {reward.behind_m:g} m behind, {reward.ahead_m:g} m ahead)")
    rt.add_column("component")
    rt.add_column("weight")
    for name in COMPONENTS:
        rt.add_row(name, f"{getattr(reward.weights, name):g}")
    console.print(rt)
    masks = reward.masks if reward.masks is not None else track.masks
    for kind, names in (masks or {}).items():
        console.print(f"mask {kind}: {', '.join(names)}")
    return 0
