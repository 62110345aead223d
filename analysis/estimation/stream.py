"""PMU frames over the network: channel layout, publisher with faults, receiver, time alignment.

Layout (:class:`StreamLayout`)
------------------------------
The PMU at bus ``p`` of a :class:`~analysis.estimation.pmu.MeasurementModel` becomes one
C37.118 PMU block with ``IDCODE = p`` (bus numbers are 1..65534), station ``BUS<p>`` and the
phasors ``V@p`` (bus voltage, from the ``theta@p`` and ``V@p`` channels) and ``I@p-q`` (each
branch current leaving ``p``, from ``Ir@p-q`` and ``Ii@p-q``), in the model's channel order.
The case carries no base kV, so the values on the wire are per unit: float32 phasors as they
are, int16 phasors with a PHUNIT factor chosen per channel from the largest magnitude of the
record (``factor = max(1e-5, 1.25 max|phasor| / 32767)`` pu per bit).  ``mode="pmu"`` gives one
stream per PMU (stream IDCODE = PMU IDCODE); ``mode="pdc"`` one stream ``pdc_idcode`` carrying
every PMU block.

Publisher (:class:`Publisher`)
------------------------------
Sends CFG-2 then data frames at ``rate`` frames/s of stream time, ``speed`` times faster than
real time (``speed=inf``: as fast as the socket takes them), over TCP (one connection per
stream to the receiver) or UDP (one socket per stream; CFG-2 repeated every ``cfg_every`` s),
with the faults of :class:`Faults` drawn from one seeded generator.  It answers command
frames (CFG-1/2 request, transmission off/on) on TCP.

Receiver (:class:`Receiver`) and aligner (:class:`Aligner`)
-----------------------------------------------------------
The receiver listens on ``HOST:PORT`` (TCP: accepts up to ``max_connections``; UDP: one
datagram is one or more whole frames), cuts bytes into frames (:class:`~analysis.estimation.c37118.Framer`),
checks each frame against the configuration in force (:class:`Ingest`) and hands each PMU's
values to the aligner, keyed by the frame number ``k = round(t * rate)`` of the time tag ``t``.
The aligner emits snapshots in order of ``k``: a snapshot leaves as soon as every PMU has
reported, when the PMUs missing from it have sent frames a wait window newer, or when the
wait window has passed on the wall clock while no socket has data waiting (the rules are in
:class:`Aligner`): then the PMUs missing are NaN in it, and a snapshot that no PMU reported is
emitted empty (``predicted``); a stalled stream gives one predicted snapshot per frame period
(``1 / (rate * speed)`` wall seconds) after the wait window, at most ``max_predicted`` in a
row.  A frame for a snapshot already emitted is *late* (counted, dropped); a second frame of
one PMU for one snapshot a *duplicate*; a time tag more than ``skew_tolerance`` frames off the
grid is *skewed*.  A TCP stream running more than :attr:`Receiver.ahead` frames ahead of the
oldest pending snapshot is not read until the others catch up, so TCP flow control holds its
sender (the kernel buffers of the connections grow unevenly under load).

Bad input never raises out of the receiver: CRC, size, unknown IDCODE, data before any
configuration, a configuration whose channels differ from the layout, a STAT marking the data
invalid are counted in :attr:`Ingest.errors` per kind, the first of each kind is logged with
its IDCODE, and the PMU concerned is a missing measurement.  The receiver's sockets are
non-blocking behind a ``select`` with a timeout, the publisher's have timeouts, and
:meth:`Receiver.run` stops after ``max_snapshots``, ``max_seconds`` or ``idle_timeout`` seconds
without a byte.
"""
from __future__ import annotations

import cmath
import heapq
import logging
import math
import selectors
import socket
import time
from dataclasses import dataclass, replace

import numpy as np

from analysis.estimation.c37118 import (
    CMD_CFG1,
    CMD_CFG2,
    CMD_CFG3,
    CMD_OFF,
    CMD_ON,
    FRAME_DATA,
    CommandFrame,
    ConfigFrame,
    DataDecoder,
    DataEncoder,
    FrameError,
    Framer,
    HeaderFrame,
    PmuConfig,
    PmuData,
    Stat,
    TimeTag,
    decode_frame,
    encode_command,
    encode_config,
    encode_data,
    phasor_words,
)
from cases.errors import BadInputError

__all__ = ["StreamLayout", "Faults", "Publisher", "Ingest", "Snapshot", "Aligner", "Receiver", "parse_address",
           "ERROR_KINDS"]

log = logging.getLogger(__name__)

#: Kinds of bad input counted by :class:`Ingest`.
ERROR_KINDS = ("crc", "size", "sync", "type", "unknown_idcode", "no_config", "channels", "config", "stat",
               "late", "duplicate", "skew", "unsupported", "overflow")


def parse_address(text: str, what: str = "--listen") -> tuple[str, int]:
    """``HOST:PORT`` -> (host, port); port 0 means any free port."""
    host, sep, port = str(text).rpartition(":")
    if not sep or not host:
        raise BadInputError(f"{what} {text!r}: expected HOST:PORT, e.g. 127.0.0.1:4712")
    try:
        p = int(port)
    except ValueError:
        raise BadInputError(f"{what} {text!r}: port {port!r} is not an integer") from None
    if not 0 <= p <= 65535:
        raise BadInputError(f"{what} {text!r}: port {p} outside 0..65535")
    return host, p


# ---------------------------------------------------------------------------------- layout
class StreamLayout:
    """Map between a measurement model's channel vector and C37.118 PMU blocks (module docstring).

    Parameters
    ----------
    model : MeasurementModel
    rate : int
        Frames per second (DATA_RATE).
    phasor_format : {"float", "int"}
    polar : bool
        Phasors on the wire in polar (True) or rectangular form.
    mode : {"pmu", "pdc"}
    pdc_idcode : int
    scale : array (m,), optional
        Largest magnitude per channel, for the int16 PHUNIT factors.
    """

    def __init__(self, model, *, rate: int = 100, phasor_format: str = "float", polar: bool = True,
                 mode: str = "pmu", pdc_idcode: int = 65000, scale=None, time_base: int = 1_000_000):
        if phasor_format not in ("float", "int"):
            raise BadInputError(f"phasor_format = {phasor_format!r}, must be 'float' or 'int'")
        if mode not in ("pmu", "pdc"):
            raise BadInputError(f"mode = {mode!r}, must be 'pmu' (one stream per PMU) or 'pdc' (one stream)")
        if not (isinstance(rate, int) and 1 <= rate <= 32767):
            raise BadInputError(f"rate = {rate!r} frames/s, must be an integer in 1..32767")
        self.model, self.rate, self.mode, self.pdc_idcode = model, rate, mode, pdc_idcode
        self.time_base = time_base
        ch = {name: i for i, name in enumerate(model.channels)}
        self.m = model.n_measurements
        self.idcodes, self.names, self.v_index, self.i_index = [], [], [], []
        for b in model.pmu_set.buses:
            currents = [c[3:] for c in model.channels if c.startswith(f"Ir@{b}-")]
            self.idcodes.append(int(b))
            self.names.append((f"V@{b}",) + tuple(f"I@{c}" for c in currents))
            self.v_index.append((ch[f"theta@{b}"], ch[f"V@{b}"]))
            self.i_index.append(np.array([[ch[f"Ir@{c}"], ch[f"Ii@{c}"]] for c in currents], np.int64).reshape(-1, 2))
        self.slot_of = {idc: k for k, idc in enumerate(self.idcodes)}
        self.n_pmus = len(self.idcodes)
        #: channel indices of each PMU's values, in the order of :meth:`values_of`
        self.channels_of = [np.concatenate([[va, vm], ii[:, 0], ii[:, 1]]).astype(np.int64)
                            for (va, vm), ii in zip(self.v_index, self.i_index)]
        factors = []
        for k in range(self.n_pmus):
            if scale is None:
                factors.append((5e-5,) * len(self.names[k]))
                continue
            scale = np.asarray(scale, float)
            va, vm = self.v_index[k]
            mags = [scale[vm]] + [float(np.hypot(scale[r], scale[i])) for r, i in self.i_index[k]]
            factors.append(tuple(max(1e-5, math.ceil(1.25 * mg / 32767 / 1e-5) * 1e-5) for mg in mags))
        self.pmu_configs = [PmuConfig(f"BUS{idc}", idc, self.names[k], polar=polar,
                                      phasor_float=phasor_format == "float", analog_float=True, freq_float=True,
                                      phasor_current=(False,) + (True,) * (len(self.names[k]) - 1),
                                      phasor_factor=factors[k])
                            for k, idc in enumerate(self.idcodes)]

    @classmethod
    def for_frames(cls, model, frames, **kw) -> "StreamLayout":
        """Layout whose int16 factors cover the largest |value| of ``frames`` (T, m)."""
        scale = np.nanmax(np.abs(np.asarray(frames, float)), axis=0)
        return cls(model, scale=np.where(np.isfinite(scale), scale, 1.0), **kw)

    def configs(self, pmu_configs=None) -> list[ConfigFrame]:
        """CFG-2 of every stream: one per PMU, or one PDC configuration."""
        pcs = list(pmu_configs or self.pmu_configs)
        if self.mode == "pdc":
            return [ConfigFrame(self.pdc_idcode, tuple(pcs), self.time_base, self.rate)]
        return [ConfigFrame(p.idcode, (p,), self.time_base, self.rate) for p in pcs]

    def phasors_of(self, z: np.ndarray, k: int) -> np.ndarray | None:
        """Complex phasors of PMU ``k`` from a channel vector; None when any of them is NaN."""
        va, vm = self.v_index[k]
        ii = self.i_index[k]
        ph = np.concatenate([[z[vm] * np.exp(1j * z[va])], z[ii[:, 0]] + 1j * z[ii[:, 1]]])
        return None if not np.all(np.isfinite(ph)) else ph

    def values_of(self, phasors: np.ndarray, k: int) -> np.ndarray:
        """Channel values of PMU ``k`` (order of ``channels_of[k]``) from its phasors."""
        nc = phasors.size - 1
        out = np.empty(2 + 2 * nc)
        v = complex(phasors[0])
        out[0], out[1] = cmath.phase(v), abs(v)
        out[2:2 + nc] = phasors.real[1:]
        out[2 + nc:] = phasors.imag[1:]
        return out


# ---------------------------------------------------------------------------------- faults
@dataclass(frozen=True)
class Faults:
    """Faults the publisher injects (probabilities per data frame and stream; at most one fault
    per frame, so the probabilities add up to at most 1).

    ``loss``: frame not sent; ``duplicate``: sent twice; ``reorder``: held back and sent after
    the next frame of its stream; ``delay``/``delay_s``: sent ``delay_s`` seconds (stream
    time) late; ``corrupt``: one byte flipped (bad CRC); ``skew``: ``{IDCODE: seconds}`` added to
    that PMU's time tags; ``stall``: ``(first frame, frames)`` of silence on every stream;
    ``config_change_at``: frame at which every stream switches its phasor format (float <-> int)
    and increments CFGCNT, STAT bit 10 set during the second before; ``channel_change_at``: frame
    at which the configuration drops each PMU's last phasor (a bad configuration);
    ``seed``: the generator.
    """

    loss: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay: float = 0.0
    delay_s: float = 0.05
    corrupt: float = 0.0
    skew: tuple = ()
    stall: tuple | None = None
    config_change_at: int | None = None
    channel_change_at: int | None = None
    seed: int = 0

    def __post_init__(self):
        for name in ("loss", "duplicate", "reorder", "delay", "corrupt"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise BadInputError(f"fault {name} = {p}, must be a probability in [0, 1]")
        total = self.loss + self.duplicate + self.reorder + self.delay + self.corrupt
        if total > 1.0:
            raise BadInputError(f"fault probabilities add up to {total:g} > 1 (one fault per frame at most)")
        if self.delay_s < 0:
            raise BadInputError(f"fault delay_s = {self.delay_s} s, must be >= 0")
        if isinstance(self.skew, dict):
            object.__setattr__(self, "skew", tuple(sorted(self.skew.items())))


# ---------------------------------------------------------------------------------- publisher
class Publisher:
    """Publish ``frames`` (T, m; NaN = PMU frame lost) as C37.118 streams (module docstring).

    Parameters
    ----------
    layout : StreamLayout
    frames : array (T, m)
        Channel vectors; frame ``k`` carries time tag ``t0 + k / rate``.  With ``n_frames > T``
        the record repeats (time tags keep increasing).
    host, port : destination; protocol : {"tcp", "udp"}
    speed : float
        Stream seconds per wall second (``inf``: no pacing).
    t0 : float
        Time tag of frame 0 (s since 1970; default: now, whole second).
    faults : Faults
    """

    def __init__(self, layout: StreamLayout, frames, *, host: str = "127.0.0.1", port: int, protocol: str = "tcp",
                 speed: float = 1.0, t0: float | None = None, faults: Faults = Faults(), n_frames: int | None = None,
                 cfg_every: float = 1.0, connect_timeout: float = 5.0):
        if protocol not in ("tcp", "udp"):
            raise BadInputError(f"protocol = {protocol!r}, must be 'tcp' or 'udp'")
        if not speed > 0:
            raise BadInputError(f"speed = {speed}, must be > 0 (inf: as fast as possible)")
        self.layout, self.frames = layout, np.asarray(frames, float)
        if self.frames.ndim != 2 or self.frames.shape[1] != layout.m:
            raise BadInputError(f"frames have shape {self.frames.shape}, expected (T, {layout.m})")
        self.host, self.port, self.protocol, self.speed = host, port, protocol, speed
        self.t0 = float(math.floor(time.time())) if t0 is None else float(t0)
        self.faults = faults
        self.n_frames = len(self.frames) if n_frames is None else int(n_frames)
        self.cfg_every, self.connect_timeout = cfg_every, connect_timeout
        self.rng = np.random.default_rng(faults.seed)
        self.configs = layout.configs()
        self.sent = {"data": 0, "config": 0, "lost": 0, "duplicate": 0, "reordered": 0, "delayed": 0,
                     "corrupted": 0, "bytes": 0}
        self._skew = dict(faults.skew)
        self._table_cache: dict = {}
        self._prepared: dict = {}
        self._stat_change = Stat.build(config_change=True).word
        self._stat_absent = Stat.build(data_error=2).word
        self._socks: list[socket.socket] = []
        self._on = []

    # -- frame building
    def _configs_at(self, k: int) -> list[ConfigFrame]:
        f = self.faults
        cfgs = self.configs
        if f.config_change_at is not None and k >= f.config_change_at:
            cfgs = [replace(c, pmus=tuple(replace(p, phasor_float=not p.phasor_float, cfgcnt=p.cfgcnt + 1)
                                          for p in c.pmus)) for c in cfgs]
        if f.channel_change_at is not None and k >= f.channel_change_at:
            cfgs = [replace(c, pmus=tuple(replace(p.first_phasors(p.n_phasors - 1), cfgcnt=p.cfgcnt + 1)
                                          for p in c.pmus)) for c in cfgs]
        return cfgs

    def _tables(self, p: PmuConfig):
        """Words of PMU ``p`` for every frame of the record, computed once per format:
        (phasor words per frame, FREQ per frame, missing per frame) as Python lists."""
        key = (p.idcode, p.polar, p.phasor_float, p.n_phasors, p.phasor_factor, p.phasor_angle_offset)
        hit = self._table_cache.get(key)
        if hit is None:
            lay, Z = self.layout, self.frames
            slot = lay.slot_of[p.idcode]
            va, vm = lay.v_index[slot]
            ii = lay.i_index[slot]
            ph = np.column_stack([Z[:, vm] * np.exp(1j * Z[:, va]), Z[:, ii[:, 0]] + 1j * Z[:, ii[:, 1]]])
            ph = ph[:, :p.n_phasors]
            missing = ~np.isfinite(ph).all(axis=1)
            words = phasor_words(p, np.where(missing[:, None], 0.0, ph))
            dth = np.remainder(Z[:, va] - np.roll(Z[:, va], 1) + np.pi, 2 * np.pi) - np.pi
            freq = p.fnom + np.nan_to_num(dth) * lay.rate / (2 * np.pi)
            hit = (words.tolist(), freq.tolist(), missing.tolist(), [0] * words.shape[1])
            self._table_cache[key] = hit
        return hit

    def _data(self, cfg: ConfigFrame, k: int) -> bytes | None:
        """Frame ``k`` of stream ``cfg`` from the precomputed words (same bytes as :meth:`_encode`)."""
        if any(not p.freq_float or p.n_analogs or p.n_digitals for p in cfg.pmus):
            return self._encode(cfg, k, self.frames[k % len(self.frames)], self.frames[(k - 1) % len(self.frames)])
        prep = self._prepared.get(id(cfg))
        if prep is None or prep[0] is not cfg:        # once per configuration object
            prep = (cfg, DataEncoder(cfg), [self._tables(p) for p in cfg.pmus],
                    next((self._skew[p.idcode] for p in reversed(cfg.pmus) if p.idcode in self._skew), 0.0))
            if len(self._prepared) > 4 * len(self.configs) + 16:
                self._prepared.clear()
            self._prepared[id(cfg)] = prep
        _, enc, tables, skew = prep
        j, rate = k % len(self.frames), self.layout.rate
        change = self.faults.config_change_at
        ok_stat = self._stat_change if change is not None and change - rate <= k < change else 0
        vals = []
        for words, freq, missing, zeros in tables:
            if missing[j]:
                if len(tables) == 1:
                    return None
                vals.append(self._stat_absent)
                vals.extend(zeros)
            else:
                vals.append(ok_stat)
                vals.extend(words[j])
            vals.append(freq[j])
            vals.append(0.0)
        return enc.encode(TimeTag.at(self.t0 + k / rate + skew, cfg.time_base), vals)

    def _encode(self, cfg: ConfigFrame, k: int, z: np.ndarray, zp: np.ndarray) -> bytes | None:
        lay, rate = self.layout, self.layout.rate
        change = self.faults.config_change_at
        blocks, skew = [], 0.0
        for p in cfg.pmus:
            slot = lay.slot_of[p.idcode]
            ph = lay.phasors_of(z, slot)
            if ph is None:
                if len(cfg.pmus) == 1:
                    return None
                ph = np.zeros(len(lay.names[slot]), complex)
                stat = Stat.build(data_error=2)
            else:
                stat = Stat.build(config_change=change is not None and change - rate <= k < change)
            ph = ph[:p.n_phasors]
            va = lay.v_index[slot][0]
            dth = math.remainder(z[va] - zp[va], 2 * math.pi) if np.isfinite(z[va] - zp[va]) else 0.0
            blocks.append(PmuData(stat, ph, p.fnom + dth * rate / (2 * math.pi), 0.0))
            skew = self._skew.get(p.idcode, skew)
        t = TimeTag.at(self.t0 + k / rate + skew, cfg.time_base)
        return encode_data(cfg, t, blocks)

    def _draw(self) -> str | None:
        """At most one fault per data frame (so each can be counted at the receiver)."""
        f = self.faults
        u = self.rng.random()
        for name, p in (("lost", f.loss), ("duplicate", f.duplicate), ("reordered", f.reorder),
                        ("delayed", f.delay), ("corrupted", f.corrupt)):
            if u < p:
                return name
            u -= p
        return None

    # -- sockets
    def _open(self) -> None:
        for _ in self.configs:
            if self.protocol == "tcp":
                give_up = time.monotonic() + self.connect_timeout
                while True:                   # the receiver may still be starting: retry until the timeout
                    try:
                        s = socket.create_connection((self.host, self.port), timeout=self.connect_timeout)
                        break
                    except ConnectionRefusedError:
                        if time.monotonic() > give_up:
                            raise
                        time.sleep(0.1)
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                s.settimeout(self.connect_timeout)
            else:
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                s.settimeout(self.connect_timeout)
                s.connect((self.host, self.port))
            self._socks.append(s)
            self._on.append(True)

    def open(self) -> None:
        """Connect (TCP) or create the sockets (UDP) and send every stream's CFG-2."""
        self._open()
        self._last = None
        for i, c in enumerate(self.configs):
            self._send(i, encode_config(c))
            self.sent["config"] += 1

    def send_snapshot(self, k: int, z) -> None:
        """Send frame ``k`` of every stream now, from the channel vector ``z`` (no faults, no pacing;
        for a loop that produces frames as it goes).  Call :meth:`open` first."""
        z = np.asarray(z, float)
        zp = z if self._last is None else self._last
        for i, c in enumerate(self.configs):
            data = self._encode(c, k, z, zp)
            if data is not None and self._on[i]:
                self._send(i, data)
                self.sent["data"] += 1
        self._last = z

    def close(self) -> None:
        for s in self._socks:
            try:
                s.close()
            except OSError:
                pass
        self._socks.clear()

    def _send(self, i: int, data: bytes) -> None:
        try:
            self._socks[i].sendall(data) if self.protocol == "tcp" else self._socks[i].send(data)
            self.sent["bytes"] += len(data)
        except (BrokenPipeError, ConnectionResetError, ConnectionRefusedError):
            self._on[i] = False           # receiver gone; the run stops when all are off

    def _commands(self, cfgs) -> None:
        """Answer command frames waiting on the TCP sockets (non-blocking)."""
        if self.protocol != "tcp":
            return
        for i, s in enumerate(self._socks):
            try:
                s.setblocking(False)
                data = s.recv(4096)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError:
                self._on[i] = False
                continue
            finally:
                s.settimeout(self.connect_timeout)
            if not data:
                self._on[i] = False
                continue
            for raw in Framer().feed(data):
                try:
                    cmd = decode_frame(raw)
                except FrameError:
                    continue
                if isinstance(cmd, CommandFrame):
                    if cmd.command in (CMD_CFG1, CMD_CFG2, CMD_CFG3):
                        self._send(i, encode_config(replace(cfgs[i], kind=cmd.command - 3)))
                        self.sent["config"] += 1
                    elif cmd.command == CMD_OFF:
                        self._on[i] = False
                    elif cmd.command == CMD_ON:
                        self._on[i] = True

    def run(self, *, max_seconds: float = 3600.0) -> dict:
        """Send every frame; returns the counts in :attr:`sent`.  Bounded by ``max_seconds`` (wall)."""
        f, rate = self.faults, self.layout.rate
        self._open()
        try:
            heap: list = []
            seq = 0
            held: dict[int, bytes] = {}
            wall0 = time.perf_counter()
            cfgs = self._configs_at(0)
            for i, c in enumerate(cfgs):
                self._send(i, encode_config(c))
                self.sent["config"] += 1
            last_cfg_t = 0.0
            for k in range(self.n_frames):
                t_k = k / rate
                if time.perf_counter() - wall0 > max_seconds or not any(self._on):
                    break
                new = self._configs_at(k)
                resend = self.protocol == "udp" and t_k - last_cfg_t >= self.cfg_every
                if new != cfgs:                   # a configuration change: keep the objects otherwise
                    cfgs, resend = new, True
                if resend:
                    last_cfg_t = t_k
                    for i, c in enumerate(cfgs):
                        heapq.heappush(heap, (t_k, seq, i, encode_config(c)))
                        seq += 1
                        self.sent["config"] += 1
                if k % 8 == 0:
                    self._commands(cfgs)
                stalled = f.stall is not None and f.stall[0] <= k < f.stall[0] + f.stall[1]
                for i, c in enumerate(cfgs):
                    data = None if stalled else self._data(c, k)
                    fault = self._draw() if data is not None else "lost"
                    if fault == "lost":
                        self.sent["lost"] += 1
                        continue
                    if fault == "corrupted":
                        j = int(self.rng.integers(14, len(data) - 2))
                        data = data[:j] + bytes([data[j] ^ 0xFF]) + data[j + 1:]
                    elif fault == "reordered" and i not in held:
                        held[i] = data
                        self.sent["reordered"] += 1
                        continue
                    if fault in ("corrupted", "duplicate", "delayed"):
                        self.sent[fault] += 1
                    due = t_k + (f.delay_s if fault == "delayed" else 0.0)
                    for _ in range(2 if fault == "duplicate" else 1):
                        heapq.heappush(heap, (due, seq, i, data))
                        seq += 1
                    if i in held:                     # the held frame goes after this one
                        heapq.heappush(heap, (due, seq, i, held.pop(i)))
                        seq += 1
                # send everything due up to this frame's time, pacing against the wall clock
                while heap and heap[0][0] <= t_k:
                    due, _, i, data = heapq.heappop(heap)
                    if math.isfinite(self.speed):
                        wait = wall0 + due / self.speed - time.perf_counter()
                        if wait > 0:
                            time.sleep(wait)
                    if self._on[i]:
                        self._send(i, data)
                        if data[1] >> 4 & 7 == FRAME_DATA:
                            self.sent["data"] += 1
            for i, data in held.items():
                heapq.heappush(heap, (self.n_frames / rate, seq, i, data))
                seq += 1
            while heap:
                _, _, i, data = heapq.heappop(heap)
                if self._on[i]:
                    self._send(i, data)
                    if data[1] >> 4 & 7 == FRAME_DATA:
                        self.sent["data"] += 1
        finally:
            self.close()
        return dict(self.sent)


# ---------------------------------------------------------------------------------- ingest
@dataclass
class _Stream:
    config: ConfigFrame
    decoder: DataDecoder
    slots: list          # per PMU block: layout slot or None (unknown / bad channels)
    rate: int


class Ingest:
    """Frames in, per-PMU channel values out: the receiver's checks (module docstring).

    ``frame(raw)`` returns a list of ``(slot, key, values)`` (``values`` the channel values of
    PMU ``slot`` in the order of ``layout.channels_of[slot]``) and counts every rejected frame
    or PMU block in :attr:`errors`; ``error(kind, idcode, message)`` is the one place that
    counts and logs (first occurrence of a kind, with its IDCODE).
    """

    def __init__(self, layout: StreamLayout, *, skew_tolerance: float = 0.25):
        self.layout = layout
        self.skew_tolerance = skew_tolerance
        self.streams: dict[int, _Stream] = {}
        self.errors = {k: 0 for k in ERROR_KINDS}
        self.error_idcodes: dict[str, set] = {k: set() for k in ERROR_KINDS}
        self.frames = {"data": 0, "config": 0, "header": 0, "command": 0}
        self.config_changes = 0
        self.headers: dict[int, str] = {}
        self.requests: list[int] = []       # stream IDCODEs whose configuration should be requested

    def error(self, kind: str, idcode, message: str) -> None:
        self.errors[kind] += 1
        ids = self.error_idcodes[kind]
        if self.errors[kind] == 1:
            log.warning("C37.118 %s (IDCODE %s): %s; further %s errors are counted, not logged", kind, idcode,
                        message, kind)
        if len(ids) < 64:
            ids.add(idcode)

    def _config(self, cfg: ConfigFrame) -> None:
        lay = self.layout
        slots = []
        for p in cfg.pmus:
            slot = lay.slot_of.get(p.idcode)
            if slot is None:
                self.error("unknown_idcode", p.idcode, f"PMU {p.idcode} ({p.station!r}) in the configuration of "
                           f"stream {cfg.idcode} is not one of the {lay.n_pmus} PMUs of the layout")
            elif p.phasor_names != lay.names[slot]:
                self.error("channels", p.idcode, f"PMU {p.idcode}: configuration has {p.n_phasors} phasors "
                           f"{list(p.phasor_names[:4])}..., the layout expects {len(lay.names[slot])} "
                           f"{list(lay.names[slot][:4])}...; its data are treated as missing")
                slot = None
            slots.append(slot)
        old = self.streams.get(cfg.idcode)
        if old is not None and old.config != cfg:
            self.config_changes += 1
            log.info("stream %d: new configuration (CFGCNT %s)", cfg.idcode, [p.cfgcnt for p in cfg.pmus])
        if cfg.frames_per_second != lay.rate:
            self.error("config", cfg.idcode, f"stream {cfg.idcode}: DATA_RATE {cfg.data_rate}, the receiver "
                       f"aligns at {lay.rate} frames/s")
        self.streams[cfg.idcode] = _Stream(cfg, DataDecoder(cfg), slots, lay.rate)

    def frame(self, raw: bytes) -> list:
        kind = (raw[1] >> 4) & 7
        idcode = (raw[4] << 8) | raw[5]
        try:
            if kind == FRAME_DATA:
                return self._data(raw, idcode)
            obj = decode_frame(raw)
        except FrameError as exc:
            self.error(exc.kind if exc.kind in self.errors else "config", exc.idcode, str(exc))
            return []
        if isinstance(obj, ConfigFrame):
            self.frames["config"] += 1
            self._config(obj)
        elif isinstance(obj, HeaderFrame):
            self.frames["header"] += 1
            if len(self.headers) < 1024:
                self.headers[obj.idcode] = obj.text[:4096]
        else:
            self.frames["command"] += 1
        return []

    def _data(self, raw: bytes, idcode: int) -> list:
        st = self.streams.get(idcode)
        if st is None:
            self.error("no_config", idcode, f"data frame of stream {idcode} before any configuration frame")
            if len(self.requests) < 1024 and idcode not in self.requests:
                self.requests.append(idcode)
            return []
        time_tag, stats, phasors = st.decoder.decode_arrays(raw)
        self.frames["data"] += 1
        tb = st.config.time_base
        ticks = time_tag.soc * tb + time_tag.fracsec           # exact integers: no float rounding
        key = (2 * ticks * st.rate + tb) // (2 * tb)           # nearest frame number
        off = ticks * st.rate - key * tb                        # in 1/tb frames
        if abs(off) > self.skew_tolerance * tb:
            self.error("skew", idcode, f"stream {idcode}: time tag {ticks / tb:.6f} s is {off / tb:+.3f} frames "
                       f"off the {self.layout.rate} frames/s grid")
            return []
        out = []
        lay = self.layout
        for slot, stat, ph, p in zip(st.slots, stats, phasors, st.config.pmus):
            if slot is None:
                continue
            if stat >> 14:
                self.error("stat", p.idcode, f"PMU {p.idcode}: STAT 0x{stat:04X} marks the data invalid "
                           f"(data error {stat >> 14})")
                continue
            out.append((slot, key, lay.values_of(ph, slot)))
        return out


# ---------------------------------------------------------------------------------- alignment
@dataclass
class Snapshot:
    """One aligned frame: ``key = round(t * rate)``, channel vector ``z`` (NaN where missing),
    ``present`` (per PMU) and ``predicted`` (no PMU reported)."""

    key: int
    z: np.ndarray
    present: np.ndarray
    arrival: float = math.nan

    @property
    def predicted(self) -> bool:
        return not self.present.any()


class Aligner:
    """Align per-PMU values by frame number into :class:`Snapshot` s (module docstring).

    Snapshots leave in order of frame number ``k``.  The head snapshot leaves

    * as soon as every PMU has reported for it (complete);
    * when every PMU missing from it has moved on: it sent a frame at least
      ``horizon = ceil(wait * rate * speed)`` frames newer (the missing PMUs are NaN: partial;
      predicted when none reported);

    and, in :meth:`poll` (called by the receiver when no socket has data waiting, so a backlog
    in the socket buffers is never mistaken for a loss),

    * ``wait`` seconds after its first frame arrived (partial);
    * with no frame of its own, ``wait`` seconds after the first frame of a later snapshot
      arrived (it was lost: predicted);
    * with nothing pending at all (the stream stalls), at ``last + wait + j * period``, the
      ``j``-th frame after the last frame number seen, ``period = 1 / (rate * speed)`` wall
      seconds; at most ``max_predicted`` such snapshots in a row.

    Parameters
    ----------
    layout : StreamLayout
    wait : float
        Wait window, wall seconds.
    speed : float
        Stream seconds per wall second of the sender (the wall period of a frame during a stall).
    max_pending : int
        Snapshots held at most; beyond, the oldest leaves incomplete (counted ``overflow``).
    max_predicted : int
        Empty snapshots emitted in a row during a silence (default 5 s of frames).
    max_gap : int
        A time tag more than this many frames ahead of the next snapshot restarts the
        alignment there instead of emitting the frames in between.
    on_error : callable(kind, idcode, message)
        Counts ``late``, ``duplicate`` and ``overflow`` (default: :attr:`errors`).
    """

    def __init__(self, layout: StreamLayout, *, wait: float = 0.05, speed: float = 1.0, max_pending: int = 1000,
                 max_gap: int | None = None, max_predicted: int | None = None, errors: dict | None = None,
                 on_error=None):
        if not wait >= 0:
            raise BadInputError(f"wait window = {wait} s, must be >= 0")
        if not speed > 0:
            raise BadInputError(f"speed = {speed}, must be > 0")
        self.layout, self.wait = layout, wait
        self.period = 1.0 / (layout.rate * speed) if math.isfinite(speed) else 0.0
        self.max_pending = max_pending
        self.horizon = max(1, math.ceil(wait * layout.rate * speed)) if math.isfinite(speed) else max_pending
        self.seen = np.zeros(layout.n_pmus, np.int64)     # newest frame number per PMU
        self.max_gap = max_gap if max_gap is not None else 10 * layout.rate
        self.max_predicted = max_predicted if max_predicted is not None else 5 * layout.rate
        self.errors = errors if errors is not None else {k: 0 for k in ERROR_KINDS}
        self.on_error = on_error
        self.next_key: int | None = None
        self.pending: dict[int, Snapshot] = {}
        self.last_key: int | None = None          # highest frame number seen
        self.last_arrival = math.nan              # when a frame was last added
        self.blind = 0
        self.emitted = {"complete": 0, "partial": 0, "predicted": 0, "restarts": 0}
        self.reasons = {"complete": 0, "moved_on": 0, "deadline": 0, "overflow": 0, "flush": 0}

    def _count(self, kind: str, idcode, message: str) -> None:
        if self.on_error is not None:
            self.on_error(kind, idcode, message)
        else:
            self.errors[kind] += 1

    def add(self, slot: int, key: int, values: np.ndarray, now: float) -> list[Snapshot]:
        """Values of PMU ``slot`` for frame ``key`` arrived at wall time ``now``; returns the
        snapshots that leave."""
        idc = self.layout.idcodes[slot]
        if self.next_key is None:
            self.next_key = key
            self.seen[:] = key - 1
        if key < self.next_key:
            self._count("late", idc, f"PMU {idc}: frame {key} arrived after its snapshot left")
            return []
        out = []
        if key > self.next_key + self.max_gap:
            out += self.flush()
            self.next_key = key
            self.last_key = None
            self.seen[:] = key - 1
            self.emitted["restarts"] += 1
        snap = self.pending.get(key)
        if snap is None:
            snap = Snapshot(key, np.full(self.layout.m, np.nan), np.zeros(self.layout.n_pmus, bool), now)
            self.pending[key] = snap
        if snap.present[slot]:
            self._count("duplicate", idc, f"PMU {idc}: second frame for snapshot {key}")
            return out
        snap.z[self.layout.channels_of[slot]] = values
        snap.present[slot] = True
        self.last_arrival = now
        self.last_key = key if self.last_key is None else max(self.last_key, key)
        if key > self.seen[slot]:
            self.seen[slot] = key
        self.blind = 0
        while len(self.pending) > self.max_pending:
            self._count("overflow", idc, f"more than {self.max_pending} snapshots pending")
            out.append(self._pop("overflow"))
        while self.pending:
            head = self.pending.get(self.next_key)
            if head is not None and head.present.all():
                out.append(self._pop("complete"))
                continue
            if key < self.next_key + self.horizon:      # nobody can have moved on past the head yet
                break
            seen = self.seen if head is None else self.seen[~head.present]
            if np.all(seen >= self.next_key + self.horizon):
                out.append(self._pop("moved_on"))
            else:
                break
        return out

    def _pop(self, reason: str) -> Snapshot:
        self.reasons[reason] += 1
        k = self.next_key
        snap = self.pending.pop(k, None)
        if snap is None:
            snap = Snapshot(k, np.full(self.layout.m, np.nan), np.zeros(self.layout.n_pmus, bool))
        self.next_key = k + 1
        kind = "predicted" if snap.predicted else "complete" if snap.present.all() else "partial"
        self.emitted[kind] += 1
        return snap

    def deadline(self) -> float:
        """Wall time at which the head snapshot leaves whatever arrives (inf: never by itself)."""
        if self.next_key is None:
            return math.inf
        snap = self.pending.get(self.next_key)
        if snap is not None:
            return -math.inf if snap.present.all() else snap.arrival + self.wait
        if self.pending:
            return min(s.arrival for s in self.pending.values()) + self.wait
        if self.last_key is None or self.blind >= self.max_predicted:
            return math.inf
        return self.last_arrival + self.wait + (self.next_key - self.last_key) * self.period

    def _ready(self, now: float) -> list[Snapshot]:
        out = []
        while now >= self.deadline() and len(out) <= 10 * self.max_pending:
            if self.next_key not in self.pending and not self.pending:
                self.blind += 1
            out.append(self._pop("deadline"))
        return out

    def poll(self, now: float) -> list[Snapshot]:
        """Snapshots whose deadline has passed at wall time ``now`` (partial or predicted)."""
        return self._ready(now)

    def flush(self) -> list[Snapshot]:
        """Emit every pending snapshot in order (end of stream)."""
        out = []
        while self.pending:
            out.append(self._pop("flush"))
        return out


# ---------------------------------------------------------------------------------- receiver
class Receiver:
    """Listen on ``host:port`` (TCP or UDP), decode, check and align (module docstring).

    Parameters
    ----------
    layout : StreamLayout
        The PMUs expected (IDCODEs, phasor names, rate).
    on_snapshot : callable(Snapshot)
        Called for every snapshot, in order of frame number, from :meth:`run`'s thread.
    host, port : str, int
        Address to bind (port 0: any free port; the one chosen is :attr:`address`).
    protocol : {"tcp", "udp"}
    wait : float
        Wait window, wall seconds (:class:`Aligner`).
    speed : float
        The sender's stream seconds per wall second.
    max_snapshots : int
        :meth:`run` returns after this many snapshots.
    max_seconds : float
        ... or after this many wall seconds.
    idle_timeout : float
        ... or after this many seconds without a byte (counted from the first byte).
    max_connections : int, optional
        TCP connections accepted at most (default ``2 * n_pmus + 4``).
    request_config : bool
        On TCP, answer data that come before any configuration with a CFG-2 request.
    max_predicted : int, optional
        Predicted snapshots emitted in a row during a silence (default 5 s of frames).
    """

    def __init__(self, layout: StreamLayout, on_snapshot, *, host: str = "127.0.0.1", port: int = 0,
                 protocol: str = "tcp", wait: float = 0.05, speed: float = 1.0, max_snapshots: int = 10 ** 9,
                 max_seconds: float = 3600.0, idle_timeout: float = 2.0, max_connections: int | None = None,
                 request_config: bool = True, max_predicted: int | None = None):
        if protocol not in ("tcp", "udp"):
            raise BadInputError(f"protocol = {protocol!r}, must be 'tcp' or 'udp'")
        self.layout, self.on_snapshot, self.protocol = layout, on_snapshot, protocol
        self.ingest = Ingest(layout)
        self.aligner = Aligner(layout, wait=wait, speed=speed, max_predicted=max_predicted, errors=self.ingest.errors,
                               on_error=self.ingest.error)
        self.max_snapshots, self.max_seconds, self.idle_timeout = max_snapshots, max_seconds, idle_timeout
        self.max_connections = max_connections or 2 * layout.n_pmus + 4
        self.request_config = request_config
        self.snapshots = 0
        self.bytes = 0
        kind = socket.SOCK_STREAM if protocol == "tcp" else socket.SOCK_DGRAM
        self.sock = socket.socket(socket.AF_INET, kind)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        if protocol == "udp":
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind((host, port))
        if protocol == "tcp":
            self.sock.listen(self.max_connections)
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.connections = 0
        #: frames a TCP stream may run ahead of the oldest snapshot pending before it is not read
        #: (TCP flow control then holds the sender): the kernel buffers of the connections grow
        #: unevenly, and without this one stream could deliver thousands of frames ahead of another
        self.ahead = max(4 * self.aligner.horizon, 2 * layout.rate)
        self.aligner.max_pending = max(self.aligner.max_pending, 2 * self.ahead)
        self._conn_key: dict = {}

    def close(self) -> None:
        self.sock.close()

    def _deliver(self, snaps) -> bool:
        for s in snaps:
            self.on_snapshot(s)
            self.snapshots += 1
            if self.snapshots >= self.max_snapshots:
                return True
        return False

    def _frames(self, frames, now, conn=None) -> bool:
        newest = self._conn_key.get(conn, -1)
        for raw in frames:
            for slot, key, values in self.ingest.frame(raw):
                if key > newest:
                    newest = key
                if self._deliver(self.aligner.add(slot, key, values, now)):
                    return True
        if conn is not None:
            self._conn_key[conn] = newest
        if conn is not None and self.request_config and self.ingest.requests:
            for idc in self.ingest.requests:
                try:
                    conn.sendall(encode_command(idc, TimeTag.at(time.time(), 1_000_000), CMD_CFG2))
                except OSError:
                    pass
            self.ingest.requests.clear()
        return False

    def run(self) -> dict:
        sel = selectors.DefaultSelector()
        sel.register(self.sock, selectors.EVENT_READ, None)
        framers: dict = {}
        paused: set = set()
        t_start = time.perf_counter()
        last_byte = None
        done = False
        try:
            while not done:
                if paused and self.aligner.next_key is not None:       # resume streams the head caught up with
                    for conn in [c for c in paused if self._conn_key.get(c, -1) <= self.aligner.next_key + self.ahead]:
                        paused.discard(conn)
                        sel.register(conn, selectors.EVENT_READ, conn)
                now = time.perf_counter()
                if now - t_start > self.max_seconds:
                    break
                if last_byte is not None and now - last_byte > self.idle_timeout:
                    break
                timeout = min(0.05, max(0.0, self.aligner.deadline() - now))
                events = sel.select(timeout)
                for key, _ in events:
                    now = time.perf_counter()
                    if key.data is None and self.protocol == "tcp":
                        for _ in range(self.max_connections):       # every connection waiting
                            try:
                                conn, _ = self.sock.accept()
                            except (BlockingIOError, InterruptedError):
                                break
                            if len(framers) >= self.max_connections:
                                conn.close()
                                continue
                            conn.setblocking(False)
                            framers[conn] = Framer(on_error=self.ingest.error)
                            sel.register(conn, selectors.EVENT_READ, conn)
                            self.connections += 1
                        continue
                    if self.protocol == "udp":
                        for _ in range(256):
                            try:
                                data = self.sock.recv(65535)
                            except (BlockingIOError, InterruptedError):
                                break
                            last_byte = now
                            self.bytes += len(data)
                            fr = Framer(on_error=self.ingest.error)
                            frames = fr.feed(data)
                            if fr.buffered:
                                self.ingest.error("size", None, f"datagram of {len(data)} bytes ends inside a frame")
                            if self._frames(frames, now):
                                done = True
                                break
                        continue
                    conn = key.data
                    try:
                        data = conn.recv(4096)      # small reads: no PMU runs far ahead of the others
                    except (BlockingIOError, InterruptedError):
                        continue
                    except OSError:
                        data = b""
                    if not data:
                        sel.unregister(conn)
                        conn.close()
                        framers.pop(conn, None)
                        continue
                    last_byte = now
                    self.bytes += len(data)
                    if self._frames(framers[conn].feed(data), now, conn):
                        done = True
                        break
                    if self.aligner.next_key is not None and \
                            self._conn_key.get(conn, -1) > self.aligner.next_key + self.ahead:
                        sel.unregister(conn)          # this stream is ahead: let TCP hold it back
                        paused.add(conn)
                if not done and not events:         # sockets drained: deadlines may fire
                    done = self._deliver(self.aligner.poll(time.perf_counter()))
            if not done:
                self._deliver(self.aligner.flush())
        finally:
            for conn in list(framers):
                conn.close()
            sel.close()
            self._conn_key.clear()
            self.close()
        return self.summary()

    def summary(self) -> dict:
        ing = self.ingest
        return {"snapshots": self.snapshots, **{f"snapshots_{k}": v for k, v in self.aligner.emitted.items()},
                "released_by": dict(self.aligner.reasons),
                "frames": dict(ing.frames), "errors": {k: v for k, v in ing.errors.items() if v},
                "error_idcodes": {k: sorted(v, key=str) for k, v in ing.error_idcodes.items() if v},
                "config_changes": ing.config_changes, "bytes": self.bytes, "connections": self.connections}
