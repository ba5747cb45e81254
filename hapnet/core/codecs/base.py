"""What every codec shares: frames, modes, the encoder interface and the ledger-checked decoder.

Stream semantics (DESIGN.md §2). An encoder takes one input sample per channel per step and, at
most once per step, emits a :class:`Frame`: the values the decoder outputs for the ``k`` samples
``first_sample … first_sample + k − 1`` of the sender's timeline, with the encoder's cumulative
input energy at the moment of sending. Within one step the order is fixed: the encoder absorbs the
sample and may emit, the frame is delivered, then the decoder plays that step's sample. So a frame
emitted at step ``n`` can affect output sample ``n`` onward and never earlier; with zero network
delay, raw's frame for sample ``n`` plays at ``n`` (``lead = 0``), iDS's and eDS's first play at
the step after they are sent (``lead = 1``).

Frames are aligned: ``first_sample`` is a multiple of ``k``, so the frame that covers output sample
``n`` has index ``n // k``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
import numpy.typing as npt

from hapnet.core.energy import EnergyLedger, FloatArray, accumulate_energy, sample_energy_j
from hapnet.errors import ConfigError, InputError

# The largest wave amplitude the core accepts, in √W. Physical waves are below ~1e4; the bound
# keeps every energy finite (Ts·x² and millions of such terms stay far below float64's 1.8e308).
MAX_ABS_WAVE = 1e100

ModeArray = npt.NDArray[np.uint8]


class FrameMode(IntEnum):
    """How an encoder chose a frame's value, per channel. Wire values; never renumber."""

    SAMPLE = 0
    """raw: the input sample itself."""
    MEAN = 1
    """iDS: the frame mean (eq. 18), possibly shrunk toward zero by rounding only."""
    ELS = 2
    """eDS: extrapolate-last-sample, criterion (15) held for the last input (eq. 20, case 1)."""
    PASSIVATED = 3
    """eDS: active passivation, a value reduced in energy so that (15) holds (eq. 20, case 2)."""
    DEADBAND = 4
    """db: the sample left the perceptual deadband."""
    EVENT = 5
    """edsev/edslin: sent early, the signal left the extrapolation (or the ledger cut it)."""
    HORIZON = 6
    """edsev/edslin: sent at the end of the longest horizon."""
    STATE = 7
    """mm command path: the operator's position and velocity, to be extrapolated."""
    MODEL = 8
    """mm reflection path: a model that changed by a perceptible step."""
    REFRESH = 9
    """mm reflection path: the model last sent, again (a lost update is repaired in time)."""
    KEEP = 10
    """mm: nothing new for this channel; the receiver keeps what it has (independent runs)."""


class HoldPolicy(IntEnum):
    """What the decoder plays for a sample no received frame covers (lost or late)."""

    HOLD = 0
    """Repeat the last reconstructed value, within the ledger's budget."""
    ZERO = 1
    """Play zero (no energy)."""


class Frame:
    """One encoded frame: what a packet carries for one path.

    A frame is held in one of two forms and read in either: the arrays the batch codecs build
    (``values`` of shape ``(width, *channels)``, ``energy_in_j``, ``modes``), or the flat floats
    and mode bytes that the tick kernel (:mod:`hapnet.core.tick`) and the wire decoder produce
    (:meth:`of_floats`, ``channels == (dof,)`` only). The other form is made on first use and
    kept, so a 1 kHz path that never asks for an array builds none (issue 26: numpy at the edges
    only). Read-only: every attribute is a property, and an array handed out must not be written.
    """

    __slots__ = ("_energy", "_first_sample", "_flat", "_flat_energy", "_modes", "_values")

    def __init__(
        self, first_sample: int, values: FloatArray, energy_in_j: FloatArray, modes: ModeArray
    ) -> None:
        self._first_sample = first_sample
        self._values: FloatArray | None = values
        self._energy: FloatArray | None = energy_in_j
        self._modes: ModeArray | bytes = modes
        self._flat: tuple[float, ...] | None = None
        self._flat_energy: tuple[float, ...] | None = None

    @classmethod
    def of_floats(
        cls,
        first_sample: int,
        values: tuple[float, ...],
        energy_in_j: tuple[float, ...],
        modes: bytes,
    ) -> Frame:
        """A frame of ``len(energy_in_j)`` channels from its flat floats: ``values`` row-major,
        ``width × dof`` of them, and one mode byte per channel. The caller has checked them
        (the wire decoder's refusals, or a tick encoder's own arithmetic)."""
        frame = cls.__new__(cls)
        frame._first_sample = first_sample
        frame._values = None
        frame._energy = None
        frame._modes = modes
        frame._flat = values
        frame._flat_energy = energy_in_j
        return frame

    @property
    def first_sample(self) -> int:
        """Index, on the sender's sample timeline, of the first output sample this frame
        covers."""
        return self._first_sample

    @property
    def values(self) -> FloatArray:
        """Parameters per channel, shape ``(values_per_frame, *channels)``."""
        if self._values is None:
            assert self._flat is not None and self._flat_energy is not None
            dof = len(self._flat_energy)
            flat = np.array(self._flat, dtype=np.float64)
            self._values = flat.reshape(len(self._flat) // dof, dof)
        return self._values

    @property
    def energy_in_j(self) -> FloatArray:
        """The encoder's cumulative input energy per channel when it sent this frame
        (monotonic)."""
        if self._energy is None:
            self._energy = np.array(self._flat_energy, dtype=np.float64)
        return self._energy

    @property
    def modes(self) -> ModeArray:
        """:class:`FrameMode` per channel."""
        if isinstance(self._modes, bytes):
            self._modes = np.frombuffer(self._modes, dtype=np.uint8).copy()
        return self._modes

    @property
    def dof(self) -> int:
        """The channels' first dimension (``channels[0]``)."""
        if self._flat_energy is not None:
            return len(self._flat_energy)
        assert self._energy is not None
        return int(self._energy.shape[0])

    @property
    def width(self) -> int:
        """Values per channel (``values.shape[0]``)."""
        if self._flat is not None:
            return len(self._flat) // self.dof
        assert self._values is not None
        return int(self._values.shape[0])

    @property
    def shapes(self) -> tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]]:
        """The shapes of :attr:`values`, :attr:`energy_in_j` and :attr:`modes`, without making
        the arrays of a frame in floats (the simulator sizes every frame it sends by them)."""
        modes = self._modes
        mode_shape = (len(modes),) if isinstance(modes, bytes) else modes.shape
        if self._values is not None and self._energy is not None:
            return self._values.shape, self._energy.shape, mode_shape
        # Made of floats (channels (dof,)), whichever array a reader has made since.
        assert self._flat is not None and self._flat_energy is not None
        dof = len(self._flat_energy)
        return (len(self._flat) // dof, dof), (dof,), mode_shape

    def flat_values(self) -> tuple[float, ...]:
        """Every value as floats, row-major: one sample's ``dof`` values after another (the
        wire's order)."""
        if self._flat is None:
            self._flat = tuple(np.ravel(self.values).tolist())
        return self._flat

    def energy_floats(self) -> tuple[float, ...]:
        """:attr:`energy_in_j` as floats, channel by channel."""
        if self._flat_energy is None:
            self._flat_energy = tuple(np.ravel(self.energy_in_j).tolist())
        return self._flat_energy

    def mode_bytes(self) -> bytes:
        """:attr:`modes` as one byte per channel (the wire's form)."""
        if isinstance(self._modes, bytes):
            return self._modes
        return np.ascontiguousarray(self._modes, dtype=np.uint8).tobytes()

    def __reduce__(self) -> tuple[object, ...]:
        return (Frame, (self.first_sample, self.values, self.energy_in_j, self.modes))

    def __repr__(self) -> str:
        return (
            f"Frame(first_sample={self.first_sample}, values={self.flat_values()!r}, "
            f"energy_in_j={self.energy_floats()!r}, modes={list(self.mode_bytes())!r})"
        )


@dataclass(frozen=True, slots=True)
class Emission:
    """A frame and the encoder step (input sample index) at which it was emitted."""

    step: int
    frame: Frame


def check_ratio(k: int) -> int:
    """Validate the compression ratio ``k`` (samples per frame)."""
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 1 <= int(k) <= 1_000_000:
        raise ConfigError("k", k, "an integer from 1 to 1000000 (samples per frame)")
    return int(k)


def check_sample_period(ts_s: float) -> float:
    """Validate the sample period ``Ts`` in seconds."""
    ts = float(ts_s)
    if not (math.isfinite(ts) and 0.0 < ts <= 1.0):
        raise ConfigError("ts_s", ts_s, "a sample period 0 < Ts <= 1 s (fs >= 1 Hz)")
    return ts


def check_channels(channels: tuple[int, ...]) -> tuple[int, ...]:
    """Validate the channel shape (``(dof,)`` or e.g. ``(dof, trials)``)."""
    if len(channels) == 0 or any(int(c) < 1 for c in channels):
        raise ConfigError("dof", channels, "one or more channels, each dimension >= 1")
    return tuple(int(c) for c in channels)


def check_samples(samples: npt.ArrayLike, channels: tuple[int, ...]) -> FloatArray:
    """Return ``samples`` as a float64 array of shape ``(n, *channels)`` or raise InputError.

    A 1-D array is taken as one sample when there is one channel dimension of that length.
    """
    x = np.asarray(samples, dtype=np.float64)
    if x.shape == channels:
        x = x[np.newaxis]
    if x.ndim != len(channels) + 1 or x.shape[1:] != channels:
        raise InputError(
            f"samples have shape {x.shape}; expected (n, {', '.join(map(str, channels))}) "
            f"for {channels} channel(s)"
        )
    # One reduction for both checks on the 1 kHz path (NaN fails the comparison too); the
    # detailed message is built only when something is wrong.
    if x.size and float(np.abs(x).max()) <= MAX_ABS_WAVE:
        return x
    if not np.all(np.isfinite(x)):
        bad = np.argwhere(~np.isfinite(x))[0]
        raise InputError(f"sample {tuple(int(i) for i in bad)} is {x[tuple(bad)]}; finite only")
    big = np.abs(x) > MAX_ABS_WAVE
    if big.any():
        bad = np.argwhere(big)[0]
        raise InputError(
            f"sample {tuple(int(i) for i in bad)} is {x[tuple(bad)]:.3g}; "
            f"allowed |x| <= {MAX_ABS_WAVE:g}"
        )
    return x


class Encoder(ABC):
    """The sending half of a codec for one wave path, over ``channels`` independent channels.

    Subclasses implement :meth:`_absorb`: take a validated chunk, update the state and return the
    emissions. :meth:`push` and :meth:`step` wrap it; a chunk of any size yields exactly the
    emissions the same samples would yield one at a time.
    """

    lead: int
    """``first_sample − step`` of every frame this codec emits (0 for raw, 1 for iDS and eDS)."""

    def __init__(self, k: int, channels: tuple[int, ...], ts_s: float) -> None:
        self.k = check_ratio(k)
        self.channels = check_channels(channels)
        self.ts_s = check_sample_period(ts_s)
        self.samples_in = 0
        self.energy_in_j: FloatArray = np.zeros(self.channels)
        # The decoder's output energy as it will be on an ideal channel (the criterion-15 mirror).
        self.energy_out_j: FloatArray = np.zeros(self.channels)

    def push(self, samples: npt.ArrayLike) -> list[Emission]:
        """Absorb a chunk of shape ``(n, *channels)``; return the frames emitted, in order."""
        x = check_samples(samples, self.channels)
        if x.shape[0] == 0:
            return []
        if x.shape[0] == 1:  # the daemons' tick: the same float additions, fewer temporaries
            energies = (self.energy_in_j + sample_energy_j(x[0], self.ts_s))[np.newaxis]
        else:
            energies = accumulate_energy(self.energy_in_j, x, self.ts_s)
        emissions = self._absorb(x, energies)
        self.energy_in_j = energies[-1].copy()
        self.samples_in += x.shape[0]
        return emissions

    def step(self, sample: npt.ArrayLike) -> Frame | None:
        """Absorb one sample (shape ``channels``); return the frame emitted, if any."""
        emissions = self.push(np.asarray(sample, dtype=np.float64)[np.newaxis])
        return emissions[0].frame if emissions else None

    @abstractmethod
    def _absorb(self, x: FloatArray, energies_j: FloatArray) -> list[Emission]:
        """Process validated samples ``x``; ``energies_j[i]`` is ``E_in`` after ``x[i]``.

        ``self.samples_in`` is still the index of ``x[0]``.
        """


Reconstruct = Callable[[Frame, npt.NDArray[np.int64]], FloatArray]

_HELD = np.ones(1, dtype=np.bool_)
_NOT_HELD = np.zeros(1, dtype=np.bool_)
_HELD.flags.writeable = _NOT_HELD.flags.writeable = False  # shared by every one-sample result


def hold_values(frame: Frame, offsets: npt.NDArray[np.int64]) -> FloatArray:
    """Reconstruction of a one-value frame: that value at every offset (raw, iDS, eDS)."""
    return np.broadcast_to(frame.values[0], (offsets.shape[0], *frame.values.shape[1:])).copy()


@dataclass(frozen=True, slots=True)
class PlayResult:
    """What :meth:`Decoder.play` output for a run of samples."""

    values: FloatArray
    """Output wave, shape ``(count, *channels)``."""
    enforced: npt.NDArray[np.bool_]
    """Where the ledger scaled a sample down, same shape as ``values``."""
    held: npt.NDArray[np.bool_]
    """Per sample, True where no received frame covered it (lost or late)."""


@dataclass(slots=True)
class DecoderStats:
    """Counters of one decoder."""

    frames_stored: int = 0
    frames_duplicate: int = 0
    frames_late: int = 0
    frames_too_early: int = 0
    samples_played: int = 0
    samples_held: int = 0
    samples_enforced: int = 0
    samples_extrapolated: int = 0
    """Event codecs: samples between frames, played by continuing the latest frame (by design,
    not a loss; not counted as held)."""


class ReceiveOutcome(IntEnum):
    """What the decoder did with a received frame."""

    STORED = 0
    DUPLICATE = 1
    LATE = 2
    """Arrived after its first sample's playout; samples it still covers play, and its energy
    claim is kept either way."""
    TOO_EARLY = 3
    """Beyond the store's horizon; dropped, but its energy claim is kept."""


@dataclass(slots=True)
class Decoder:
    """The receiving half of every codec: a frame store, a hold policy and the energy ledger.

    :meth:`play` outputs sender samples in order. Each sample is the covering frame's
    reconstruction, or the held value when none arrived, and every sample passes the ledger
    (DESIGN.md §3), so cumulative output never exceeds the largest input energy the encoder has
    claimed, whatever the network did. Energy claims are kept from every authentic frame, late
    ones too: they were sent before now, so spending them cannot make the channel active.
    """

    k: int
    channels: tuple[int, ...]
    ts_s: float
    reconstruct: Reconstruct = hold_values
    policy: HoldPolicy = HoldPolicy.HOLD
    max_frames_ahead: int = 256
    event: bool = False
    """Event framing (``k = 1``, frames start at any sample): a frame plays until a newer one
    starts, as ``reconstruct(frame, offset)`` with the offset counted from its first sample."""
    ledger: EnergyLedger = field(init=False)
    stats: DecoderStats = field(init=False)
    next_sample: int = field(init=False, default=0)
    _frames: dict[int, Frame] = field(init=False)
    _last: FloatArray = field(init=False)
    _anchor: Frame | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        self.k = check_ratio(self.k)
        if self.event and self.k != 1:
            raise ConfigError("k", self.k, "1 for an event decoder (frames start at any sample)")
        self.channels = check_channels(self.channels)
        self.ts_s = check_sample_period(self.ts_s)
        self.ledger = EnergyLedger.empty(self.channels)
        self.stats = DecoderStats()
        self._frames = {}
        self._last = np.zeros(self.channels)

    def receive(self, frame: Frame) -> ReceiveOutcome:
        """Take a frame from the network (already authenticated and decoded)."""
        if frame.first_sample % self.k != 0 or frame.energy_in_j.shape != self.channels:
            raise InputError(
                f"frame at sample {frame.first_sample} with energy shape "
                f"{frame.energy_in_j.shape} does not fit k={self.k}, channels={self.channels}"
            )
        self.ledger.grant(frame.energy_in_j)
        index = frame.first_sample // self.k
        current = self.next_sample // self.k
        if index in self._frames:
            self.stats.frames_duplicate += 1
            return ReceiveOutcome.DUPLICATE
        if frame.first_sample < self.next_sample:
            # Arrived after its playout tick (DESIGN.md §4). Samples it still covers will play.
            self.stats.frames_late += 1
            if (index + 1) * self.k > self.next_sample:
                self._frames[index] = frame
            elif self.event:
                self._adopt(frame)  # an event frame covers every sample until the next one
            return ReceiveOutcome.LATE
        if index > current + self.max_frames_ahead:
            self.stats.frames_too_early += 1
            return ReceiveOutcome.TOO_EARLY
        self._frames[index] = frame
        self.stats.frames_stored += 1
        return ReceiveOutcome.STORED

    @property
    def frames_buffered(self) -> int:
        """Frames held for samples not yet played (the jitter buffer's depth)."""
        return len(self._frames)

    def seek(self, sample: int) -> None:
        """Continue from sender sample ``sample`` (a jitter buffer's start, or a forward slip)."""
        if sample < 0:
            raise InputError(f"cannot seek to sample {sample}")
        self.next_sample = sample
        for index in sorted(i for i in self._frames if (i + 1) * self.k <= sample):
            if self.event:
                self._adopt(self._frames[index])
            del self._frames[index]

    def _adopt(self, frame: Frame) -> None:
        """Make ``frame`` the one later samples continue, if it is the newest so far."""
        if self._anchor is None or frame.first_sample > self._anchor.first_sample:
            self._anchor = frame

    def _play_one_held(self) -> PlayResult:
        """:meth:`play` of one sample for a one-value codec (raw, iDS, eDS): the same result,
        without the run machinery's arrays (the daemons play one sample per tick)."""
        n = self.next_sample
        index = n // self.k
        frame = self._frames.get(index)
        if frame is not None:
            candidate = frame.values[0]
            self._last = candidate.copy()
            held = _NOT_HELD
        else:
            candidate = self._last if self.policy is HoldPolicy.HOLD else np.zeros(self.channels)
            held = _HELD
            self.stats.samples_held += 1
        allowed, enforced = self.ledger.spend(candidate, self.ts_s)
        self.next_sample = n + 1
        if self.next_sample % self.k == 0:
            self._frames.pop(index, None)
        self.stats.samples_played += 1
        if enforced.any():
            self.stats.samples_enforced += 1
        return PlayResult(allowed[np.newaxis], enforced[np.newaxis], held)

    def repeat(self) -> PlayResult:
        """Play the held value once more without advancing (a backward slip), ledger-checked."""
        candidate = self._last[np.newaxis].copy()
        allowed, clipped = self.ledger.spend_run(candidate, self.ts_s)
        self.stats.samples_held += 1
        self.stats.samples_enforced += int(clipped.any())
        return PlayResult(allowed, clipped, np.ones(1, dtype=np.bool_))

    def play(self, count: int = 1) -> PlayResult:
        """Output the next ``count`` samples of the sender's timeline."""
        if count == 1 and not self.event and self.reconstruct is hold_values:
            return self._play_one_held()
        out = np.empty((count, *self.channels))
        enforced = np.zeros((count, *self.channels), dtype=np.bool_)
        held = np.zeros(count, dtype=np.bool_)
        done = 0
        while done < count:
            n = self.next_sample
            index = n // self.k
            span = min(count - done, (index + 1) * self.k - n)
            frame = self._frames.get(index)
            if frame is not None and self.event:
                self._adopt(frame)
            if frame is not None:
                offsets = np.arange(n - index * self.k, n - index * self.k + span, dtype=np.int64)
                candidate = self.reconstruct(frame, offsets)
                self._last = candidate[-1].copy()
            elif self.event and self._anchor is not None:
                start = n - self._anchor.first_sample
                offsets = np.arange(start, start + span, dtype=np.int64)
                candidate = self.reconstruct(self._anchor, offsets)
                self._last = candidate[-1].copy()
                self.stats.samples_extrapolated += span
            else:
                held[done : done + span] = True
                fill = self._last if self.policy is HoldPolicy.HOLD else np.zeros(self.channels)
                candidate = np.broadcast_to(fill, (span, *self.channels)).copy()
            allowed, clipped = self.ledger.spend_run(candidate, self.ts_s)
            out[done : done + span] = allowed
            enforced[done : done + span] = clipped
            done += span
            self.next_sample += span
            if self.next_sample % self.k == 0:
                self._frames.pop(index, None)
        self.stats.samples_played += count
        self.stats.samples_held += int(held.sum())
        self.stats.samples_enforced += int(enforced.any(axis=tuple(range(1, enforced.ndim))).sum())
        return PlayResult(out, enforced, held)


@dataclass(frozen=True, slots=True)
class CodecSpec:
    """A registered codec: how to build its encoder and how its decoder reconstructs frames."""

    name: str
    summary: str
    make_encoder: Callable[[int, tuple[int, ...], float], Encoder]
    reconstruct: Reconstruct = hold_values
    values_per_frame: int = 1
    modes: tuple[FrameMode, ...] = ()
    """The modes this codec reports, for summaries (empty: none worth counting)."""
    wire_id: int = -1
    """The codec's number on the wire (PROTOCOL.md); unique, never reused."""
    event: bool = False
    """Frames start at any sample and play until the next (``hapnet.core.codecs.event``)."""
    budgeted: bool = True
    """Whether ``k`` bounds the rate; False for the deadband, which guarantees only 1:1."""
    decoder_factory: Callable[[int, tuple[int, ...], float, HoldPolicy], Decoder] | None = None
    """Builds the decoder when ``reconstruct`` depends on ``k`` (edslin's horizon)."""
    default_k: int = 10
    """The ``k`` a command uses when none is given (raw: 1, the only one it takes)."""
    frame_widths: tuple[int, ...] = ()
    """Values per channel a frame may carry, when more than one (``mm``: 2 on the command
    path, 3 on the reflection path); empty: ``values_per_frame`` only."""
    path: str = "wave"
    """What its paths carry, the kind :func:`hapnet.core.paths.codec_path` builds: ``wave``
    (wave variables through a ledger-checked decoder) or ``mm`` (a model and a position,
    :mod:`hapnet.core.mm`, whose encoders ``hapnet.core.mm.codec.make_encoder`` builds per
    path under a byte budget, not ``make_encoder``)."""

    @property
    def model_mediated(self) -> bool:
        """Whether the paths carry a model and a position, not wave variables."""
        return self.path == "mm"

    def compression_ratio(self, k: int) -> float:
        """The CR the codec guarantees: eq. (12)/(16), ``CR = k / dim(p)`` (for the event codecs
        a long-run bound); 1 for the deadband."""
        if self.model_mediated:  # k is the byte budget: raw's bytes / k on each path
            return float(check_ratio(k))
        return (check_ratio(k) if self.budgeted else 1) / self.values_per_frame

    def frame_k(self, k: int) -> int:
        """Framing granularity: every frame's ``first_sample`` is a multiple of it (``k``; 1 for
        the event codecs, whose frames start at any sample)."""
        return 1 if self.event else check_ratio(k)

    def make_decoder(
        self, k: int, channels: tuple[int, ...], ts_s: float, policy: HoldPolicy = HoldPolicy.HOLD
    ) -> Decoder:
        """A decoder for this codec's frames."""
        if self.decoder_factory is not None:
            return self.decoder_factory(check_ratio(k), channels, ts_s, policy)
        if self.event:
            return Decoder(1, channels, ts_s, self.reconstruct, policy, event=True)
        return Decoder(k, channels, ts_s, reconstruct=self.reconstruct, policy=policy)
