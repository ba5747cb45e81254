"""A codec's path as one side runs it: the tick's encoder or decoder and what the path carries.

An endpoint sends one path and receives the other (the operator sends ``command``, the
teleoperator ``reflection``). What differs between codecs is asked of the path object, never of
the codec's name, so the endpoint, the simulators and the commands hold no branch on it:

* :attr:`CodecPath.sample_shape`: one tick's sample, ``(dof,)`` waves or mm's ``(width, dof)``;
* :meth:`CodecPath.encoder` and :meth:`CodecPath.decoder`: the tick kernel's
  (:mod:`hapnet.core.tick`);
* :meth:`CodecPath.skipped`: what ticks the loop had no time for send (a zero wave carries no
  energy; mm's position and model are information, so their last value is held);
* :attr:`CodecPath.wave_filter`: whether the passive wave filter applies (it is for waves);
* :meth:`CodecPath.refusal`: why a frame that decoded does not fit the path;
* what both paths of a kind share (:func:`path_kind`): what a skipped tick sends in words, whether
  an impedance robot can serve the link, whether it carries walls only, and whether its operator
  renders a model learned from contact;
* the batch job (the simulator's :class:`~hapnet.sim.loop.SimPath`, any channel shape, one
  channel per trial in ``perceive``): :meth:`CodecPath.batch_encoder`,
  :meth:`CodecPath.batch_decoder`, :meth:`CodecPath.batch_sample_shape` and
  :meth:`CodecPath.raw_bytes` (what raw would have sent, for a path judged by its byte ratio).

The registry chooses the path (:attr:`~hapnet.core.codecs.CodecSpec.path`): :class:`WavePath`
for every wave codec, :class:`MmPath` for ``mm``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np

from hapnet.core.codecs.bank import BankDecoder, BankEncoder, bank_of
from hapnet.core.codecs.base import CodecSpec, Decoder, Encoder, Frame, HoldPolicy, check_ratio
from hapnet.core.energy import FloatArray
from hapnet.core.mm.codec import MmDecoder, MmEncoder, Steps, make_encoder, mm_width
from hapnet.core.mm.tick import TickMmDecoder, TickMmEncoder
from hapnet.core.tick import ArrayDecoder, HoldDecoder, TickEncoder
from hapnet.core.tick import tick_decoder as _wave_decoder
from hapnet.core.tick import tick_encoder as _wave_encoder

TickDecoder = HoldDecoder | ArrayDecoder | TickMmDecoder
"""What an endpoint's incoming path plays once per tick (one interface, three kernels)."""

BatchEncoder = Encoder | BankEncoder | MmEncoder
BatchDecoder = Decoder | BankDecoder | MmDecoder

DIRECTIONS = ("command", "reflection")
"""The operator sends ``command`` and the teleoperator ``reflection``."""


class CodecPath(Protocol):
    """One direction of a codec at one side (see the module docstring)."""

    skipped_sends: ClassVar[str]
    """What a skipped tick sends, in words (``hapnet.health``)."""
    impedance_robot: ClassVar[bool]
    """Whether a teleoperator in impedance mode can serve the link (mm's robot is commanded a
    velocity toward the operator's position)."""
    walls_only: ClassVar[bool]
    """Whether the link can only carry a unilateral wall (mm's estimator fits one; an
    attached spring, damper or mass is not a model it has)."""
    learns_model: ClassVar[bool]
    """Whether the operator renders a model learned from contact, so that a link's first
    contact is blind until one arrives (a real link keeps it across contacts)."""

    @property
    def direction(self) -> str:
        """``command`` or ``reflection``."""
        ...

    @property
    def sample_shape(self) -> tuple[int, ...]:
        """One tick's sample on this path."""
        ...

    @property
    def wave_filter(self) -> bool:
        """Whether the passive wave filter applies to what this path plays."""
        ...

    def encoder(self) -> TickEncoder:
        """A fresh encoder (a new session's)."""
        ...

    def decoder(self) -> TickDecoder:
        """A fresh decoder (a new session's)."""
        ...

    def skipped(self, last: Sequence[float] | FloatArray, ticks: int) -> FloatArray:
        """The samples ``ticks`` skipped ticks send, one flat sample a row (``(ticks, dof)``
        waves; mm's ``width`` rows of ``dof`` in turn), given the last sample the device
        produced."""
        ...

    def refusal(self, frame: Frame) -> str | None:
        """Why ``frame`` (authentic, decoded, of this codec) does not fit the path, or None."""
        ...

    def batch_sample_shape(self, channels: tuple[int, ...]) -> tuple[int, ...]:
        """One tick's sample on this path for ``channels`` (the batch job's shape)."""
        ...

    def batch_encoder(self, channels: tuple[int, ...], independent: bool) -> BatchEncoder:
        """A fresh array encoder over ``channels`` (``independent``: each channel is its own
        run, not a DoF sharing each packet)."""
        ...

    def batch_decoder(self, channels: tuple[int, ...], independent: bool) -> BatchDecoder:
        """A fresh array decoder over ``channels``."""
        ...

    def raw_bytes(self, samples: int) -> float | None:
        """The bytes raw would have sent for ``samples`` on one DoF's link, for a path whose
        rate is a byte budget against raw; None for a path of frames at ``k``:1."""
        ...


@dataclass(frozen=True, slots=True)
class WavePath:
    """A wave codec's path: raw, iDS, eDS, the deadband and the event codecs."""

    spec: CodecSpec
    direction: str
    k: int
    dof: int
    ts_s: float
    policy: HoldPolicy = HoldPolicy.HOLD

    skipped_sends: ClassVar[str] = "a zero wave"
    impedance_robot: ClassVar[bool] = True
    walls_only: ClassVar[bool] = False
    learns_model: ClassVar[bool] = False

    def __post_init__(self) -> None:
        self.spec.make_encoder(self.k, (self.dof,), self.ts_s)  # validates k (raw needs 1)

    @property
    def sample_shape(self) -> tuple[int, ...]:
        return (self.dof,)

    @property
    def wave_filter(self) -> bool:
        return True

    def encoder(self) -> TickEncoder:
        return _wave_encoder(self.spec, self.k, self.dof, self.ts_s)

    def decoder(self) -> TickDecoder:
        return _wave_decoder(self.spec, self.k, self.dof, self.ts_s, self.policy)

    def skipped(self, last: Sequence[float] | FloatArray, ticks: int) -> FloatArray:
        """A zero wave: the device produced nothing for these samples, and a held wave would
        claim ``n·Ts·u²`` of input energy no port supplied (``Endpoint.skip``)."""
        return np.zeros((ticks, self.dof))

    def refusal(self, frame: Frame) -> str | None:
        return None

    def batch_sample_shape(self, channels: tuple[int, ...]) -> tuple[int, ...]:
        return channels

    def batch_encoder(self, channels: tuple[int, ...], independent: bool) -> BatchEncoder:
        """The codec's encoder; an event codec over independent channels runs as a bank, one
        codec per channel (:mod:`hapnet.core.codecs.bank`)."""
        if independent and self.spec.event:
            return bank_of(self.spec.name, self.k, channels, self.ts_s, self.policy)[0]
        return self.spec.make_encoder(self.k, channels, self.ts_s)

    def batch_decoder(self, channels: tuple[int, ...], independent: bool) -> BatchDecoder:
        if independent and self.spec.event:
            return bank_of(self.spec.name, self.k, channels, self.ts_s, self.policy)[1]
        return self.spec.make_decoder(self.k, channels, self.ts_s, self.policy)

    def raw_bytes(self, samples: int) -> float | None:
        return None


@dataclass(frozen=True, slots=True)
class MmPath:
    """A path of the model-mediated link (:mod:`hapnet.core.mm.codec`): ``command`` carries
    ``(x, v)`` per DoF, ``reflection`` ``(x̂_w, K̂, B̂)``, within a byte budget of raw's
    datagrams divided by ``k``."""

    spec: CodecSpec
    direction: str
    k: int
    dof: int
    ts_s: float
    policy: HoldPolicy = HoldPolicy.HOLD

    skipped_sends: ClassVar[str] = "the last sample"
    impedance_robot: ClassVar[bool] = False  # its robot follows the operator's position
    walls_only: ClassVar[bool] = True  # its robot estimates a unilateral wall (docs/mm.md)
    learns_model: ClassVar[bool] = True

    def __post_init__(self) -> None:
        check_ratio(self.k)
        mm_width(self.direction)  # a known path

    @property
    def sample_shape(self) -> tuple[int, ...]:
        return (mm_width(self.direction), self.dof)

    @property
    def wave_filter(self) -> bool:
        return False  # positions and models, not waves

    def encoder(self) -> TickEncoder:
        from hapnet.wire import mm_budget  # the wire sizes the budget; it imports the codecs

        width = mm_width(self.direction)
        steps = None if self.direction == "command" else Steps()
        return TickMmEncoder(width, mm_budget(width, self.dof, self.k), self.dof, self.ts_s, steps)

    def decoder(self) -> TickDecoder:
        command = self.direction == "command"
        return TickMmDecoder(mm_width(self.direction), self.dof, self.ts_s, command)

    def skipped(self, last: Sequence[float] | FloatArray, ticks: int) -> FloatArray:
        """Information, not energy: the last model, or the last position at rest (the robot
        holds there); flat samples, as the tick's encoder takes them."""
        sample = np.ravel(np.asarray(last, dtype=np.float64)).copy()
        if self.direction == "command":
            sample[self.dof :] = 0.0
        return np.broadcast_to(sample, (ticks, sample.size)).copy()

    def refusal(self, frame: Frame) -> str | None:
        width = frame.width
        if width == mm_width(self.direction):
            return None
        # The other path's width: a reflected command, or a peer's bug.
        return f"mm frame of {width} values per DoF on the {self.direction} path"

    def batch_sample_shape(self, channels: tuple[int, ...]) -> tuple[int, ...]:
        return (mm_width(self.direction), *channels)

    def batch_encoder(self, channels: tuple[int, ...], independent: bool) -> BatchEncoder:
        """The budget is one link's: the DoF's, or one channel's when each is its own run."""
        from hapnet.wire import mm_budget  # the wire sizes the budget; it imports the codecs

        dof = 1 if independent else channels[0]
        budget = mm_budget(mm_width(self.direction), dof, self.k)
        return make_encoder(self.direction, budget, channels, self.ts_s, independent)

    def batch_decoder(self, channels: tuple[int, ...], independent: bool) -> BatchDecoder:
        width, command = mm_width(self.direction), self.direction == "command"
        return MmDecoder(width, channels, self.ts_s, command=command)

    def raw_bytes(self, samples: int) -> float | None:
        from hapnet.wire import mm_budget

        budget = mm_budget(mm_width(self.direction), self.dof, self.k)
        return float(sum(budget.raw_bytes(n) for n in range(samples)))


PATH_KINDS: dict[str, type[WavePath] | type[MmPath]] = {"wave": WavePath, "mm": MmPath}
"""The path object of each kind a codec registers (``CodecSpec.path``)."""


def path_kind(spec: CodecSpec) -> type[WavePath] | type[MmPath]:
    """The class of ``spec``'s paths, for what both its paths share (its class variables)."""
    return PATH_KINDS[spec.path]


def codec_path(
    spec: CodecSpec,
    direction: str,
    k: int,
    dof: int,
    ts_s: float,
    policy: HoldPolicy = HoldPolicy.HOLD,
) -> CodecPath:
    """The path object of ``spec``'s ``direction`` (the registry's choice, ``spec.path``)."""
    if direction not in DIRECTIONS:
        raise ValueError(f"path {direction!r}: one of {', '.join(DIRECTIONS)}")
    return PATH_KINDS[spec.path](spec, direction, k, dof, ts_s, policy)
