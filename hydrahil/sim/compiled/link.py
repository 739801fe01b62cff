"""The modelled link in the compiled loop: :class:`hydrahil.bus.link.CanLink`'s submitted frames,
transmit queues, arbitration and arrivals, on arrays of bounded size.

The bits of a frame are :func:`hydrahil.bus.link.data_frame_bits` itself, from the header
state :func:`~hydrahil.bus.link._classic_header` gives; the arbitration key is
``link._arbitration_key``'s. The (key, t, seq) comparison in :func:`run_bus` is a twin of
the tuple order ``CanLink._run_bus`` compares (one tuple comparison there, which a call
per frame would slow).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from hydrahil.bus.link import data_frame_bits
from hydrahil.jit import jitable

#: Pending frames the compiled link keeps at once (submitted, queued per node, arriving);
#: a run that needs more is left to the node engine.
CAPACITY = 256
# link scalars: ``lf`` floats and ``li`` ints
NOW, BUS_FREE = 0, 1
SEQ, QUEUED, N_SUB, N_ARR, DRAW, OVERFLOW, DROPPED, CORRUPTED, N_TX, BAIL = range(10)


class WireTables(NamedTuple):
    """What the link reads of each message (rows in the loop's message order) and its bit tables."""

    msg_header: np.ndarray    # (n, 4) _classic_header: bits, CRC-15 register, stuff bits, stuffing state
    msg_key: np.ndarray       # (n,) arbitration key
    msg_receives: np.ndarray  # (n,) bool: the other node listens to it
    crc15: np.ndarray         # link._CRC15
    stuff8: np.ndarray        # link._STUFF8
    stuff7: np.ndarray        # link._STUFF7


class LinkSettings(NamedTuple):
    """One run's :class:`~hydrahil.run_spec.LinkSpec` and its seeded draws."""

    bitrate: float       # [bit/s]
    latency: float       # [s]
    jitter: float        # [s]
    drop: float          # probability per frame
    corrupt: float       # probability per frame
    depth: int           # transmit queue depth per node, -1 unbounded
    draws: np.ndarray    # (frames, 4) uniform draws: drop, corrupt, jitter, bit
    draws_needed: bool   # drop, corrupt or jitter set (else no draws are read)


class LinkScratch(NamedTuple):
    """The link's working arrays (:func:`link_scratch`)."""

    lf: np.ndarray            # (2,) NOW, BUS_FREE [s]
    li: np.ndarray            # (10,) SEQ ... BAIL
    sub_f: np.ndarray         # (CAPACITY, 2) submitted frames: t [s], duration [s]
    sub_i: np.ndarray         # (CAPACITY, 5) seq, message, payload, draw, sender
    q_f: np.ndarray           # (2, CAPACITY, 2) transmit queue per node, columns of sub_f
    q_i: np.ndarray           # (2, CAPACITY, 5) columns of sub_i
    q_len: np.ndarray         # (2,) frames queued per node
    arr_f: np.ndarray         # (CAPACITY, 1) arriving frames: t [s]
    arr_i: np.ndarray         # (CAPACITY, 5) seq, receiver, message, payload, intact (1: not corrupted)
    last_arrival: np.ndarray  # (2,) last arrival per receiver [s]


def link_scratch() -> LinkScratch:
    """Fresh working arrays of the compiled link: an idle bus, nothing pending."""
    return LinkScratch(np.full(2, -math.inf), np.zeros(10, dtype=np.int64), np.empty((CAPACITY, 2)),
                       np.empty((CAPACITY, 5), dtype=np.int64), np.empty((2, CAPACITY, 2)),
                       np.empty((2, CAPACITY, 5), dtype=np.int64), np.zeros(2, dtype=np.int64),
                       np.empty((CAPACITY, 1)), np.empty((CAPACITY, 5), dtype=np.int64), np.full(2, -math.inf))


@jitable(inline=True)
def submit(node: int, m: int, payload: int, t: float, s: LinkScratch, wire: WireTables, link: LinkSettings,
           msg_length: np.ndarray) -> None:
    """:meth:`CanLink.submit` of a frame of message ``m`` by ``node`` from time ``t`` [s]."""
    lf, li, sub_f, sub_i = s.lf, s.li, s.sub_f, s.sub_i
    if t < lf[NOW]:
        if t < lf[NOW] - 1e-9:
            li[BAIL] = 1
            return
        t = lf[NOW]
    if li[N_SUB] >= CAPACITY:
        li[BAIL] = 1
        return
    header = wire.msg_header
    bits = data_frame_bits(payload, msg_length[m], header[m, 0], header[m, 1], header[m, 2], header[m, 3],
                           wire.crc15, wire.stuff8, wire.stuff7)
    draw = li[DRAW]
    if link.draws_needed and draw >= len(link.draws):
        li[BAIL] = 1
        return
    li[DRAW] = draw + 1
    li[SEQ] += 1
    k = li[N_SUB]
    sub_f[k, 0] = t
    sub_f[k, 1] = bits / link.bitrate
    sub_i[k, 0] = li[SEQ]
    sub_i[k, 1] = m
    sub_i[k, 2] = payload
    sub_i[k, 3] = draw
    sub_i[k, 4] = node
    li[N_SUB] = k + 1


@jitable(inline=True)
def first(n: int, times: np.ndarray, seqs: np.ndarray) -> int:
    """Index of the earliest of ``n`` pending entries by (time ``times[k, 0]``, sequence number
    ``seqs[k, 0]``); whole arrays, no column views (each view costs reference counting)."""
    best = 0
    for k in range(1, n):
        if times[k, 0] < times[best, 0] or (times[k, 0] == times[best, 0] and seqs[k, 0] < seqs[best, 0]):
            best = k
    return best


@jitable(inline=True)
def next_event(s: LinkScratch) -> float:
    """Time of the link's next event [s] (an arrival or a transmission start; inf: none)."""
    lf, li = s.lf, s.li
    n_arr = li[N_ARR]
    arrival = s.arr_f[first(n_arr, s.arr_f, s.arr_i), 0] if n_arr else math.inf
    if li[QUEUED]:
        start = lf[BUS_FREE]
    elif li[N_SUB]:
        k = first(li[N_SUB], s.sub_f, s.sub_i)
        start = s.sub_f[k, 0] if s.sub_f[k, 0] > lf[BUS_FREE] else lf[BUS_FREE]
    else:
        start = math.inf
    return start if start < arrival else arrival


@jitable(inline=True)
def run_bus(t_until: float, s: LinkScratch, wire: WireTables, link: LinkSettings, msg_length: np.ndarray,
            tx_times: np.ndarray) -> None:
    """:meth:`CanLink._run_bus`: every frame whose transmission starts by ``t_until`` [s] on the wire,
    its (start, end) [s] into ``tx_times``."""
    lf, li, sub_f, sub_i, q_f, q_i, q_len = s.lf, s.li, s.sub_f, s.sub_i, s.q_f, s.q_i, s.q_len
    arr_f, arr_i, last_arrival = s.arr_f, s.arr_i, s.last_arrival
    msg_key, msg_receives = wire.msg_key, wire.msg_receives
    depth, draws, draws_needed = link.depth, link.draws, link.draws_needed
    while True:
        start = lf[BUS_FREE]
        n_sub = li[N_SUB]
        if n_sub:
            k = first(n_sub, sub_f, sub_i)
            if not li[QUEUED] and sub_f[k, 0] > start:
                start = sub_f[k, 0]
        if start > t_until:
            return
        while li[N_SUB]:
            k = first(li[N_SUB], sub_f, sub_i)
            if sub_f[k, 0] > start:
                break
            node = sub_i[k, 4]
            if depth >= 0 and q_len[node] >= depth:
                li[OVERFLOW] += 1
            elif q_len[node] >= CAPACITY:
                li[BAIL] = 1
                return
            else:
                j = q_len[node]
                q_f[node, j, 0] = sub_f[k, 0]
                q_f[node, j, 1] = sub_f[k, 1]
                for c in range(5):
                    q_i[node, j, c] = sub_i[k, c]
                q_len[node] = j + 1
                li[QUEUED] += 1
            last = li[N_SUB] - 1  # remove entry k (order within the pool does not matter)
            sub_f[k, 0] = sub_f[last, 0]
            sub_f[k, 1] = sub_f[last, 1]
            for c in range(5):
                sub_i[k, c] = sub_i[last, c]
            li[N_SUB] = last
        if not li[QUEUED]:
            return
        # arbitration among the nodes' head frames: (key, t, seq), lowest wins, nodes in order; the key
        # is link._arbitration_key's (from the plan), the comparison CanLink._run_bus's tuple order
        winner = -1
        for node in range(2):
            if q_len[node]:
                if winner < 0:
                    winner = node
                else:
                    a, b = msg_key[q_i[node, 0, 1]], msg_key[q_i[winner, 0, 1]]
                    if a < b or (a == b and (q_f[node, 0, 0] < q_f[winner, 0, 0] or (
                            q_f[node, 0, 0] == q_f[winner, 0, 0] and q_i[node, 0, 0] < q_i[winner, 0, 0]))):
                        winner = node
        duration = q_f[winner, 0, 1]
        m, payload, draw = q_i[winner, 0, 1], q_i[winner, 0, 2], q_i[winner, 0, 3]
        for j in range(1, q_len[winner]):  # FIFO: shift the queue up
            q_f[winner, j - 1, 0] = q_f[winner, j, 0]
            q_f[winner, j - 1, 1] = q_f[winner, j, 1]
            for c in range(5):
                q_i[winner, j - 1, c] = q_i[winner, j, c]
        q_len[winner] -= 1
        li[QUEUED] -= 1
        # _transmit
        end = start + duration
        lf[BUS_FREE] = end
        if duration:
            n = li[N_TX]
            if n >= len(tx_times):
                li[BAIL] = 1
                return
            tx_times[n, 0] = start
            tx_times[n, 1] = end
            li[N_TX] = n + 1
        if draws_needed:
            u_drop, u_corrupt, u_jitter, u_bit = draws[draw, 0], draws[draw, 1], draws[draw, 2], draws[draw, 3]
        else:
            u_drop = u_corrupt = u_jitter = u_bit = 0.5
        if u_drop < link.drop:
            li[DROPPED] += 1
            continue
        length = msg_length[m]
        intact = 1
        if length and u_corrupt < link.corrupt:
            intact = 0
            li[CORRUPTED] += 1
            bit = int(u_bit * 8 * length)
            payload ^= (0x80 >> (bit & 7)) << (8 * (bit >> 3))
        arrival = end + link.latency + u_jitter * link.jitter
        receiver = 1 - winner
        t_arrive = arrival if arrival > last_arrival[receiver] else last_arrival[receiver]
        last_arrival[receiver] = t_arrive
        li[SEQ] += 1
        if not msg_receives[m]:
            continue  # a frame the other node does not listen to: it arrives and is not for it
        n = li[N_ARR]
        if n >= CAPACITY:
            li[BAIL] = 1
            return
        arr_f[n, 0] = t_arrive
        arr_i[n, 0] = li[SEQ]
        arr_i[n, 1] = receiver
        arr_i[n, 2] = m
        arr_i[n, 3] = payload
        arr_i[n, 4] = intact
        li[N_ARR] = n + 1
