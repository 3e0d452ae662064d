"""Screenshot of `oitrack view` on an .rrd: rerun's viewer, headless, on software Vulkan.

``python scripts/screenshot_view.py RUN.rrd OUT.png [--time S] [--size WxH]``. Called by
scripts/screenshot_view.sh (which makes the demo's .rrd and installs the packages); it needs a
Vulkan driver (on Debian 12 without a GPU: mesa-vulkan-drivers, Mesa's lavapipe) but no X server.

It spawns ``rerun --headless`` on a free port, opens a layout (a blueprint: the 3D scene large,
both camera images zoomed on the markers, the position along the rail and the batch NIS), then the
recording, puts the time cursor at ``--time`` on the ``device`` timeline, paused, waits for the
viewer to draw and saves its screenshot. The layout is this script's; ``rerun RUN.rrd`` alone
shows rerun's default layout of the same entities.
"""
from __future__ import annotations

import argparse
import os
import socket
import sys
import tempfile
import time

import rerun as rr
import rerun.blueprint as rrb

APP_ID = "oitrack_replay"  # the application id of a post-hoc `oitrack view`
ZOOM = rrb.VisualBounds2D(x_range=[300, 720], y_range=[230, 540])  # the demo's markers, in pixels


def blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="world: cameras, tool, trail"),
            rrb.Vertical(
                rrb.Horizontal(
                    rrb.Spatial2DView(origin="world/cameras/0/image", name="camera 0 (zoomed)", visual_bounds=ZOOM),
                    rrb.Spatial2DView(origin="world/cameras/1/image", name="camera 1 (zoomed)", visual_bounds=ZOOM)),
                rrb.TimeSeriesView(origin="plots/position/y", name="plots/position/y (m), along the rail"),
                rrb.TimeSeriesView(origin="plots/nis", name="plots/nis: batch NIS, 95 % band, test"),
                row_shares=[2, 1, 1]),
            column_shares=[3, 2]),
        rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd")
    ap.add_argument("png")
    ap.add_argument("--time", type=float, default=12.0, help="device time of the shot, s (default 12)")
    ap.add_argument("--size", default="1600x1000", help="viewer size in points (default 1600x1000)")
    ap.add_argument("--settle", type=float, default=10.0,
                    help="seconds to let the viewer load and draw before the shot (default 10)")
    args = ap.parse_args(argv)
    rrd, png = os.path.abspath(args.rrd), os.path.abspath(args.png)
    with tempfile.TemporaryDirectory() as tmp:
        rbl = os.path.join(tmp, "layout.rbl")
        blueprint().save(APP_ID, rbl)
        viewer = rr.Viewer.spawn(headless=True, port=free_port(), hide_welcome_screen=True,
                                 extra_args=["--window-size", args.size, "--renderer", "vulkan"])
        try:
            viewer.open(rbl, navigate=False)
            store = viewer.open(rrd).store_ids[0]
            viewer.set_time("device", duration=args.time, play_state="paused", recording=store)
            time.sleep(args.settle)  # chunks load on demand; the start-up notifications fade
            viewer.save_screenshot(png)
        finally:
            viewer.quit()
    print(f"wrote {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
