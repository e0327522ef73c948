"""MIDI in (mido + python-rtmidi): an input port chosen by name substring, CCs and notes
applied through the mapping to the show's parameters and actions, MIDI clock feeding the
external tempo, and a supervisor that notices a lost port and reopens it by name while
the show goes on.

rtmidi delivers messages on its own thread; handlers only set validated values. The
supervisor thread polls the port list once a second (never on a real-time path).
"""

from __future__ import annotations

import logging
import os
import sys
import threading
import time
from typing import Any

from livedance.control.mapping import CC_PARAMS, CcBinding, Mapping, NoteBinding
from livedance.control.params import ACTIONS, PARAMS
from livedance.errors import InputError
from livedance.resource import Closing
from livedance.throttle import ThrottledLog

log = logging.getLogger(__name__)


def rtmidi_api(api: str = "") -> int:
    """python-rtmidi's API constant for a name such as UNIX_JACK or LINUX_ALSA; empty picks
    the platform default, or JACK MIDI where Linux has no ALSA sequencer (containers)."""
    try:
        import rtmidi
    except ImportError:
        raise InputError(
            "MIDI needs the python-rtmidi package (pip install python-rtmidi)"
        ) from None
    if not api and sys.platform.startswith("linux") and not os.path.exists("/dev/snd/seq"):
        api = "UNIX_JACK"
    if not api:
        return rtmidi.API_UNSPECIFIED
    const = getattr(rtmidi, f"API_{api.upper()}", None)
    compiled = rtmidi.get_compiled_api()
    if const is None or const not in compiled:
        names = ", ".join(rtmidi.get_api_name(a) for a in compiled)
        raise InputError(f"[midi] api {api!r}: not available; this rtmidi has: {names}")
    return const


def _midi_in(api: str):  # rtmidi.MidiIn
    import rtmidi

    try:
        return rtmidi.MidiIn(rtapi=rtmidi_api(api), name="livedance", queue_size_limit=4096)
    except rtmidi.SystemError as exc:  # no MIDI system (JACK not running, no sequencer)
        raise InputError(f"MIDI ({api or 'default API'}) is not available: {exc}") from None


def list_ports(api: str = "") -> list[str]:
    try:
        mi = _midi_in(api)
    except InputError as exc:
        log.debug("no MIDI ports: %s", exc)
        return []
    try:
        return list(mi.get_ports())
    finally:
        mi.delete()


def find_port(spec: str, ports: list[str]) -> str:
    hits = [p for p in ports if spec.lower() in p.lower()]
    if not hits:
        listing = "; ".join(ports) if ports else "none found"
        raise InputError(f"MIDI input {spec!r}: no port name contains it; ports: {listing}")
    return hits[0]


class MidiInput(Closing):
    """Opens the port whose name contains `spec`, maps its messages onto `show`
    (ShowControl) and, with `clock`, feeds MIDI clock into `tempo` (ExternalTempo)."""

    def __init__(
        self,
        spec: str,
        mapping: Mapping,
        show: Any,
        tempo: Any = None,
        clock: bool = False,
        api: str = "",
        poll_s: float = 1.0,
    ) -> None:
        self.spec, self.mapping, self.show, self.tempo = spec, mapping, show, tempo
        self.clock = clock
        self.api = api
        self.poll_s = poll_s
        self.port_name = find_port(spec, list_ports(api))
        self.port = None
        self._clock_t = 0.0  # message time (s) on the MIDI driver's clock
        self.lost = False
        self.reopened = 0
        self.received = 0
        self.ignored = 0
        self._warn = ThrottledLog(log)  # a flood of bad messages warns once a second
        self._stop = threading.Event()
        self._open(self.port_name)
        self._thread = threading.Thread(target=self._supervise, name="livedance-midi", daemon=True)

    def start(self) -> MidiInput:
        self._thread.start()
        return self

    def _open(self, name: str) -> None:
        mi = _midi_in(self.api)
        ports = list(mi.get_ports())
        if name not in ports:
            mi.delete()
            raise InputError(f"MIDI input {name!r} went away before it could be opened")
        mi.ignore_types(sysex=True, timing=not self.clock, active_sense=True)
        mi.open_port(ports.index(name))
        # Polled from our thread, not a callback: a callback would make rtmidi's driver
        # thread (JACK's process thread) wait for the interpreter lock, stalling the
        # driver and bunching the timestamps; queued messages keep the driver's times.
        self.port = mi
        self.port_name = name
        log.info("MIDI input: %s", name)

    def _on_raw(self, event, data=None) -> None:  # rtmidi thread
        import mido

        raw, delta = event
        # The driver's delta times, not arrival times: the callback may be delayed by a
        # busy interpreter, the timestamps are not.
        self._clock_t += delta
        try:
            msg = mido.Message.from_bytes(raw)
        except ValueError:
            self.ignored += 1
            return
        self._on(msg, self._clock_t)

    def _on(self, msg, t: float | None = None) -> None:  # mido Message
        self.received += 1
        msg_time = t
        try:
            t = msg.type
            if t == "control_change":
                b = self.mapping.find_cc(msg.channel, msg.control)
                if b is not None:
                    self.show.set(b.param, b.value(msg.value))
            elif t == "note_on" and msg.velocity > 0:
                n = self.mapping.find_note(msg.channel, msg.note)
                if n is not None:
                    self.show.action(n.action)
            elif self.clock and self.tempo is not None:
                if t == "clock":
                    self.tempo.clock(msg_time)
                elif t == "start":
                    self.tempo.start()
                elif t == "stop":
                    self.tempo.stop()
                elif t == "continue":
                    self.tempo.cont()
        except (ValueError, KeyError) as exc:
            self.ignored += 1
            self._warn("ignored", "ignored MIDI %s: %s (%d so far)", msg, exc, self.ignored)
        except Exception:  # noqa: BLE001 - a control failing never stops the show (logged)
            self.ignored += 1
            self._warn("failed", "MIDI message %s failed", msg, exc_info=True)

    def _read(self) -> int:
        p = self.port
        n = 0
        while p is not None:
            try:
                ev = p.get_message()
            except Exception:  # noqa: BLE001 - the port went away under us
                return n
            if ev is None:
                return n
            self._on_raw(ev)
            n += 1
        return n

    def _supervise(self) -> None:
        next_check = time.monotonic() + self.poll_s
        while not self._stop.is_set():
            if not self._read():
                self._stop.wait(0.003)
            if time.monotonic() < next_check:
                continue
            next_check = time.monotonic() + self.poll_s
            names = list_ports(self.api)
            if not self.lost and self.port_name not in names:
                self.lost = True
                log.warning(
                    "MIDI input %s lost; the show goes on, reopening when it is back",
                    self.port_name,
                )
                self._close_port()
            elif self.lost:
                hits = [n for n in names if self.spec.lower() in n.lower()]
                if hits:
                    try:
                        self._open(hits[0])
                        self.lost = False
                        self.reopened += 1
                        log.warning("MIDI input %s reopened", hits[0])
                    except Exception as exc:  # noqa: BLE001 - try again next poll
                        log.debug("reopening MIDI input failed: %s", exc)

    def _close_port(self) -> None:
        p, self.port = self.port, None
        if p is not None:
            try:
                p.close_port()
                p.delete()
            except Exception:  # noqa: BLE001 - already gone
                pass

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=3)
        self._close_port()


def learn(
    spec: str, target: str, mapping: Mapping, api: str = "", timeout: float = 30.0, out=print
) -> tuple[Mapping, str]:
    """Wait for the first CC (target is a parameter) or note-on (an action) on the port
    and bind it; returns the updated mapping and a description."""

    if target not in CC_PARAMS and target not in ACTIONS:
        raise InputError(
            f"midi learn {target!r}: not a parameter ({', '.join(CC_PARAMS)}) "
            f"or an action ({', '.join(ACTIONS)})"
        )
    import mido

    want_cc = target in CC_PARAMS
    name = find_port(spec, list_ports(api))
    got: list = []
    event = threading.Event()

    def on(ev, data=None) -> None:
        try:
            msg = mido.Message.from_bytes(ev[0])
        except ValueError:
            return
        if (want_cc and msg.type == "control_change") or (
            not want_cc and msg.type == "note_on" and msg.velocity > 0
        ):
            got.append(msg)
            event.set()

    port = _midi_in(api)
    port.open_port(list(port.get_ports()).index(name))
    port.set_callback(on)
    try:
        out(
            f"listening on {name}: move the control for {target} "
            f"({'a knob or fader' if want_cc else 'a pad or key'}) ..."
        )
        if not event.wait(timeout):
            raise InputError(f"midi learn: nothing received from {name} in {timeout:g} s")
    finally:
        port.cancel_callback()
        port.close_port()
        port.delete()
    msg = got[0]
    if want_cc:
        p = PARAMS[target]
        mapping.cc = [c for c in mapping.cc if c.param != target and c.cc != msg.control]
        mapping.cc.append(CcBinding(msg.control, target, p.lo, p.hi, msg.channel))
        what = f"CC {msg.control} (channel {msg.channel}) -> {target}"
    else:
        mapping.note = [n for n in mapping.note if n.action != target and n.note != msg.note]
        mapping.note.append(NoteBinding(msg.note, target, msg.channel))
        what = f"note {msg.note} (channel {msg.channel}) -> {target}"
    return mapping, what
