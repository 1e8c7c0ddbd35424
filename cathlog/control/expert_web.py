"""The junction view as a small local web page: a click or a key chooses (:class:`WebInput`).

At each junction :meth:`WebInput.choose` serves one page on ``http://127.0.0.1:PORT/`` (the
annotated view of :mod:`cathlog.control.expert_screen`, a button per candidate and a skip
button; keys ``1``-``9`` and ``s`` work too), prints the address, and returns when the page
posts a choice or after ``timeout_s`` (then the junction is skipped: the policy acts). The
server listens on the loopback interface only, answers only ``GET /``, ``GET /view.png``
and ``POST /choose``, and stops after each answer: nothing stays open between junctions.
"""

from __future__ import annotations

import html
import http.server
import sys
import threading
from pathlib import Path
from typing import TextIO
from urllib.parse import parse_qs

from cathlog.control.expert_input import WHO_PERSON, Choice, Prompt
from cathlog.control.expert_screen import colour

PAGE = """<!doctype html><html><head><meta charset="utf-8"><title>cathlog expert: {title}</title>
<style>body{{background:#1e1e1e;color:#ddd;font:16px sans-serif;margin:12px}}
button{{font:18px sans-serif;margin:4px;padding:8px 14px;border:3px solid;border-radius:6px;
background:#2a2a2a;color:#eee;cursor:pointer}} img{{max-width:100%}}</style></head>
<body><h3>{title}</h3><img src="view.png" alt="junction view"><div>{buttons}
<button id="skip" style="border-color:#888" onclick="choose('s')">s: skip</button></div>
<p id="state">press 1-{n} or click a candidate; s skips</p>
<script>
function choose(k){{fetch('choose',{{method:'POST',body:'k='+k}}).then(()=>{{
document.getElementById('state').textContent='sent: '+k+' (this page is done)';}});}}
document.addEventListener('keydown',e=>{{if(/^[1-{n}s]$/.test(e.key))choose(e.key);}});
</script></body></html>"""


def _hex(bgr: tuple[int, int, int]) -> str:
    b, g, r = bgr
    return f"#{r:02x}{g:02x}{b:02x}"


def page(prompt: Prompt) -> str:
    """The page's HTML for ``prompt`` (a button per candidate in its colour)."""

    buttons = "".join(
        f'<button style="border-color:{_hex(colour(c.number))}" onclick="choose({c.number})">'
        f"{c.number}: {html.escape(c.way)} (D {c.d_px:+.0f} px)</button>"
        for c in prompt.candidates
    )
    title = html.escape(f"episode {prompt.episode}, junction {prompt.junction.key}")
    return PAGE.format(title=title, buttons=buttons, n=len(prompt.candidates))


class WebInput:
    """A person at a browser on this machine (module docstring).

    Args:
        output: where the address is printed (default ``sys.stdout``).
        port: the port to listen on; 0 picks a free one each time.
        timeout_s: how long to wait for an answer before skipping, s.
    """

    who = WHO_PERSON
    measures_time = True

    def __init__(self, output: TextIO | None = None, *, port: int = 0, timeout_s: float = 600):
        self.output = output if output is not None else sys.stdout
        self.port = port
        self.timeout_s = timeout_s

    def choose(self, prompt: Prompt) -> Choice:
        if prompt.view is None or not prompt.candidates:
            return Choice(skip=True, answer="")
        body = page(prompt).encode()
        image = Path(prompt.view).read_bytes()
        answered = threading.Event()
        answer: dict[str, str] = {}
        n = len(prompt.candidates)

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self):  # http.server's name
                if self.path in ("/", "/index.html"):
                    self._send(200, "text/html; charset=utf-8", body)
                elif self.path == "/view.png":
                    self._send(200, "image/png", image)
                else:
                    self._send(404, "text/plain", b"not found")

            def do_POST(self):
                length = min(int(self.headers.get("Content-Length", 0) or 0), 64)
                key = parse_qs(self.rfile.read(length).decode(errors="replace")).get("k", [""])[0]
                valid = key == "s" or (key.isdigit() and 1 <= int(key) <= n)
                if self.path != "/choose" or not valid:
                    self._send(400, "text/plain", b"expected k=1..N or k=s")
                    return
                answer["k"] = key
                self._send(200, "text/plain", b"ok")
                answered.set()

            def _send(self, code: int, kind: str, data: bytes):
                self.send_response(code)
                self.send_header("Content-Type", kind)
                self.send_header("Content-Length", str(len(data)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(data)

            def log_message(self, *args):  # the terminal shows prompts, not requests
                pass

        server = http.server.ThreadingHTTPServer(("127.0.0.1", self.port), Handler)
        thread = threading.Thread(target=server.serve_forever, daemon=True)
        thread.start()
        try:
            url = f"http://127.0.0.1:{server.server_address[1]}/"
            self.output.write(f"Open {url} and choose there (a click or a key)\n")
            self.output.flush()
            if not answered.wait(self.timeout_s):
                self.output.write(f"no answer in {self.timeout_s:.0f} s: skipping this junction\n")
                return Choice(skip=True, answer="")
        finally:
            server.shutdown()
            server.server_close()
        key = answer["k"]
        return (
            Choice(skip=True, answer="s") if key == "s" else Choice(candidate=int(key), answer=key)
        )

    def ask_side(self, prompt: Prompt) -> int | None:
        return 0  # the page offers candidates only (each carries its own side)
