"""Replays a bus log with `python -m can.player` onto a python-can `virtual` bus and prints the frames that
arrive there as candump -L lines (stdout), for `python -m cantools decode`.

The virtual bus lives inside one process, so the player runs here (runpy, as `python -m can.player` would)
with a listener on the same virtual channel. Usage: python replay_to_candump.py LOGFILE
"""
from __future__ import annotations

import contextlib
import runpy
import sys

import can

CHANNEL = "replay"


def main(log_file: str) -> int:
    listener = can.Bus(interface="virtual", channel=CHANNEL)
    argv = sys.argv
    sys.argv = ["can.player", "-i", "virtual", "-c", CHANNEL, "--ignore-timestamps", "-g", "0", log_file]
    try:
        with contextlib.redirect_stdout(sys.stderr):     # the player's banner is not a frame
            runpy.run_module("can.player", run_name="__main__")
    finally:
        sys.argv = argv
    writer = can.io.CanutilsLogWriter(sys.stdout, channel="vcan0")
    while (message := listener.recv(timeout=0)) is not None:
        writer.on_message_received(message)
    listener.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1]))
