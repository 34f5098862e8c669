"""Watching a run while it flies: its series streamed to a rerun viewer, decimated.

``LiveStream`` hangs on the step loop's progress hook (``simulate(..., live=...)``), which
only notes how many rows are final.  A sender thread, every ``flush_s`` of wall time, takes
the rows written since its last send, keeps one every ``1 / rate_hz`` s of simulated time,
and sends them with ``send_columns`` (one call per entity), under the entity paths, names
and colours of the recording (writer.py) and with its default blueprint.  The thread is
what keeps the stream off the run's time: the compiled loop releases the GIL while it
steps, so on a machine with a second core the sends (one ``send_columns`` an entity)
overlap the physics; with the Python loop they take turns with it for the GIL.  Nothing
is logged per step; the ``.rrd`` written after the run is the writer's, lossless, and does
not depend on this.

Sinks: ``connect`` (a gRPC URL of a running viewer or proxy, ``rerun+http://host:port/proxy``),
``spawn`` (start a native viewer: needs a display), or ``serve`` (a gRPC server in this
process plus rerun's web viewer over HTTP, for machines without a display).
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
import uuid
from dataclasses import dataclass
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any
from urllib.parse import quote

import numpy as np

from mambo_sim.errors import RecordingError
from mambo_sim.recording.entities import APP_ID, UDE_GROUPS

if TYPE_CHECKING:  # annotations only
    from mambo_sim.scenario.spec import Scenario

DEFAULT_RATE_HZ = 100.0  # rows per simulated second sent to the viewer
FLUSH_S = 0.25  # wall time between sends, from the sender thread (4 viewer updates a second)
#: Wall time before the first send of rows.  The static parts (blueprint, series names and
#: colours, scene: the costliest send) go at once, while the loop flies; rows from the
#: first FIRST_SEND_S go next, so that a run shorter than FLUSH_S (the compiled 25 s flight
#: is) does not leave everything to the send after its last step (docs/performance.md,
#: "Live view").
FIRST_SEND_S = 0.05
DEFAULT_GRPC_PORT = 9876
DEFAULT_WEB_PORT = 9090
#: Series the loop does not know while it runs (the true disturbance is computed after it).
NOT_LIVE = tuple(f"/disturbance/{loop}" for loop, _, _ in UDE_GROUPS)


@dataclass(frozen=True)
class Served:
    """Where ``serve`` listens."""

    grpc_url: str  # rerun+http://127.0.0.1:PORT/proxy
    web_url: str  # the web viewer, connected to grpc_url


def has_display() -> bool:
    """A native viewer can open a window here (Linux needs X11 or Wayland)."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


class LiveStream:
    """A live view of one run; pass it to ``simulate(..., live=stream)``, then ``close()``."""

    def __init__(
        self,
        scenario: Scenario,
        controller: str,
        *,
        connect: str | None = None,
        spawn: bool = False,
        serve: bool = False,
        grpc_port: int = DEFAULT_GRPC_PORT,
        web_port: int = DEFAULT_WEB_PORT,
        rate_hz: float = DEFAULT_RATE_HZ,
        flush_s: float = FLUSH_S,
    ) -> None:
        import rerun as rr

        if sum((connect is not None, spawn, serve)) != 1:
            raise ValueError("exactly one of connect, spawn, serve")
        if not rate_hz > 0:
            raise RecordingError(f"--live-rate: expected a rate > 0 Hz, got {rate_hz}")
        self.scenario = scenario
        self.controller = controller
        self.rate_hz = rate_hz
        self.flush_s = flush_s
        self.served: Served | None = None
        self.rows_sent = 0
        self.sends = 0
        self.send_time_s = 0.0  # wall time spent in sending (the cost to the run)
        self._rec = rr.RecordingStream(APP_ID, recording_id=str(uuid.uuid4()))
        try:  # the blueprint follows in attach(), when the controller's signals are known
            if connect is not None:
                self._rec.connect_grpc(connect)
            elif spawn:
                self._rec.spawn()
            else:
                url = self._rec.serve_grpc(grpc_port=grpc_port)
                rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=url)
                self.served = Served(url, f"http://127.0.0.1:{web_port}/?url={quote(url, safe='')}")
        except RecordingError:
            raise
        except Exception as exc:  # rerun raises RuntimeError and others (port in use, ...)
            raise RecordingError(f"live viewer: {exc}") from None
        self._rec.send_recording_name(f"{scenario.name}: {controller} (live)")
        self._attached: SimpleNamespace | None = None
        self._next = 0  # next row to send
        self._done = 0  # rows the loop has finished (the hook's latest count)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None

    # --- the loop side -----------------------------------------------------------------------

    def attach(self, buf, refs, plant, dt: float, progress=None):
        """The progress callback for the loop: calls ``progress`` and sends what is new.

        ``buf`` is the loop's row buffer (``packed`` rows, ``COLUMNS`` slices); rows below
        the ``done`` count a progress call reports are final.
        """
        from mambo_sim.recording.blueprint import blueprint
        from mambo_sim.run.trace import NamedArrays

        self._attached = SimpleNamespace(
            buf=buf,
            refs=refs,
            h_F=plant.constants.h_F,
            dt=dt,
            stride=max(1, round(1.0 / (self.rate_hz * dt))),
        )
        # The recording's blueprint for a run whose controller declares these signals.
        sig = NamedArrays({k: np.zeros(0) for k in buf.units}, buf.units)
        run = SimpleNamespace(trace=SimpleNamespace(command=SimpleNamespace(signals=sig)))
        layout = blueprint([run], [""])
        self._done = 0
        self._stop.clear()
        self._thread = threading.Thread(
            target=self._sender, args=(layout,), name="mambo-sim-live", daemon=True
        )
        self._thread.start()

        def hook(done: int, total: int) -> None:
            if progress is not None:
                progress(done, total)
            self._done = done  # one int store: the loop never waits for the viewer

        return hook

    def _sender(self, layout) -> None:
        """The sender thread: the blueprint and the static parts, the rows of the first
        ``FIRST_SEND_S``, then what is new every ``flush_s``."""
        try:
            t0 = time.perf_counter()
            self._rec.send_blueprint(layout, make_active=True, make_default=True)
            self._send_static()
            self.send_time_s += time.perf_counter() - t0
            wait = min(FIRST_SEND_S, self.flush_s)
            while not self._stop.wait(wait):
                self.send(self._done)
                wait = self.flush_s
        except Exception as exc:  # kept for finish(): a viewer gone must not kill the run
            self._error = exc

    def _stop_sender(self) -> None:
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None

    def send(self, done: int) -> None:
        """Send rows ``[next, done)`` (decimated) of the attached buffer."""
        a = self._attached
        if a is None or done <= self._next:
            return
        t0 = time.perf_counter()
        start = self._next + (-self._next) % a.stride  # keep the rows on the stride grid
        idx = np.arange(start, done, a.stride)
        self._next = done
        if len(idx):
            self._send_rows(idx)
        self.send_time_s += time.perf_counter() - t0

    def _send_static(self) -> None:
        """Each series' names and colours, and the scene, once (before any row)."""
        from mambo_sim.recording.writer import (
            bound_groups,
            send_scalar_rows,
            series_style,
            time_column,
            write_live_scene,
        )

        rec = self._rec
        for g in self._groups(np.zeros(0, dtype=np.int64))[0]:
            rec.log(g.entity, series_style(g), static=True)  # as the recording draws them
        # the +-bound lines over the whole flight, as the recording has them
        for g in bound_groups(self.scenario, float(self.scenario.duration_s)):
            rec.log(g.entity, series_style(g), static=True)
            send_scalar_rows(rec, g.entity, g.values, time_column(g.t))
        write_live_scene(rec, self.scenario)

    def _groups(self, idx: np.ndarray) -> tuple[list, Any, np.ndarray]:
        """The recording's scalar groups of rows ``idx`` (those live), their time column and
        the rows' qpos."""
        from controllers.base import Reference, State
        from mambo_sim.recording.writer import RUN_COLORS, scalar_groups, time_column
        from mambo_sim.run.trace import command_arrays

        a = self._attached
        assert a is not None  # attach() came first
        cols = a.buf.COLUMNS
        rows = a.buf.packed[idx]
        part = {k: rows[:, c] for k, c in cols.items()}
        thrust = part["thrust"]
        sat = part["sat"][:, 0].astype(np.int64)
        ref = np.array([a.refs[i] for i in idx], dtype=float).reshape(
            len(idx), len(Reference._fields)
        )
        zero = np.zeros(len(idx))
        trace = SimpleNamespace(
            t=idx * a.dt,
            state=State(*part["state"].T),
            command=command_arrays(part["command"].T, part["signals"].T, a.buf.units),
            reference=Reference(*ref.T),
            rotor_speed_radps=np.sqrt(np.maximum(thrust, 0) / a.h_F),
            saturated=((sat[:, None] >> np.arange(4)) & 1).astype(bool),
            disturbance=SimpleNamespace(phi=zero, theta=zero, psi=zero, x=zero, y=zero, z=zero),
        )
        groups = [
            g
            for g in scalar_groups(SimpleNamespace(trace=trace), "", RUN_COLORS[0], "")
            if g.entity not in NOT_LIVE
        ]
        return groups, time_column(trace.t), part["qpos"]

    def _send_rows(self, idx: np.ndarray) -> None:
        import rerun as rr

        from mambo_sim.plant.frames import quat_wxyz_to_xyzw
        from mambo_sim.recording.writer import send_scalar_rows

        groups, time_col, q = self._groups(idx)
        rec = self._rec
        for g in groups:
            send_scalar_rows(rec, g.entity, g.values, time_col)
        rec.send_columns(
            "/world/vehicle",
            indexes=[time_col],
            columns=rr.Transform3D.columns(
                translation=q[:, :3], quaternion=quat_wxyz_to_xyzw(q[:, 3:7])
            ),
        )
        self.rows_sent += len(idx)
        self.sends += 1

    # --- after the run -----------------------------------------------------------------------

    @property
    def error(self) -> str | None:
        """Why streaming stopped early (a send raised), or None."""
        return None if self._error is None else f"live viewer: {self._error}"

    def finish(self, done: int) -> None:
        """Send what is left of the run (``done`` rows were written).  A send that failed
        (in the sender thread or here) does not fail the run, whose Result and recording
        do not depend on the viewer: ``error`` then says what went wrong."""
        self._stop_sender()
        if self._error is None:
            try:
                self.send(done)
            except Exception as exc:
                self._error = exc
        self._attached = None
        with contextlib.suppress(Exception):
            self._rec.flush(timeout_sec=5.0)

    def close(self) -> None:
        self._stop_sender()  # a run that raised never reached finish()
        with contextlib.suppress(Exception):
            self._rec.flush(timeout_sec=5.0)
        with contextlib.suppress(Exception):
            self._rec.disconnect()
