"""An OpenAI-compatible transcription server (``POST /v1/audio/transcriptions``) backed by any ``ASR`` engine.

    python -m vlnjax.voice.server [--host 127.0.0.1] [--port 8178] [--dataset small]   # PocketSphinx, biased LM

The protocol (the subset clients use): a multipart/form-data upload with ``file`` (WAV or FLAC, 16-bit PCM) and
optional ``model``, ``language``, ``prompt``, ``response_format`` (``json`` -> ``{"text"}``, ``verbose_json`` ->
``{"text", "language", "duration", "segments": [{"id", "start", "end", "text", "avg_logprob"}]}``, ``text`` -> the
plain text); errors are ``{"error": {"message", "type": "invalid_request_error"}}`` with HTTP 400 (bad upload) or
404 (another path). ``OpenAITranscriptionASR`` is its client; the tests start one on 127.0.0.1 with port 0.
"""

from __future__ import annotations

import argparse
import email.parser
import email.policy
import json
import math
import sys
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from vlnjax.voice import audio as A

PATH = "/v1/audio/transcriptions"
MAX_UPLOAD = 50 * 1024 * 1024


def parse_multipart(content_type: str, body: bytes) -> dict[str, tuple[bytes, str | None]]:
    """form fields of a multipart/form-data body: name -> (bytes, filename or None)."""
    if not content_type.lower().startswith("multipart/form-data"):
        raise ValueError(f"Content-Type must be multipart/form-data, got {content_type!r}")
    msg = email.parser.BytesParser(policy=email.policy.HTTP).parsebytes(
        f"Content-Type: {content_type}\r\nMIME-Version: 1.0\r\n\r\n".encode() + body)
    if not msg.is_multipart():
        raise ValueError("the body is not a multipart message")
    out = {}
    for part in msg.iter_parts():
        name = part.get_param("name", header="content-disposition")
        if name:
            out[name] = (part.get_payload(decode=True) or b"", part.get_filename())
    return out


def make_handler(asr):
    lock = threading.Lock()

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, fmt, *args):  # quiet: the tests and the demo print their own lines
            pass

        def _send(self, code: int, payload, ctype="application/json"):
            data = payload if isinstance(payload, bytes) else json.dumps(payload).encode()
            self.send_response(code)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

        def _error(self, code: int, message: str):
            self._send(code, {"error": {"message": message, "type": "invalid_request_error"}})

        def do_POST(self):
            if self.path.split("?")[0] != PATH:
                return self._error(404, f"unknown path {self.path!r}; POST {PATH}")
            n = int(self.headers.get("Content-Length") or 0)
            if not 0 < n <= MAX_UPLOAD:
                return self._error(400, f"Content-Length must be 1..{MAX_UPLOAD}, got {n}")
            body = self.rfile.read(n)
            try:
                form = parse_multipart(self.headers.get("Content-Type", ""), body)
            except ValueError as e:
                return self._error(400, str(e))
            if "file" not in form:
                return self._error(400, "missing form field 'file'")
            data, fname = form["file"]
            fmt = (form.get("response_format", (b"json", None))[0] or b"json").decode()
            if fmt not in ("json", "verbose_json", "text"):
                return self._error(400, f"response_format must be json, verbose_json or text, got {fmt!r}")
            try:
                x, rate = A.decode_bytes(data, fname or "file")
            except A.AudioFormatError as e:
                return self._error(400, str(e))
            with lock:
                text, conf = asr.transcribe(x, rate)
            if fmt == "text":
                return self._send(200, text.encode(), "text/plain; charset=utf-8")
            reply = {"text": text}
            if fmt == "verbose_json":
                dur = len(x) / rate
                lp = math.log(max(conf, 1e-6)) if conf is not None else None
                reply.update(language="english", duration=dur,
                             segments=[{"id": 0, "start": 0.0, "end": dur, "text": text, "avg_logprob": lp}])
            self._send(200, reply)

        def do_GET(self):
            self._error(404, f"POST {PATH}")

    return Handler


class TranscriptionServer:
    """A running server in a background thread: ``url`` to post to, ``close()`` to stop (also a context
    manager). ``port=0`` picks a free port."""

    def __init__(self, asr, host: str = "127.0.0.1", port: int = 0):
        self.httpd = ThreadingHTTPServer((host, port), make_handler(asr))
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    @property
    def url(self) -> str:
        host, port = self.httpd.server_address[:2]
        return f"http://{host}:{port}{PATH}"

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join(timeout=5)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def main(argv=None) -> int:
    from vlnjax.voice import frontend

    ap = argparse.ArgumentParser(prog="python -m vlnjax.voice.server", description=__doc__.split("\n")[0])
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=8178)
    ap.add_argument("--dataset", default="small", help="whose train instructions bias the LM")
    ap.add_argument("--lm", default="lm", choices=("lm", "jsgf", "general"))
    a = ap.parse_args(argv)
    asr = frontend.default_asr(a.dataset, a.lm)
    srv = TranscriptionServer(asr, a.host, a.port)
    print(f"serving {asr.model.name} at {srv.url}", flush=True)
    try:
        srv.thread.join()
    except KeyboardInterrupt:
        srv.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
