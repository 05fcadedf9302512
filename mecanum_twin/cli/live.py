"""``mecanum-twin live`` (the session beside a robot) and ``mecanum-twin live fake-robot`` (a twin run as the
robot): argument parsing and printing only; the work is :mod:`mecanum_twin.live` (docs/live.md). Without the
``live`` extra the command says in one line what to install."""
from __future__ import annotations

import argparse
import signal
import threading
from pathlib import Path

from mecanum_twin.io.errors import (EXIT_INTERRUPTED, EXIT_OK, UsageError, choice_arg, make_out_dir,
    positive_arg, seconds_arg, warn)

_rate = positive_arg("a positive factor on real time")   # --rate


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("live", description="The twin beside a running robot: its topics received over "
                              "Zenoh (or a bag played in real time), the twin kept in step and its prediction "
                              "ahead compared, the robot's leaving the twin detected (docs/live.md).")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--connect", metavar="tcp/HOST:7447", help="the robot's Zenoh endpoint (a zenoh-bridge-ros2dds "
                     "or an rmw_zenoh router listening there)")
    src.add_argument("--bag", metavar="BAG", help="a ROS 2 bag played in real time instead (see --rate)")
    p.add_argument("--topics", metavar="MAP.toml", help="the topic map (docs/logs.md, 'ROS 2 bags'); required")
    p.add_argument("--plant", type=choice_arg(("ideal", "mujoco")), default="ideal", help="the twin's plant")
    p.add_argument("--params", metavar="FILE.toml", help="the twin's parameters ([plant_params], as identify "
                   "writes identified.toml); default Table 1")
    p.add_argument("--scenario", metavar="SCENARIO", help="the scenario the robot runs: the prediction ahead is "
                   "then closed loop with its controller (default: open loop, the last voltages held)")
    p.add_argument("--out", metavar="DIR", help="where session.csv and live.json go; required")
    p.add_argument("--rrd", metavar="FILE", help="write the live view as a Rerun recording")
    p.add_argument("--spawn", action="store_true", help="open a Rerun viewer with the live view")
    p.add_argument("--segment", type=seconds_arg, default=1.0, help="the twin restarts from the measured state "
                   "this often [s] (default 1)")
    p.add_argument("--horizon", type=seconds_arg, default=1.0, help="how far ahead it predicts [s] (default 1)")
    p.add_argument("--false-alarms", type=seconds_arg, default=1.0, metavar="PER_HOUR",
                   help="the detector's false-alarm rate per hour (default 1)")
    p.add_argument("--calibrate", type=seconds_arg, default=5.0, metavar="S", help="the session's first S seconds "
                   "are taken as nominal: the detector's levels are measured on them (default 5)")
    p.add_argument("--noise", metavar="x=SD,y=SD,theta=SD,w=SD", help="the innovations' per-sample standard "
                   "deviations instead of a calibration (w: each wheel's)")
    p.add_argument("--timeout", type=seconds_arg, default=3.0, help="a robot silent this long [s] has stopped "
                   "publishing: the session ends, its files written (default 3)")
    p.add_argument("--wait", type=seconds_arg, default=30.0, help="how long to wait for the first sample [s]")
    p.add_argument("--duration", type=seconds_arg, help="end after this much of the stream [s]")
    p.add_argument("--rate", type=_rate, default=1.0, help="--bag: play this many times faster than real time")
    p.add_argument("--type", dest="types", action="append", default=[], metavar="TOPIC=TYPE",
                   help="a topic's message type where the key names none (the bridge's scheme), e.g. "
                   "/wheel_voltages=std_msgs/msg/Float64MultiArray")
    p.add_argument("--domain", type=int, default=0, help="the ROS domain of rmw_zenoh's keys (default 0)")
    p.set_defaults(func=_cmd_live)
    sub = p.add_subparsers(dest="live_command", metavar="ACTION")
    f = sub.add_parser("fake-robot", help="a twin run as the robot, publishing over Zenoh",
                       description="Run a scenario as the robot (its own parameters, a real robot's sensors and "
                       "rates, faults injected at given times) and publish its topics over Zenoh in the ROS 2 "
                       "layout of a topic map (docs/live.md, 'The fake robot').")
    f.add_argument("--scenario", required=True, metavar="SCENARIO", help="what the robot runs")
    f.add_argument("--topics", required=True, metavar="MAP.toml", help="the topic map it publishes in")
    f.add_argument("--faults", metavar="FILE.toml", help="faults injected ([[fault]] rows)")
    f.add_argument("--params", metavar="FILE.toml", help="the robot's own (hidden) parameters ([plant_params])")
    f.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (its [sensing] too)")
    f.add_argument("--listen", default="tcp/127.0.0.1:7447", metavar="tcp/HOST:PORT",
                   help="the endpoint it listens on (default tcp/127.0.0.1:7447)")
    f.add_argument("--keys", type=choice_arg(("bridge", "rmw_zenoh")), default="bridge",
                   help="the key scheme: zenoh-bridge-ros2dds's (default) or rmw_zenoh's")
    f.add_argument("--domain", type=int, default=0, help="rmw_zenoh's ROS domain (default 0)")
    f.add_argument("--rate", type=_rate, default=1.0, help="run this many times faster than real time")
    f.add_argument("--wait", type=seconds_arg, default=30.0, help="wait this long for a subscriber [s]")
    f.set_defaults(func=_cmd_fake_robot)
    return p


def _noise(text: str | None) -> dict | None:
    if text is None:
        return None
    out = {}
    for item in text.split(","):
        k, _, v = item.partition("=")
        k = k.strip()
        try:
            sd = float(v)
        except ValueError:
            sd = -1.0
        if k not in ("x", "y", "theta", "w") or not sd > 0:
            raise UsageError(f"--noise {item!r}: allowed: x=SD,y=SD,theta=SD,w=SD, each SD > 0")
        out.update({f"w{j}": sd for j in range(1, 5)} if k == "w" else {k: sd})
    missing = [k for k in ("x", "y", "theta", "w1") if k not in out]
    if missing:
        raise UsageError(f"--noise: {missing[0].rstrip('1')} missing; allowed: x=SD,y=SD,theta=SD,w=SD")
    return out


def _types(items) -> dict:
    out = {}
    for item in items:
        topic, _, msgtype = item.partition("=")
        if not topic.startswith("/") or msgtype.count("/") != 2:
            raise UsageError(f"--type {item!r}: allowed: /TOPIC=pkg/msg/Type")
        out[topic] = msgtype
    return out


def _sigint_to_keyboard_interrupt() -> None:
    """Ctrl-C (SIGINT) raises KeyboardInterrupt in the main thread, also where a parent process set it ignored
    (a shell's background job)."""
    signal.signal(signal.SIGINT, signal.default_int_handler)


def _cmd_live(args) -> int:
    from mecanum_twin.live.transport import check_endpoint, open_session, require_zenoh

    if args.topics is None or args.out is None:
        raise UsageError("live: --topics MAP.toml and --out DIR are required (and --connect tcp/HOST:PORT or "
                         "--bag BAG)")
    if args.connect is None and args.bag is None:
        raise UsageError("live: the robot's stream: --connect tcp/HOST:PORT (or --bag BAG to play a bag)")
    if args.connect is not None:
        check_endpoint("--connect", args.connect)
    require_zenoh()
    from mecanum_twin.cli.identify import params_overrides
    from mecanum_twin.live.decode import Decoder
    from mecanum_twin.live.session import Options, Session
    from mecanum_twin.live.source import BagSource, Feed, Store, ZenohSource, expected_types
    from mecanum_twin.logs.bag import read_topic_map
    from mecanum_twin.model.params import Params
    from mecanum_twin.sim.scenario import load_scenario, read_params_file

    tmap = read_topic_map(args.topics)
    for need in ("pose", "joints"):
        if need not in tmap:
            raise UsageError(f"{args.topics}: no [{need}] table; the live twin needs the pose and the wheel joints")
    scenario = load_scenario(args.scenario, params_overrides(args.params)) if args.scenario else None
    if scenario is not None:
        params = scenario.plant_params
    else:
        params = read_params_file(args.params)[1] if args.params else Params()
    out = make_out_dir(Path(args.out))
    if args.rrd:
        from mecanum_twin.io.files import check_writable
        try:
            Path(args.rrd).resolve().parent.mkdir(parents=True, exist_ok=True)
            check_writable(Path(args.rrd))
        except OSError as exc:
            raise UsageError(f"--rrd {args.rrd}: cannot write: {exc.strerror or exc}") from None
    opts = Options(plant=args.plant, params=params, scenario=scenario, segment_s=args.segment,
                   horizon_s=args.horizon, false_alarms_per_hour=args.false_alarms, calibrate_s=args.calibrate,
                   noise=_noise(args.noise), timeout_s=args.timeout, wait_s=args.wait, duration_s=args.duration,
                   domain=args.domain)
    view = None
    decoder = Decoder(expected_types(tmap, _types(args.types)))
    feed, zs, source = Feed(), None, None
    _sigint_to_keyboard_interrupt()
    store = Store(decoder.expected)
    session = Session(tmap, str(args.topics), decoder, feed, store, opts, name=args.bag or args.connect)
    session.warm_s = session.warm()
    try:
        if args.bag:
            source = BagSource(args.bag, decoder, feed, rate=args.rate)
            done, schemes = source.done, {}
        else:
            zs = open_session(connect=args.connect)
            source = ZenohSource(zs, decoder, feed, args.domain)
            done, schemes = None, source.schemes
        if args.rrd or args.spawn:
            from mecanum_twin.live.view import LiveView
            view = LiveView(args.rrd, args.spawn)
        session.attach(zsession=zs, view=view, source_done=done, schemes=schemes)
        print(f"live: receiving {', '.join(decoder.expected)} from {args.bag or args.connect}; Ctrl-C ends the "
              "session", flush=True)
        ended = session.run()
        if source is not None:
            source.close()
        doc = session.finish(out)
        session.close()
    finally:
        if zs is not None:
            zs.close()
    s = doc["samples"]
    print(f"live: {ended}: {s['decoded']} samples ({s['lost']} lost, {s['wrong_type']} of a wrong type, "
          f"{s['malformed']} malformed), {len(doc['detections'])} detection(s); wrote {out / 'live.json'}"
          + (f" and {out / 'session.csv'}" if doc["session_log"] else ""))
    return EXIT_INTERRUPTED if ended == "interrupted" else EXIT_OK


def _cmd_fake_robot(args) -> int:
    from mecanum_twin.live.transport import check_endpoint, open_session, require_zenoh

    check_endpoint("--listen", args.listen)
    require_zenoh()
    from mecanum_twin.cli.identify import params_overrides
    from mecanum_twin.live.robot import publish, robot_log
    from mecanum_twin.logs.bag import read_topic_map

    tmap = read_topic_map(args.topics)
    log, faults = robot_log(args.scenario, params_overrides(args.params) + list(args.overrides), args.faults)
    zs = open_session(listen=args.listen)
    stop = threading.Event()
    _sigint_to_keyboard_interrupt()
    print(f"fake-robot: {len(log.t)} rows over {log.t[-1]:.3f} s, faults: "
          f"{'; '.join(f.describe() for f in faults) or 'none'}; publishing on {args.listen} ({args.keys} keys)",
          flush=True)
    try:
        res = publish(zs, log, tmap, str(args.topics), scheme=args.keys, domain=args.domain, rate=args.rate,
                      wait_s=args.wait, stop=stop.is_set, on_start=lambda subscribed: print(
                          "fake-robot: " + ("a subscriber of every topic: streaming" if subscribed else
                                            f"no subscriber after {args.wait:g} s: streaming anyway"), flush=True))
    except KeyboardInterrupt:
        warn("fake-robot: interrupted")
        return EXIT_INTERRUPTED
    finally:
        zs.close()
    print(f"fake-robot: published {res['samples']} samples ({res['rows']} rows, {res['late_rows']} late)")
    return EXIT_OK
