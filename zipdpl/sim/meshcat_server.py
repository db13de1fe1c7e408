"""meshcat without exposure: a live server that listens on 127.0.0.1 only, and a static scene
recorded in-process, with no server at all.

meshcat 0.3.2's ``Visualizer()`` starts its server as a subprocess whose web server (tornado)
listens on every interface, ``0.0.0.0:7000`` and ``[::]:7000``, while it prints a 127.0.0.1
address: anyone on the network could open the viewer or send it commands. Every server this
repository starts listens on 127.0.0.1 only (``make lab`` too), and where a static HTML file is
all that is needed it starts none:

- ``start_visualizer()``: a ``meshcat.Visualizer`` connected to meshcat's own server class run
  here (``python -m zipdpl.sim.meshcat_server``) with its web server bound to 127.0.0.1; the
  live view of notebook 08 (``MeshcatViewer``); the server ends with the process that started it,
  even one killed with no chance to stop it;
- ``static_visualizer()``: a ``meshcat.Visualizer`` whose window keeps the scene in this process,
  as meshcat's server keeps it, and writes it as one self-contained HTML page
  (``vis.static_html()``): ``HtmlRecorder``, ``record_html``, ``make demo``.

Plumbing, not the paper's method.
"""

import atexit
import base64
import os
import subprocess
import sys
from pathlib import Path

import meshcat
import umsgpack
from meshcat.servers.tree import SceneTree, find_node, walk

HOST = "127.0.0.1"
VIEWER_JS = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
"""meshcat's viewer, bundled into every static page (about 0.86 MB)."""


# ---- the live server, on 127.0.0.1 only ---------------------------------------------------------


def serve(parent_pid: int | None = None):
    """Run meshcat's server (ZeroMQ and web) with both sockets on ``HOST``; prints its two
    addresses as meshcat's server does (``zmq_url=...``, ``web_url=...``), then serves until
    killed or until process ``parent_pid`` (default: its parent) is gone: a killed notebook or
    script leaves no server listening (zipdpl/lifeline.py)."""
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    from zipdpl.lifeline import end_with_parent

    end_with_parent(parent_pid)

    class LocalBridge(ZMQWebSocketBridge):
        def make_app(self):
            app = super().make_app()
            listen = app.listen  # meshcat calls app.listen(port): every interface

            def listen_local(port, **kwargs):
                return listen(port, address=HOST, **kwargs)

            app.listen = listen_local
            return app

    bridge = LocalBridge(host=HOST)  # its ZeroMQ socket: tcp://127.0.0.1
    print(f"zmq_url={bridge.zmq_url}")
    print(f"web_url={bridge.web_url}", flush=True)
    # nothing reads the pipes from here on: keep the server's later chatter from filling them
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    bridge.run()


def start_visualizer() -> meshcat.Visualizer:
    """Start ``serve()`` as a subprocess and return a ``meshcat.Visualizer`` connected to it
    (``vis.window.server_proc`` is the process; ``vis.url()`` the 127.0.0.1 address). The server
    ends with this process, however it ends (``stop_server`` stops it before)."""
    from meshcat.visualizer import ViewerWindow

    proc = subprocess.Popen(
        [sys.executable, "-u", "-m", "zipdpl.sim.meshcat_server", str(os.getpid())],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,  # a notebook's interrupted cell does not take it down
    )
    urls = {}
    while len(urls) < 2:
        line = proc.stdout.readline().decode().strip()
        if not line:  # the server exited before it listened
            err = proc.communicate()[1].decode()
            raise RuntimeError(f"meshcat's server exited with code {proc.returncode}: {err}")
        key, _, value = line.partition("=")
        if key in ("zmq_url", "web_url"):
            urls[key] = value
    atexit.register(stop_server, proc)
    window = ViewerWindow(zmq_url=urls["zmq_url"], start_server=False, server_args=[])
    window.server_proc = proc
    return meshcat.Visualizer(window=window)


def stop_server(proc):
    """Stop a server of ``start_visualizer`` (at exit too; twice is harmless)."""
    if proc.poll() is None:
        proc.kill()
    proc.wait()
    for pipe in (proc.stdout, proc.stderr):
        if pipe is not None:
            pipe.close()


# ---- the static scene, no server ----------------------------------------------------------------


class SceneWindow:
    """A meshcat window that keeps the scene here instead of sending it to a server: the
    commands of each node of the scene tree (its object, properties, transform, animation), the
    last of each kind replacing the earlier, as meshcat's server keeps them."""

    server_proc = None  # no server
    web_url = None

    def __init__(self):
        self.tree = SceneTree()

    def send(self, command):
        data = command.lower()
        blob = umsgpack.packb(data)
        path = [p for p in data["path"].split("/") if p]
        kind = data["type"]
        if kind == "delete":
            if path:
                find_node(self.tree, path[:-1]).pop(path[-1], None)
            else:
                self.tree = SceneTree()
            return
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object, node.properties = blob, []
        elif kind == "set_transform":
            node.transform = blob
        elif kind == "set_property":
            node.properties.append(blob)
        elif kind == "set_animation":
            node.animation = blob
        else:
            raise ValueError(f"meshcat command {kind!r}: a static scene cannot hold it")

    def commands(self) -> list[bytes]:
        """The scene's commands, node by node in tree order (msgpack, as meshcat sends them)."""
        out = []
        for node in walk(self.tree):
            out += [node.object, *node.properties, node.transform, node.animation]
        return [c for c in out if c is not None]

    def get_scene(self) -> str:
        """The scene as one self-contained HTML page: meshcat's viewer and every command."""
        run = "".join(
            'fetch("data:application/octet-binary;base64,'
            + base64.b64encode(c).decode()
            + '")\n  .then(r => r.arrayBuffer())\n'
            + "  .then(b => viewer.handle_command_bytearray(new Uint8Array(b)));\n"
            for c in self.commands()
        )
        return (
            "<!DOCTYPE html>\n<html>\n<head><meta charset=utf-8><title>MeshCat</title>\n"
            "<style>body { margin: 0; } #meshcat-pane { width: 100vw; height: 100vh; "
            "overflow: hidden; }</style>\n</head>\n<body>\n<div id='meshcat-pane'></div>\n"
            f"<script>\n{VIEWER_JS.read_text()}\n</script>\n<script>\n"
            "var viewer = new MeshCat.Viewer(document.getElementById('meshcat-pane'));\n"
            f"{run}</script>\n</body>\n</html>\n"
        )


def static_visualizer() -> meshcat.Visualizer:
    """A ``meshcat.Visualizer`` on a ``SceneWindow``: no server, no socket; ``static_html()``
    gives the page."""
    return meshcat.Visualizer(window=SceneWindow())


if __name__ == "__main__":  # python -m zipdpl.sim.meshcat_server [PARENT_PID]
    serve(int(sys.argv[1]) if len(sys.argv) > 1 else None)
