"""``mecanum-twin robot URDF``: argument parsing and printing only; the work is :mod:`mecanum_twin.robot.urdf`
(docs/robot.md). A file that is not a URDF of a four-wheel base is one line, exit 2, nothing written."""
from __future__ import annotations

import argparse
from pathlib import Path

from mecanum_twin.io.errors import EXIT_OK, UsageError, choice_arg


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("robot",
                              description="Read a four-Mecanum base's URDF (xacro expanded) with MuJoCo's URDF "
                              "parser and write the [params] it determines (wheel radius, l_1, l_2, the chassis' "
                              "and wheels' masses and inertias; every value it could not read named with the "
                              "default taken) and a topic-map skeleton with its wheel joints (docs/robot.md).")
    p.add_argument("urdf", metavar="URDF", help="the robot's description (a .urdf file)")
    p.add_argument("--out", default="robot.toml", metavar="FILE.toml",
                   help="the parameters file to write (default ./robot.toml)")
    p.add_argument("--topics-out", default=None, metavar="MAP.toml",
                   help="the topic-map skeleton to write (default: beside --out, named <stem>_topics.toml)")
    p.add_argument("--table", type=choice_arg(("params", "plant_params")), default="params",
                   help="the table's name: params (a scenario's, default) or plant_params (a --params file's)")
    p.set_defaults(func=_cmd_robot)
    return p


def _cmd_robot(args) -> int:
    from mecanum_twin.io.files import atomic_write, check_writable
    from mecanum_twin.logs.bag import topic_map_skeleton
    from mecanum_twin.robot.urdf import WHEELS, read_urdf, topic_map_fields, write_robot

    desc = read_urdf(args.urdf)           # a bad file refused before anything is made
    out = Path(args.out)
    topics = Path(args.topics_out) if args.topics_out else out.with_name(f"{out.stem}_topics.toml")
    for path, option in ((out, "--out"), (topics, "--topics-out")):
        try:
            path.resolve().parent.mkdir(parents=True, exist_ok=True)
            check_writable(path)
        except OSError as exc:
            raise UsageError(f"{option} {path}: cannot write: {exc.strerror or exc}") from None
    write_robot(desc, out, args.table)
    atomic_write(topics, topic_map_skeleton(**topic_map_fields(desc)))
    print(f"{desc.source}: robot {desc.name!r}, base link {desc.base!r}; wheels as eq. (4)'s rows:")
    for k, w in enumerate(desc.wheels):
        print(f"  {k + 1} {WHEELS[k]:<11} {w.joint}  sign {w.sign:+d}")
    for k, v in desc.params.items():
        print(f"  {k:<4} = {v:.6g}  {desc.read.get(k) or 'not read: default'}")
    for k, why in desc.defaults.items():
        print(f"  not read: {k}: {why}")
    for n in desc.notes:
        print(f"  note: {n}")
    print(f"wrote {out} ([{args.table}]) and {topics} (a topic-map skeleton: fill in the topics)")
    return EXIT_OK
