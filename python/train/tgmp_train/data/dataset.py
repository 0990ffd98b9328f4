"""The state-terrain dataset: expert states with height maps, stored as MCAP, read as T-step windows.

File layout: one MCAP channel, :data:`TOPIC`, with one JSON-schema schema (:data:`STEP_SCHEMA`) and
JSON messages, one per step, so Foxglove and the reference ``mcap`` reader show and decode every
message. A message holds its episode index and step within the episode, the terrain (kind, seed,
parameters), the expert state ``s_t`` (64 numbers: q 26, qdot 26, end effectors 4 x 3 in the root
frame, docs/specification.md section 2) and the 9 x 7 height map flattened row-major (x index first). Episodes
are written whole and contiguously; the file's ``tgmp.dataset`` metadata record carries the step
``dt`` and the schema version.

:class:`DatasetWriter` is fed step by step from any number of parallel streams (environments):
``begin_episode`` / ``add_steps`` / ``end_episode``. :class:`StateTerrainDataset` reads a file back
into arrays and :class:`WindowSampler` draws random windows of ``T`` steps that never cross an
episode boundary.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import numpy.typing as npt
import tgmp
import torch
from mcap.reader import make_reader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import Writer

from tgmp_train.data.errors import DatasetError
from tgmp_train.data.robot import STATE_DIM

#: The dataset's channel.
TOPIC = "/tgmp/expert/state_terrain"
#: Schema name (and version) of a step message.
SCHEMA_NAME = "tgmp.ExpertStateTerrainStep"
#: Version of the file layout, stored in the ``tgmp.dataset`` metadata record.
DATASET_VERSION = "1"
#: Height-map grid (x points, y points), tgmp ``SCAN_SHAPE``.
HEIGHT_MAP_SHAPE: tuple[int, int] = tuple(tgmp.SCAN_SHAPE)  # type: ignore[assignment]
HEIGHT_MAP_LEN = tgmp.SCAN_LEN
_METADATA_NAME = "tgmp.dataset"

#: JSON schema of one step message.
STEP_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": SCHEMA_NAME,
    "description": "One step of an expert state-terrain episode (tgmp docs/specification.md section 2).",
    "type": "object",
    "properties": {
        "episode": {"type": "integer", "minimum": 0, "description": "Episode index in the file."},
        "step": {"type": "integer", "minimum": 0, "description": "Step index within the episode."},
        "terrain": {
            "type": "object",
            "properties": {
                "kind": {"type": "string", "description": "Terrain kind (docs/specification.md section 4)."},
                "seed": {"type": "integer"},
                "params": {"type": "object", "additionalProperties": {"type": ["number", "string"]}},
            },
            "required": ["kind", "seed", "params"],
        },
        "state": {
            "type": "array",
            "items": {"type": "number"},
            "minItems": STATE_DIM,
            "maxItems": STATE_DIM,
            "description": "s_t = [q (26, rad), qdot (26, rad/s), p_ee (4 x 3, m, root frame: left sole "
            "centre, right sole centre, left hand, right hand)].",
        },
        "height_map": {
            "type": "array",
            "items": {"type": "number"},
            "minItems": HEIGHT_MAP_LEN,
            "maxItems": HEIGHT_MAP_LEN,
            "description": "9 x 7 terrain height minus base z (m), row-major, x (forward) index first.",
        },
    },
    "required": ["episode", "step", "terrain", "state", "height_map"],
}

FloatArray = npt.NDArray[np.float32]


@dataclass(frozen=True)
class TerrainInfo:
    """The terrain an episode was recorded on.

    Attributes:
        kind: Terrain kind (docs/specification.md section 4), e.g. ``"flat"`` or ``"stairs_up"``.
        params: Terrain parameters as passed to ``tgmp.Terrain.generate``.
        seed: Generation seed.
    """

    kind: str
    params: dict[str, float | str] = field(default_factory=dict)
    seed: int = 0

    def to_json(self) -> dict[str, Any]:
        """The terrain as a JSON object."""
        return {"kind": self.kind, "seed": int(self.seed), "params": dict(self.params)}


class DatasetWriter:
    """Writes a state-terrain dataset, fed step by step from parallel streams.

    Each stream (for example one environment of a vectorised rollout) has at most one open episode;
    its steps are buffered and written contiguously when the episode ends. Open episodes are
    discarded by :meth:`close` unless ``keep_open_episodes`` is set.

    Args:
        path: Destination ``.mcap`` file.
        dt: Time between steps, seconds.
        description: Free text stored in the file's metadata.
    """

    def __init__(self, path: str | Path, dt: float, description: str = "") -> None:
        if not np.isfinite(dt) or dt <= 0:
            raise ValueError(f"dt must be finite and positive, got {dt}")
        self.path = Path(path)
        self.dt = float(dt)
        self._file = self.path.open("wb")
        self._writer = Writer(self._file)
        self._writer.start(profile="", library="tgmp_train")
        schema = self._writer.register_schema(
            name=SCHEMA_NAME, encoding=SchemaEncoding.JSONSchema, data=json.dumps(STEP_SCHEMA).encode()
        )
        self._channel = self._writer.register_channel(
            topic=TOPIC, message_encoding=MessageEncoding.JSON, schema_id=schema
        )
        self._writer.add_metadata(
            _METADATA_NAME, {"version": DATASET_VERSION, "dt": repr(self.dt), "description": description}
        )
        self._open: dict[
            int, tuple[TerrainInfo, list[npt.NDArray[np.float64]], list[npt.NDArray[np.float64]]]
        ] = {}
        self.num_episodes = 0
        self.num_steps = 0

    def begin_episode(self, terrain: TerrainInfo, stream: int = 0) -> None:
        """Opens an episode on a stream.

        Args:
            terrain: The terrain of the episode.
            stream: Stream id; an episode still open on it is ended first.
        """
        if stream in self._open:
            self.end_episode(stream)
        self._open[stream] = (terrain, [], [])

    def add_steps(
        self, states: npt.ArrayLike, height_maps: npt.ArrayLike, streams: npt.ArrayLike | None = None
    ) -> None:
        """Appends one step to each given stream's open episode.

        Args:
            states: Expert states, shape (N, 64).
            height_maps: Height maps, shape (N, 9, 7) or (N, 63).
            streams: Stream id of each row, shape (N,); stream 0 for every row when omitted.

        Raises:
            ValueError: Wrong shapes, non-finite values, or a stream without an open episode.
        """
        states = np.asarray(states, dtype=np.float64)
        height_maps = np.asarray(height_maps, dtype=np.float64)
        if states.ndim != 2 or states.shape[1] != STATE_DIM:
            raise ValueError(f"states must have shape (N, {STATE_DIM}), got {states.shape}")
        n = states.shape[0]
        height_maps = height_maps.reshape(n, -1) if height_maps.size == n * HEIGHT_MAP_LEN else height_maps
        if height_maps.shape != (n, HEIGHT_MAP_LEN):
            raise ValueError(f"height_maps must have shape ({n}, 9, 7), got {np.shape(height_maps)}")
        if not (np.isfinite(states).all() and np.isfinite(height_maps).all()):
            raise ValueError("states and height maps must be finite")
        ids = np.zeros(n, dtype=np.int64) if streams is None else np.asarray(streams, dtype=np.int64)
        if ids.shape != (n,):
            raise ValueError(f"streams must have shape ({n},), got {ids.shape}")
        for row, stream in enumerate(ids.tolist()):
            if stream not in self._open:
                raise ValueError(f"stream {stream} has no open episode (call begin_episode first)")
            _, episode_states, episode_maps = self._open[stream]
            episode_states.append(states[row])
            episode_maps.append(height_maps[row])

    def end_episode(self, stream: int = 0) -> int:
        """Writes a stream's open episode.

        Args:
            stream: Stream id.

        Returns:
            Number of steps written (an empty episode writes nothing).

        Raises:
            ValueError: The stream has no open episode.
        """
        if stream not in self._open:
            raise ValueError(f"stream {stream} has no open episode")
        terrain, states, maps = self._open.pop(stream)
        if not states:
            return 0
        terrain_json = terrain.to_json()
        dt_ns = round(self.dt * 1e9)
        for step, (state, height_map) in enumerate(zip(states, maps, strict=True)):
            message = {
                "episode": self.num_episodes,
                "step": step,
                "terrain": terrain_json,
                "state": state.tolist(),
                "height_map": height_map.tolist(),
            }
            time_ns = (self.num_steps + step) * dt_ns
            self._writer.add_message(
                channel_id=self._channel,
                log_time=time_ns,
                publish_time=time_ns,
                sequence=self.num_steps + step,
                data=json.dumps(message).encode(),
            )
        self.num_episodes += 1
        self.num_steps += len(states)
        return len(states)

    def close(self, keep_open_episodes: bool = False) -> None:
        """Finishes the file.

        Args:
            keep_open_episodes: Write episodes still open instead of dropping them.
        """
        if self._file.closed:
            return
        for stream in list(self._open):
            if keep_open_episodes:
                self.end_episode(stream)
            else:
                del self._open[stream]
        self._writer.finish()
        self._file.close()

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close(keep_open_episodes=exc_type is None)


@dataclass(frozen=True)
class StateTerrainDataset:
    """A state-terrain dataset in memory.

    Attributes:
        states: Expert states, shape (N, 64), float32.
        height_maps: Height maps, shape (N, 9, 7), float32.
        episode_starts: First step of each episode, shape (E,).
        episode_lengths: Steps of each episode, shape (E,).
        terrains: Terrain of each episode, length E.
        dt: Time between steps, seconds.
    """

    states: FloatArray
    height_maps: FloatArray
    episode_starts: npt.NDArray[np.int64]
    episode_lengths: npt.NDArray[np.int64]
    terrains: tuple[TerrainInfo, ...]
    dt: float

    @property
    def num_steps(self) -> int:
        """Total steps N."""
        return int(self.states.shape[0])

    @property
    def num_episodes(self) -> int:
        """Episodes E."""
        return int(self.episode_starts.shape[0])

    @classmethod
    def load(cls, path: str | Path) -> StateTerrainDataset:
        """Reads a dataset file.

        Args:
            path: The ``.mcap`` file.

        Returns:
            The dataset.

        Raises:
            DatasetError: Not a tgmp dataset, wrong schema, malformed or non-contiguous episodes.
        """
        path = Path(path)
        states: list[list[float]] = []
        maps: list[list[float]] = []
        starts: list[int] = []
        terrains: list[TerrainInfo] = []
        dt: float | None = None
        try:
            with path.open("rb") as f:
                reader = make_reader(f)
                for record in reader.iter_metadata():
                    if record.name == _METADATA_NAME:
                        if record.metadata.get("version") != DATASET_VERSION:
                            raise DatasetError(f"{path}: dataset version {record.metadata.get('version')!r}")
                        dt = float(record.metadata["dt"])
                f.seek(0)
                reader = make_reader(f)
                for schema, channel, message in reader.iter_messages(topics=[TOPIC]):
                    if schema is None or schema.name != SCHEMA_NAME or channel.message_encoding != "json":
                        raise DatasetError(f"{path}: {TOPIC} is not in the {SCHEMA_NAME} JSON encoding")
                    step = json.loads(message.data)
                    episode, index = int(step["episode"]), int(step["step"])
                    if index == 0:
                        if episode != len(starts):
                            raise DatasetError(f"{path}: episode {episode} follows episode {len(starts) - 1}")
                        starts.append(len(states))
                        t = step["terrain"]
                        terrains.append(TerrainInfo(str(t["kind"]), dict(t["params"]), int(t["seed"])))
                    elif episode != len(starts) - 1 or index != len(states) - starts[-1]:
                        raise DatasetError(f"{path}: step {index} of episode {episode} is out of order")
                    states.append(step["state"])
                    maps.append(step["height_map"])
        except (KeyError, TypeError, ValueError) as err:
            raise DatasetError(f"{path}: malformed dataset ({err!r})") from err
        except Exception as err:
            if isinstance(err, DatasetError):
                raise
            raise DatasetError(f"{path}: not a readable MCAP file ({err})") from err
        if dt is None:
            raise DatasetError(f"{path} has no {_METADATA_NAME} metadata record")
        if not states:
            raise DatasetError(f"{path} holds no steps")
        state_array = np.asarray(states, dtype=np.float32)
        map_array = np.asarray(maps, dtype=np.float32)
        if state_array.shape[1:] != (STATE_DIM,) or map_array.shape[1:] != (HEIGHT_MAP_LEN,):
            raise DatasetError(f"{path}: states {state_array.shape[1:]}, height maps {map_array.shape[1:]}")
        start_array = np.asarray(starts, dtype=np.int64)
        lengths = np.diff(np.append(start_array, len(states)))
        return cls(
            states=state_array,
            height_maps=map_array.reshape(-1, *HEIGHT_MAP_SHAPE),
            episode_starts=start_array,
            episode_lengths=lengths,
            terrains=tuple(terrains),
            dt=dt,
        )

    @classmethod
    def concatenate(cls, parts: list[StateTerrainDataset]) -> StateTerrainDataset:
        """Joins datasets recorded at the same ``dt``.

        Raises:
            DatasetError: Empty list or different ``dt``.
        """
        if not parts:
            raise DatasetError("no datasets to concatenate")
        if any(abs(p.dt - parts[0].dt) > 1e-12 for p in parts):
            raise DatasetError(f"datasets have different dt: {[p.dt for p in parts]}")
        offsets = np.cumsum([0] + [p.num_steps for p in parts[:-1]])
        return cls(
            states=np.concatenate([p.states for p in parts]),
            height_maps=np.concatenate([p.height_maps for p in parts]),
            episode_starts=np.concatenate(
                [p.episode_starts + o for p, o in zip(parts, offsets, strict=True)]
            ),
            episode_lengths=np.concatenate([p.episode_lengths for p in parts]),
            terrains=tuple(t for p in parts for t in p.terrains),
            dt=parts[0].dt,
        )

    def window_starts(self, horizon: int) -> npt.NDArray[np.int64]:
        """Every step where a window of ``horizon`` steps fits inside its episode.

        Args:
            horizon: Window length T.

        Returns:
            Start indices, shape (W,).
        """
        return np.concatenate(
            [
                np.arange(s, s + n - horizon + 1)
                for s, n in zip(self.episode_starts, self.episode_lengths, strict=True)
            ]
            + [np.zeros(0, dtype=np.int64)]
        ).astype(np.int64)

    def split(
        self, holdout_fraction: float, horizon: int, blocks: int = 1
    ) -> tuple[StateTerrainDataset, StateTerrainDataset]:
        """Splits every episode in time into training and held-out pieces.

        Each episode is cut into equal segments and the last ``holdout_fraction`` of every
        segment is held out (one segment: the end of the episode, an extrapolation test; more:
        held-out stretches spread over the episode, an interpolation test). An episode gets
        ``blocks`` segments when it is long enough for each to give both parts a window of
        ``horizon`` steps, else as many as it can hold (at least one), so clips of a few seconds
        still hold out their end. Pieces become episodes of their own, so no window of one part
        overlaps the other. An episode too short for even one such segment stays in the training
        part.

        Args:
            holdout_fraction: Fraction of steps held out, in (0, 1).
            horizon: Window length T.
            blocks: Most segments per episode.

        Returns:
            ``(train, held_out)``.

        Raises:
            DatasetError: No segment is long enough to hold out a window.
        """
        if not 0.0 < holdout_fraction < 1.0 or blocks < 1:
            raise ValueError(
                f"need 0 < holdout_fraction < 1 and blocks >= 1, got {holdout_fraction}, {blocks}"
            )
        train: list[tuple[int, int, TerrainInfo]] = []
        held: list[tuple[int, int, TerrainInfo]] = []
        for start, length, terrain in zip(
            self.episode_starts, self.episode_lengths, self.terrains, strict=True
        ):
            # Shortest segment whose both parts hold a window: cut >= T and n - cut >= T.
            shortest = int(np.ceil(horizon / min(holdout_fraction, 1.0 - holdout_fraction))) + 1
            count = int(np.clip(length // shortest, 1, blocks))
            edges = np.linspace(start, start + length, count + 1).round().astype(np.int64)
            for a, b in zip(edges[:-1], edges[1:], strict=True):
                n = int(b - a)
                cut = int(round(n * (1.0 - holdout_fraction)))
                if cut >= horizon and n - cut >= horizon:
                    train.append((int(a), cut, terrain))
                    held.append((int(a) + cut, n - cut, terrain))
                elif n > 0:
                    train.append((int(a), n, terrain))
        if not held:
            raise DatasetError(
                f"no episode is long enough to hold out {holdout_fraction:.0%} as {horizon}-step windows"
            )
        return self._subset(train), self._subset(held)

    def _subset(self, pieces: list[tuple[int, int, TerrainInfo]]) -> StateTerrainDataset:
        index = np.concatenate([np.arange(s, s + n) for s, n, _ in pieces])
        lengths = np.array([n for _, n, _ in pieces], dtype=np.int64)
        return StateTerrainDataset(
            states=self.states[index],
            height_maps=self.height_maps[index],
            episode_starts=np.cumsum(np.append(0, lengths[:-1])).astype(np.int64),
            episode_lengths=lengths,
            terrains=tuple(t for _, _, t in pieces),
            dt=self.dt,
        )


class WindowSampler:
    """Draws random windows of ``horizon`` steps that never cross an episode boundary.

    Args:
        dataset: The dataset.
        horizon: Window length T (16 in the paper).
        device: Torch device the windows are returned on.

    Raises:
        DatasetError: No episode holds a full window.
    """

    def __init__(
        self, dataset: StateTerrainDataset, horizon: int = 16, device: str | torch.device = "cpu"
    ) -> None:
        self.horizon = horizon
        self.device = torch.device(device)
        self.starts = torch.as_tensor(dataset.window_starts(horizon), device=self.device)
        if self.starts.numel() == 0:
            raise DatasetError(f"no episode holds a window of {horizon} steps")
        self.states = torch.as_tensor(dataset.states, device=self.device)
        self.height_maps = torch.as_tensor(dataset.height_maps, device=self.device)
        self._offsets = torch.arange(horizon, device=self.device)

    @property
    def num_windows(self) -> int:
        """Number of distinct windows."""
        return int(self.starts.numel())

    def windows(self, starts: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The windows beginning at the given window indices.

        Args:
            starts: Indices into the valid window starts, shape (B,).

        Returns:
            ``(states, height_maps)`` of shapes (B, T, 64) and (B, T, 9, 7).
        """
        index = self.starts[starts][:, None] + self._offsets[None, :]
        return self.states[index], self.height_maps[index]

    def sample(
        self, batch_size: int, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Random windows, drawn uniformly with replacement.

        Args:
            batch_size: Number of windows B.
            generator: Torch random generator (on the sampler's device) for reproducible draws.

        Returns:
            ``(states, height_maps)`` of shapes (B, T, 64) and (B, T, 9, 7).
        """
        pick = torch.randint(self.num_windows, (batch_size,), device=self.device, generator=generator)
        return self.windows(pick)
