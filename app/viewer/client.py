"""Starting viser quietly, and only ever with the client build its wheel ships.

viser's ``ViserServer`` builds its web client with Node.js and npm only for an *editable*
(source) install whose build is missing or older than its TypeScript; an install from the
wheel (``pip install viser``, what ``pyproject.toml`` asks for: ``viser>=1.1,<2``) only
checks that the built ``viser/client/build/index.html`` is there. :func:`ensure_prebuilt_client`
makes that check first and refuses a source checkout of viser, so no path of ours can start
npm or reach the network; nothing of viser's is patched. :func:`quiet_server` starts a
server without viser's console banner.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import viser

VISER_DIR = Path(viser.__file__).resolve().parent
CLIENT_INDEX = VISER_DIR / "client" / "build" / "index.html"


class ViewerError(RuntimeError):
    """The viewer cannot start: the message says why and what to do; ``field`` names the
    setting at fault (``"host"``, ``"port"``) or is None."""

    def __init__(self, message: str, *, field: str | None = None):
        super().__init__(message)
        self.field = field


def ensure_prebuilt_client() -> Path:
    """The built client's ``index.html``; raises :class:`ViewerError` if it is missing or viser
    is a source checkout (whose server may run npm). Idempotent."""
    if VISER_DIR.parent.name == "src" and (VISER_DIR / "client" / "src").is_dir():
        raise ViewerError(f"viser is installed from a source checkout ({VISER_DIR}), whose server builds its web "
                          "client with npm; install viser from its wheel (pip install 'viser>=1.1,<2').")
    if not CLIENT_INDEX.is_file():
        raise ViewerError(
            f"viser's built web client is missing ({CLIENT_INDEX}); reinstall viser from its wheel "
            "(pip install --force-reinstall viser). hvbta never builds it with npm."
        )
    return CLIENT_INDEX


def quiet_server(host: str, port: int) -> viser.ViserServer:
    """A ``ViserServer`` on ``host:port`` (0: any free port), without viser's console banner."""
    ensure_prebuilt_client()
    with contextlib.redirect_stdout(io.StringIO()):
        return viser.ViserServer(host=host, port=port, verbose=False)


def stop_quietly(server: viser.ViserServer) -> None:
    """Stop ``server`` and wait for its thread, without its "Server stopped" line."""
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()
