#!/usr/bin/python3
"""WebRTC viewers that receive and do not decode: GStreamer's webrtcbin per viewer, its
video's RTP into a fakesink, over Janus's WebSocket API (docs/SCALING.md, run by hand).

A viewer in a browser decodes every frame; on this two-core machine Chromium could not
carry 300 of them. What a viewer costs Janus and the server is what it is sent, so these
viewers take the whole WebRTC path (ICE, DTLS, SRTP, RTCP feedback, the data channel of
frame times) and drop the frames undecoded.

  bench/webrtc_receivers.py WS_URL MOUNTPOINT VIEWERS SECONDS

It attaches VIEWERS handles to the streaming mountpoint (one Janus session, ten at a
time), waits until each receives RTP, holds them SECONDS, and prints one JSON line: the
viewers that played, the setup time, and the bytes and packets all received in the held
span (webrtcbin's inbound-rtp stats). Run by bench/webrtc_audience.mjs (RECEIVER=gst).
"""
import asyncio
import json
import random
import sys
import threading
import time

import gi

gi.require_version('Gst', '1.0')
gi.require_version('GstWebRTC', '1.0')
gi.require_version('GstSdp', '1.0')
from gi.repository import GLib, Gst, GstSdp, GstWebRTC  # noqa: E402
import websockets  # noqa: E402


class Janus:
    """One Janus session over one WebSocket: requests matched by transaction, events by
    handle."""

    def __init__(self, url):
        self.url = url
        self.pending = {}
        self.events = {}

    async def open(self):
        self.ws = await websockets.connect(self.url, subprotocols=['janus-protocol'],
                                           max_size=None, ping_interval=None)
        self.reader = asyncio.create_task(self.read())
        self.session = (await self.request({'janus': 'create'}))['data']['id']
        self.keeper = asyncio.create_task(self.keepalive())

    async def read(self):
        async for text in self.ws:
            msg = json.loads(text)
            kind = msg.get('janus')
            if kind == 'ack':
                continue
            transaction = msg.get('transaction')
            if transaction in self.pending and kind in ('success', 'error'):
                self.pending.pop(transaction).set_result(msg)
            elif kind == 'event' and msg.get('sender') in self.events:
                self.events[msg['sender']].put_nowait(msg)

    async def keepalive(self):
        while True:
            await asyncio.sleep(20)
            await self.send({'janus': 'keepalive'})

    async def send(self, msg):
        msg.setdefault('transaction', f'{random.getrandbits(48):x}')
        if hasattr(self, 'session'):
            msg.setdefault('session_id', self.session)
        await self.ws.send(json.dumps(msg))
        return msg['transaction']

    async def request(self, msg):
        msg['transaction'] = f'{random.getrandbits(48):x}'
        done = asyncio.get_running_loop().create_future()
        self.pending[msg['transaction']] = done
        await self.send(msg)
        return await done


class Viewer:
    """A webrtcbin that answers the mountpoint's offer; its video goes to a fakesink."""

    def __init__(self, janus, loop):
        self.janus, self.loop = janus, loop
        self.playing = asyncio.Event()
        self.pipe = Gst.Pipeline.new()
        self.bin = Gst.ElementFactory.make('webrtcbin')
        self.bin.set_property('bundle-policy', GstWebRTC.WebRTCBundlePolicy.MAX_BUNDLE)
        self.pipe.add(self.bin)
        self.bin.connect('pad-added', self.on_pad)
        self.bin.connect('on-ice-candidate', self.on_candidate)

    async def watch(self, mountpoint):
        self.handle = (await self.janus.request(
            {'janus': 'attach', 'plugin': 'janus.plugin.streaming'}))['data']['id']
        events = asyncio.Queue()
        self.janus.events[self.handle] = events
        self.pipe.set_state(Gst.State.PLAYING)
        await self.janus.send({'janus': 'message', 'handle_id': self.handle,
                               'body': {'request': 'watch', 'id': mountpoint}})
        while True:
            msg = await events.get()
            if 'jsep' in msg:
                break
        answer = await self.answer(msg['jsep']['sdp'])
        await self.janus.send({'janus': 'message', 'handle_id': self.handle,
                               'body': {'request': 'start'},
                               'jsep': {'type': 'answer', 'sdp': answer}})

    async def answer(self, offer_sdp):
        done = self.loop.create_future()

        def answered(promise, _):
            reply = promise.get_reply()
            answer = reply.get_value('answer')
            self.bin.emit('set-local-description', answer, Gst.Promise.new())
            self.loop.call_soon_threadsafe(done.set_result, answer.sdp.as_text())

        def offered(promise, _):
            self.bin.emit('create-answer', None, Gst.Promise.new_with_change_func(answered, None))

        _, sdp = GstSdp.SDPMessage.new_from_text(offer_sdp)
        offer = GstWebRTC.WebRTCSessionDescription.new(GstWebRTC.WebRTCSDPType.OFFER, sdp)
        self.bin.emit('set-remote-description', offer,
                      Gst.Promise.new_with_change_func(offered, None))
        return await done

    def on_candidate(self, _bin, mline, candidate):
        msg = {'janus': 'trickle', 'handle_id': self.handle,
               'candidate': {'candidate': candidate, 'sdpMLineIndex': mline}}
        asyncio.run_coroutine_threadsafe(self.janus.send(msg), self.loop)

    def on_pad(self, _bin, pad):
        if pad.direction != Gst.PadDirection.SRC:
            return
        sink = Gst.ElementFactory.make('fakesink')
        sink.set_property('sync', False)
        sink.set_property('async', False)
        self.pipe.add(sink)
        sink.sync_state_with_parent()
        pad.link(sink.get_static_pad('sink'))
        self.loop.call_soon_threadsafe(self.playing.set)

    def received(self):
        """(bytes, packets, packets lost) of its inbound video RTP; None when its stats do
        not come."""
        promise = Gst.Promise.new()
        self.bin.emit('get-stats', None, promise)
        if promise.wait() != Gst.PromiseResult.REPLIED or promise.get_reply() is None:
            return None
        stats = promise.get_reply()
        got = [0, 0, 0]

        def each(_field, value, _):
            if isinstance(value, Gst.Structure) and value.get_name() == 'inbound-rtp' and \
                    value.get_string('kind') == 'video':
                got[0] += value.get_value('bytes-received') or 0
                got[1] += value.get_value('packets-received') or 0
                got[2] += value.get_value('packets-lost') or 0
            return True

        stats.foreach(each, None)
        return got


async def main():
    url, mountpoint, count, seconds = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), \
        float(sys.argv[4])
    Gst.init(None)
    glib = GLib.MainLoop()
    threading.Thread(target=glib.run, daemon=True).start()
    loop = asyncio.get_running_loop()
    janus = Janus(url)
    await janus.open()
    started = time.monotonic()
    viewers = []
    for i in range(0, count, 10):
        batch = [Viewer(janus, loop) for _ in range(min(10, count - i))]
        await asyncio.gather(*(v.watch(mountpoint) for v in batch))
        viewers += batch
    try:
        await asyncio.wait_for(asyncio.gather(*(v.playing.wait() for v in viewers)), 60)
    except asyncio.TimeoutError:
        pass
    playing = [v for v in viewers if v.playing.is_set()]
    setup_s = time.monotonic() - started
    print(json.dumps({'ready': len(playing)}), flush=True)
    await asyncio.sleep(3)
    before = [v.received() for v in playing]
    t0 = time.monotonic()
    await asyncio.sleep(seconds)
    after = [v.received() for v in playing]
    span = time.monotonic() - t0
    # A viewer's counts over the span: both samples there, and its stream the same one
    # (counts that went back are a new stream's).
    spans = [(a, b) for a, b in zip(before, after) if a and b and b[1] >= a[1]]
    receiving = sum(1 for a, b in spans if b[1] > a[1])
    got_bytes = sum(b[0] - a[0] for a, b in spans)
    got_packets = sum(b[1] - a[1] for a, b in spans)
    lost = sum(max(0, b[2] - a[2]) for a, b in spans)
    print(json.dumps({'viewers': count, 'playing': len(playing), 'measured': len(spans),
                      'receiving': receiving,
                      'setup_s': round(setup_s, 1), 'seconds': round(span, 1),
                      'received_mbit_s': round(got_bytes * 8 / span / 1e6, 1),
                      'packets_per_viewer_s': round(got_packets / span / max(1, receiving), 1),
                      'lost_share': round(lost / max(1, got_packets + lost), 4)}),
          flush=True)
    for v in viewers:
        v.pipe.set_state(Gst.State.NULL)
    glib.quit()


asyncio.run(main())
