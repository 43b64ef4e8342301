"""Helpers the live-view tests share (not tests): a minimal Foxglove WebSocket client and a page
of headless Chromium (Debian's, driven by playwright; no browser download)."""
from __future__ import annotations

import contextlib
from io import BytesIO
import json
from pathlib import Path
import struct
import time

import numpy as np
import pytest
import websocket

CHROMIUM = Path('/usr/bin/chromium')
CHROMIUM_ARGS = ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
                 '--disable-background-networking', '--disable-component-update',
                 '--disable-sync']
SUBPROTOCOL = 'foxglove.sdk.v1'  # what foxglove-sdk 0.30 accepts (not foxglove.websocket.v1)


class Client:
    """A minimal Foxglove WebSocket client: JSON control messages, binary message data."""

    def __init__(self, port: int):
        self.ws = websocket.create_connection(f'ws://127.0.0.1:{port}', timeout=2,
                                              subprotocols=[SUBPROTOCOL])
        self.channels: dict[str, dict] = {}
        self.ops: list[str] = []

    def poll(self, timeout: float = 0.05) -> tuple[int, int, bytes] | None:
        """One message or None: records control messages, returns (sub id, time ns, payload)."""
        self.ws.settimeout(timeout)
        try:
            opcode, data = self.ws.recv_data()
        except websocket.WebSocketTimeoutException:
            return None
        if opcode == websocket.ABNF.OPCODE_TEXT:
            msg = json.loads(data)
            self.ops.append(msg['op'])
            if msg['op'] == 'advertise':
                self.channels.update({c['topic']: c for c in msg['channels']})
            return None
        assert data[0] == 0x01  # message data
        sub, stamp = struct.unpack_from('<IQ', data, 1)
        return sub, stamp, data[13:]

    def wait_for(self, *topics: str, timeout: float = 2.0) -> None:
        end = time.monotonic() + timeout
        while not set(topics) <= self.channels.keys():
            assert time.monotonic() < end, f'{topics} not advertised: {self.channels.keys()}'
            self.poll()

    def subscribe(self, *subs: tuple[int, str]) -> None:
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': i, 'channelId': self.channels[topic]['id']} for i, topic in subs]}))

    def collect(self, publish, want: set[int], timeout: float = 2.0) -> dict:
        """Call ``publish`` (the world keeps publishing) until every subscription id in ``want``
        has delivered: the subscription reaches the server asynchronously."""
        got: dict[int, tuple[int, bytes]] = {}
        end = time.monotonic() + timeout
        while not want <= got.keys():
            assert time.monotonic() < end, f'only {sorted(got)} of {sorted(want)} in {timeout} s'
            publish()
            while (m := self.poll(0.02)) is not None:
                got[m[0]] = m[1:]
        return got


@contextlib.contextmanager
def browser_page():
    """A page of headless Chromium (Debian's, driven by playwright; no browser download)."""
    sync_api = pytest.importorskip('playwright.sync_api', reason='playwright not installed')
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True,
                                    args=CHROMIUM_ARGS)
        try:
            yield browser.new_page(viewport={'width': 1000, 'height': 720})
        finally:
            browser.close()


def open_and_time(page, url: str) -> float:
    """Open ``url``; seconds until the page has drawn its first frame (at most 2)."""
    start = time.monotonic()
    page.goto(url)
    page.wait_for_function('window.uavWetView && window.uavWetView.frames > 0', timeout=2000)
    return time.monotonic() - start


def png(data: bytes) -> np.ndarray:
    try:
        from PIL import Image
        return np.asarray(Image.open(BytesIO(data)).convert('RGB'))
    except ImportError:
        import matplotlib.image as mpimg
        return (mpimg.imread(BytesIO(data), format='png')[..., :3] * 255).astype(np.uint8)
