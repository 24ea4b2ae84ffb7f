"""Where the logger's rerun data goes: the `.rrd` file of the run (or of each mission of a
series), and with `logger.serve` also rerun's gRPC server and its web viewer, both bound to
127.0.0.1 and both from the pinned rerun-sdk.

The gRPC server belongs to a host recording that lives as long as the logger; each recording
written (the run's, or one per mission) tees to its file and, as a client, to that server, so
a viewer connected once sees every mission. The web viewer is the wheel's own `rerun`
executable (`--serve-web --bind 127.0.0.1`: the Python `rr.serve_web_viewer` and
`rr.serve_grpc` bind 0.0.0.0), started as a child that dies with the logger."""

import ctypes
import os
import re
import signal
import socket
import subprocess
import sys
import urllib.parse

import rerun as rr
import rerun_cli

from blueprint import blueprint

FILE_NAME = "recording.rrd"
ADDRESS = "127.0.0.1"


def first_free(path: str) -> str:
    """`path`, or `NAME.N.rrd` beside it when a restarted logger finds its predecessor's
    file (which it keeps)."""
    base, ext = os.path.splitext(path)
    n = 1
    while os.path.exists(path) and os.path.getsize(path) > 0:
        path = f"{base}.{n}{ext}"
        n += 1
    return path


def mission_file(user_index: int, user_id: str) -> str:
    """`mission-<user index, 3 digits>-<user id>.rrd`, the user id with anything but
    letters, digits, `.`, `_` and `-` replaced by `_` (the recorder's `.mcap` is named
    alike)."""
    user = re.sub(r"[^A-Za-z0-9._-]", "_", user_id) or "_"
    return f"mission-{user_index:03d}-{user}.rrd"


def _port_free(port: int) -> str | None:
    """None when `port` can be bound on ADDRESS, else why not."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((ADDRESS, port))
        except OSError as e:
            return e.strerror or str(e)
    return None


def _die_with_parent():
    """In the child before exec: SIGTERM when the logger dies (PR_SET_PDEATHSIG)."""
    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)


class Live:
    """rerun's gRPC server (on a host recording) and the web viewer child."""

    def __init__(self, grpc_port: int, web_port: int):
        for key, port in (("logger.grpc_port", grpc_port), ("logger.web_port", web_port)):
            why = _port_free(port)
            if why:
                raise SystemExit(
                    f"error: {key} = {port}: {ADDRESS}:{port} cannot be bound ({why}); another "
                    f"viewer or run serves there: choose another port (--set {key}=N)"
                )
        self.host = rr.RecordingStream("mpl", recording_id="mpl-live")
        rr.set_sinks(rr.GrpcServerSink(ADDRESS, grpc_port), recording=self.host)
        self.grpc_url = f"rerun+http://{ADDRESS}:{grpc_port}/proxy"
        self.web_url = f"http://{ADDRESS}:{web_port}/?url={urllib.parse.quote(self.grpc_url, safe='')}"
        viewer = os.path.join(os.path.dirname(rerun_cli.__file__), "rerun")
        self.viewer = subprocess.Popen(
            [viewer, "--serve-web", "--bind", ADDRESS, "--web-viewer-port", str(web_port), self.grpc_url],
            stdin=subprocess.DEVNULL,
            # Its own process group: the launcher's stop signal is the logger's to handle.
            start_new_session=True,
            preexec_fn=_die_with_parent,
        )

    def check(self):
        """Raises when the web viewer exited (its reason is in the logger's log above)."""
        code = self.viewer.poll()
        if code is not None:
            raise SystemExit(f"error: rerun's web viewer exited with code {code}; see its lines above")

    def announce(self):
        """The line the launcher shows (`logger: serving ...`)."""
        print(f"logger: serving the web viewer {self.web_url} (gRPC {self.grpc_url})", file=sys.stderr, flush=True)

    def close(self):
        self.viewer.terminate()
        try:
            self.viewer.wait(timeout=3)
        except subprocess.TimeoutExpired:
            self.viewer.kill()
        rr.disconnect(recording=self.host)


class Recordings:
    """The rerun recording being written: the run's, or one per mission of a series."""

    def __init__(self, run_dir: str, run_id: str, live: Live | None):
        self.run_dir, self.run_id, self.live = run_dir, run_id, live
        self.current = None
        self.path = None
        self.files: list = []

    def open(self, path: str, recording_id: str):
        """Finishes the current recording and starts writing `path`; returns the stream."""
        self.close()
        # Fail (before ready, for the run's file) when the file cannot be created.
        try:
            with open(path, "wb"):
                pass
        except OSError as e:
            raise SystemExit(f"error: cannot create the recording {path}: {e}") from None
        rec = rr.RecordingStream("mpl", recording_id=recording_id)
        sinks = [rr.FileSink(path)]
        if self.live is not None:
            sinks.append(rr.GrpcSink(self.live.grpc_url))
        rr.set_sinks(*sinks, default_blueprint=blueprint(), recording=rec)
        self.current, self.path = rec, path
        self.files.append({"file": path, "recording_id": recording_id})
        print(f"logger: recording {path}", file=sys.stderr, flush=True)
        return rec

    def open_run(self):
        """The run's `recording.rrd` (a restarted logger goes on in `recording.N.rrd`)."""
        return self.open(first_free(os.path.join(self.run_dir, FILE_NAME)), self.run_id)

    def open_mission(self, user_index: int, user_id: str):
        """`<run dir>/mission-NNN-<user>.rrd`, recording id `<run id>/<user id>`."""
        path = first_free(os.path.join(self.run_dir, mission_file(user_index, user_id)))
        return self.open(path, f"{self.run_id}/{user_id}")

    def close(self):
        """Flushes and finalises the current recording's file."""
        if self.current is not None:
            rr.disconnect(recording=self.current)
            self.current = None
