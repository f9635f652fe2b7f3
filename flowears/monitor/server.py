"""The monitor's web server: the page, its assets, a WebSocket of updates, and the tuning API.

It runs on a thread of its own with its own event loop (aiohttp), beside the run.  Every request needs
the run's token (``?token=``, the ``X-Flowears-Token`` header, or the cookie the page gets on its first
load): 401 without one, 403 with a wrong one, since whoever reaches the page can change parameters.

Routes (all under the token):

``GET /``                 the page (``static/index.html``)
``GET /static/...``       its scripts, styles and the vendored uPlot
``GET /api/info``         graph, array, streams, tunable parameters (live) or the run's record (replay)
``GET /ws``               WebSocket: a binary update every 0.1 s (new frames, the run's state, the tuning
                          log) and WAV chunks of the listened source (:mod:`.wire`); the page sends
                          ``{"type": "listen", "stream": "postfiltered", "source": 4}``
``GET /api/params``       each tunable parameter's value as its block holds it now
``POST /api/tune``        ``{"block", "param", "value"}``: checked now, applied at the next frame boundary;
                          400 with the check's message when refused
``GET|POST /api/overlay`` save the tuned values as an overlay file, or apply one
``GET /api/replay``       (replay) every frame of the finished run
``GET /files/STREAM/source_ID.wav``  (replay) a source's audio
"""

from __future__ import annotations

import asyncio
import hmac
import itertools
import json
import secrets
import socket
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from aiohttp import WSMsgType, web

from flowears.block import ParamProblems
from flowears.monitor.hub import RunHub
from flowears.monitor.overlay import OverlayError, overlay_text, read_overlay_text
from flowears.monitor.wire import audio_message, frames_arrays, update_message
from flowears.runinfo import strict_json

STATIC = Path(__file__).parent / "static"
UPDATE_PERIOD = 0.1      # seconds between updates sent to a page: 10 a second
COOKIE = "flowears_token"


def _json(data: Any, status: int = 200) -> web.Response:
    return web.json_response(strict_json(data), status=status, dumps=lambda d: json.dumps(d, allow_nan=False))


class MonitorServer:
    """Serves the page of a running graph (a :class:`RunHub`) or of a finished run (a ``RunFolder``).

    Parameters
    ----------
    source : RunHub or flowears.monitor.replay.RunFolder
    host : str
        Interface to listen on (``127.0.0.1``: this machine only; ``0.0.0.0``: every interface).
    port : int
        TCP port; 0 picks a free one (the URL says which).
    token : str, optional
        The secret every request needs; a random one by default.
    sets : dict, optional
        The run's own ``--set``/overlay values, kept in a saved overlay.
    """

    def __init__(self, source: Any, host: str = "127.0.0.1", port: int = 0, token: str | None = None,
                 sets: dict | None = None) -> None:
        self.source, self.host, self.port = source, host, port
        self.token = token or secrets.token_urlsafe(18)
        self.sets = dict(sets or {})
        self.live = isinstance(source, RunHub)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._runner: web.AppRunner | None = None
        self._sockets: set[web.WebSocketResponse] = set()
        self._ids = itertools.count(1)
        self.updates = 0          # messages sent to pages
        self.cpu_seconds = 0.0    # CPU time of the server's thread, known once it stopped

    @property
    def url(self) -> str:
        # on every interface: the machine's name, which a laptop on the robot's network can reach
        host = self.host if self.host not in ("0.0.0.0", "::", "") else socket.gethostname()
        host = f"[{host}]" if ":" in host else host
        return f"http://{host}:{self.port}/?token={self.token}"

    # ------------------------------------------------------------------ life
    def start(self) -> str:
        """Start serving on a thread of its own; return the page's URL (with the token).

        Raises
        ------
        OSError
            The address cannot be used (taken, or not an interface of this machine).
        """
        self._thread = threading.Thread(target=self._serve, name="flowears-monitor", daemon=True)
        self._thread.start()
        self._ready.wait(30)
        if self._error is not None:
            raise self._error
        return self.url

    def stop(self) -> None:
        """Close every page's connection and stop serving."""
        if self._loop is None or self._thread is None:
            return
        try:
            asyncio.run_coroutine_threadsafe(self._shutdown(), self._loop).result(10)
        except (RuntimeError, TimeoutError, asyncio.CancelledError):
            pass
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(10)

    def _serve(self) -> None:
        loop = self._loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        try:
            loop.run_until_complete(self._start_site())
        except BaseException as exc:  # told to the caller of start()
            self._error = exc
            self._ready.set()
            loop.close()
            return
        self._ready.set()
        try:
            loop.run_forever()
        finally:
            loop.close()
            self.cpu_seconds = time.thread_time()

    def stats(self) -> dict[str, float | int]:
        """What serving cost, for ``run.json``: CPU seconds of the server's thread and the updates sent."""
        return {"server_cpu_seconds": round(self.cpu_seconds, 4), "updates_sent": self.updates}

    async def _start_site(self) -> None:
        app = web.Application(middlewares=[self._auth], client_max_size=1 << 20)
        app.router.add_get("/", self._index)
        app.router.add_static("/static/", STATIC, follow_symlinks=False)
        app.router.add_get("/api/info", self._info)
        app.router.add_get("/ws", self._ws)
        app.router.add_get("/api/params", self._params)
        app.router.add_post("/api/tune", self._tune)
        app.router.add_get("/api/overlay", self._get_overlay)
        app.router.add_post("/api/overlay", self._post_overlay)
        app.router.add_get("/api/replay", self._replay)
        app.router.add_get("/files/{stream}/{name}", self._file)
        self._runner = web.AppRunner(app, access_log=None)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port)
        await site.start()
        sockets = getattr(site._server, "sockets", None) or []
        if sockets:
            self.port = sockets[0].getsockname()[1]

    async def _shutdown(self) -> None:
        for ws in list(self._sockets):
            await ws.close()
        if self._runner is not None:
            await self._runner.cleanup()

    # ------------------------------------------------------------------ the token
    @web.middleware
    async def _auth(self, request: web.Request, handler: Any) -> web.StreamResponse:
        given = (request.query.get("token") or request.headers.get("X-Flowears-Token")
                 or request.cookies.get(COOKIE))
        if not given:
            return web.Response(status=401, text="flowears monitor: this page needs the run's token: open the "
                                                 "address the run printed (http://HOST:PORT/?token=...)\n")
        if not hmac.compare_digest(given.encode(), self.token.encode()):
            return web.Response(status=403, text="flowears monitor: wrong token for this run\n")
        response = await handler(request)
        if request.path == "/" and not response.prepared:
            response.set_cookie(COOKIE, self.token, httponly=True, samesite="Strict")
        return response

    # ------------------------------------------------------------------ pages and data
    async def _index(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})

    async def _info(self, request: web.Request) -> web.Response:
        return _json(self.source.info())

    async def _replay(self, request: web.Request) -> web.Response:
        if self.live:
            return _json({"error": "this is a running graph: its frames come over /ws"}, 404)
        return _json({"frames": self.source.frames()})

    async def _file(self, request: web.Request) -> web.StreamResponse:
        if self.live:
            raise web.HTTPNotFound()
        path = self.source.audio_file(request.match_info["stream"], request.match_info["name"])
        if path is None:
            raise web.HTTPNotFound()
        return web.FileResponse(path)

    async def _params(self, request: web.Request) -> web.Response:
        if not self.live:
            return _json({"error": "a finished run has no blocks to ask"}, 404)
        return _json({"values": self.source.current_values(), "log": self.source.log.entries,
                      "refused": self.source.log.refused})

    async def _tune(self, request: web.Request) -> web.Response:
        if not self.live:
            return _json({"error": "a finished run cannot be tuned: start it again with --overlay"}, 409)
        try:
            body = await request.json()
            block, param, value = body["block"], body["param"], body["value"]
        except (ValueError, KeyError, TypeError):
            return _json({"error": "send JSON {\"block\": ..., \"param\": ..., \"value\": ...}"}, 400)
        return self._request(block, {param: value})

    def _request(self, block: str, changes: dict) -> web.Response:
        try:
            converted = self.source.request_tuning(block, changes)
        except KeyError:
            return _json({"error": f"no block {block!r} in this graph"}, 400)
        except ParamProblems as exc:
            return _json({"error": f"{block}: {exc}", "problems": exc.problems}, 400)
        return _json({"ok": True, "block": block, "values": converted,
                      "note": "applied at the next frame boundary"})

    async def _get_overlay(self, request: web.Request) -> web.Response:
        sets = dict(self.sets)
        if self.live:
            sets.update(self.source.log.overlay_sets())
        else:
            sets.update(self.source.overlay_sets())
        text = overlay_text(sets, self.source.info().get("graph", ""))
        return web.Response(text=text, content_type="application/x-yaml",
                            headers={"Content-Disposition": 'attachment; filename="tuned.yaml"'})

    async def _post_overlay(self, request: web.Request) -> web.Response:
        if not self.live:
            return _json({"error": "a finished run cannot be tuned: start it again with --overlay"}, 409)
        text = await request.text()
        try:
            sets, _ = read_overlay_text(text, "overlay (from the page)")
        except OverlayError as exc:
            return _json({"error": exc.format()}, 400)
        by_block: dict[str, dict] = {}
        for key, value in sets.items():
            block, _, param = key.rpartition(".")
            by_block.setdefault(block, {})[param] = value
        # every block's change is checked before any is queued: an overlay applies whole or not at all
        problems = []
        for block, changes in by_block.items():
            target = self.source.checked.blocks.get(block)
            if target is None:
                problems.append(f"no block {block!r} in this graph")
                continue
            try:
                target.check_tuning(changes)
            except ParamProblems as exc:
                problems.append(f"{block}: {exc}")
        if problems:
            return _json({"error": "; ".join(problems)}, 400)
        for block, changes in by_block.items():
            self.source.request_tuning(block, changes)
        return _json({"ok": True, "applied": sets})

    # ------------------------------------------------------------------ the WebSocket
    async def _ws(self, request: web.Request) -> web.StreamResponse:
        # no per-message compression: the updates are small, and deflating each costs CPU on the robot
        # (and no heartbeat timer, re-armed at every message: an update every 0.1 s finds a dead page anyway)
        ws = web.WebSocketResponse(compress=False)
        await ws.prepare(request)
        if not self.live:
            await ws.close()
            return ws
        hub: RunHub = self.source
        client = next(self._ids)
        self._sockets.add(ws)
        hub.clients += 1
        sender = asyncio.ensure_future(self._push(ws, hub, client))
        try:
            async for msg in ws:
                if msg.type != WSMsgType.TEXT:
                    continue
                try:
                    data = json.loads(msg.data)
                except ValueError:
                    continue
                if data.get("type") == "listen":
                    try:
                        source = data.get("source")
                        hub.listen(client, data.get("stream"), None if source is None else int(source))
                    except (KeyError, TypeError, ValueError):
                        await ws.send_str(json.dumps({"type": "error", "error": f"no audio stream "
                                                      f"{data.get('stream')!r}"}))
        finally:
            sender.cancel()
            hub.clients -= 1
            hub.listen(client, None, None)
            self._sockets.discard(ws)
        return ws

    async def _push(self, ws: web.WebSocketResponse, hub: RunHub, client: int) -> None:
        cursor, logged, refused, said_end = 0, 0, 0, False
        streams = hub.streams
        rate = streams.sample_rate or 1.0
        slots = self._size(hub, streams.tracks)
        count = self._size(hub, streams.potentials)
        dt = streams.hop / rate
        while not ws.closed:
            done, batches = hub.frames_since(cursor)
            first, n, tracks, pots = frames_arrays(batches, cursor, slots, count)
            cursor = max(cursor, done)
            header = {"type": "update", "state": hub.state,   # the hub keeps its state strict JSON
                      "frames": {"first": first, "count": n, "S": slots, "Q": count, "t0": streams.t0, "dt": dt}}
            log, gone = hub.log.entries, hub.log.refused
            if len(log) > logged or len(gone) > refused:
                header.update(strict_json({"tuning": log[logged:], "refused": gone[refused:]}))
                logged, refused = len(log), len(gone)
            if not (np.isfinite(tracks).all() and np.isfinite(pots).all()):
                tracks, pots = np.nan_to_num(tracks), np.nan_to_num(pots)   # never seen; the page draws numbers
            try:
                await ws.send_bytes(update_message(header, tracks, pots))
                self.updates += 1
                audio = hub.take_audio(client) if hub.listening(client) else None
                if audio is not None:
                    await ws.send_bytes(audio_message(audio, rate))
            except (ConnectionResetError, RuntimeError):
                return
            if hub.ended:
                if said_end:
                    return
                said_end = True   # one more round: the last frames and the final state
            await asyncio.sleep(UPDATE_PERIOD)

    @staticmethod
    def _size(hub: RunHub, key: tuple[str, str] | None) -> int:
        """S or Q: the slots of the tracks port or the count of the potentials port (0 without one)."""
        if key is None:
            return 0
        return int(hub.checked.out_specs[key[0]][key[1]].shape[0])
