# SPDX-License-Identifier: GPL-3.0-or-later
"""The GIL is released while the library computes: another Python thread keeps running."""
import threading
import time

import numpy as np

import slidemap


def longest_pause_of_a_python_thread(call):
    ticks, stop = [], threading.Event()

    def tick():
        while not stop.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.002)

    t = threading.Thread(target=tick)
    t.start()
    time.sleep(0.05)
    t0 = time.perf_counter()
    call()
    t1 = time.perf_counter()
    stop.set()
    t.join()
    inside = np.array([t0] + [x for x in ticks if t0 < x < t1] + [t1])
    return float(np.diff(inside).max()), t1 - t0


def test_register_releases_the_gil(tunnel_run):
    pause, duration = longest_pause_of_a_python_thread(
        lambda: slidemap.register(tunnel_run.scans[0], tunnel_run.scans[1]))
    assert duration > 0.2
    # Holding the GIL, the ticking thread would stop for the whole call (the bound is loose for a loaded
    # machine; a conversion that holds it for a third of a call shows as a pause of a third).
    assert pause < 0.5 * duration


def test_detect_axis_and_simulate_release_the_gil(tunnel_run):
    pause, duration = longest_pause_of_a_python_thread(lambda: slidemap.simulate("tunnel", path={"scans": 1}))
    assert pause < 0.5 * duration
    pause, duration = longest_pause_of_a_python_thread(
        lambda: [slidemap.detect_axis(tunnel_run.scans[0], "hough") for _ in range(3)])
    assert pause < 0.5 * duration
