"""``make lab``: JupyterLab on the notebooks, listening on 127.0.0.1 only.

    python -m zipdpl.lab                      # what `make lab` runs; opens the browser
    python -m zipdpl.lab --port 8899 --no-browser

The server serves the whole repository (``root_dir``), so that a notebook's meshcat frame can show
the recording it wrote under ``out/``; it opens on ``notebooks/``. It listens on 127.0.0.1, never
on every interface, and asks for Jupyter's token (printed in its log, in the URL it opens). The
browser test (tests/test_browser.py) starts this same command line.
"""

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def lab_argv(root=ROOT, port: int | None = None, token: str | None = None, browser=True) -> list:
    """The ``jupyter lab`` command line: 127.0.0.1, ``root`` served, opened on its notebooks/;
    ``port`` (default Jupyter's 8888 and the next free), ``token`` (default a fresh one each
    start), ``browser``: open a browser tab."""
    argv = [
        sys.executable,
        "-m",
        "jupyterlab",
        "--ip=127.0.0.1",
        f"--ServerApp.root_dir={root}",
        "--ServerApp.default_url=/lab/tree/notebooks",
    ]
    if port is not None:
        argv += [f"--port={int(port)}", "--ServerApp.port_retries=0"]
    if token is not None:
        argv.append(f"--IdentityProvider.token={token}")
    if not browser:
        argv.append("--no-browser")
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        argv.append("--allow-root")  # a container's root user: Jupyter refuses to start otherwise
    return argv


def main(argv=None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m zipdpl.lab", description=__doc__.splitlines()[0])
    p.add_argument("--port", type=int, default=None, help="port (default: 8888 or the next free)")
    p.add_argument("--no-browser", action="store_true", help="do not open a browser tab")
    a = p.parse_args(argv)
    cmd = lab_argv(port=a.port, browser=not a.no_browser)
    os.execv(cmd[0], cmd)  # the server replaces this process: Ctrl-C stops it as before
    return 0


if __name__ == "__main__":
    sys.exit(main())
