"""Record meshcat commands instead of sending them to a server.

:class:`CommandRecorder` offers the surface of :class:`meshcat.Visualizer` that
:class:`meshcat.animation.Animation` and :class:`pinocchio.visualize.MeshcatVisualizer` use
(``viewer[path]``, ``set_object``, ``set_transform``, ``set_property``, ``delete``,
``set_animation`` and ``viewer.window.send(command)``). Every command is lowered at once to the
msgpack-ready dict that meshcat would put on the wire, and kept in call order.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

__all__ = ["CommandRecorder", "RecordingWindow", "order_commands", "pack_command"]

MESHCAT_ROOT = "meshcat"


class RecordingWindow:
    """Stand-in for :class:`meshcat.visualizer.ViewerWindow` that keeps lowered commands.

    Pinocchio sends Collada meshes through ``viewer[path].window.send(obj)``, where ``obj``
    lowers to a whole ``set_object`` command: anything with a ``lower()`` method is accepted.
    """

    web_url = ""
    zmq_url = ""
    server_proc = None

    def __init__(self) -> None:
        self.commands: list[dict[str, Any]] = []

    def send(self, command: Any) -> None:
        """Lower ``command`` (a meshcat command object) and append the result."""
        data = command.lower()
        if not isinstance(data, dict) or "type" not in data:
            raise TypeError(f"not a meshcat command: {command!r}")
        self.commands.append(data)

    def open(self) -> RecordingWindow:
        """No browser to open: kept for interface compatibility."""
        return self

    def wait(self) -> str:
        """Nothing to wait for: kept for interface compatibility."""
        return ""

    def close(self) -> None:
        """Nothing to close: kept for interface compatibility."""


class CommandRecorder:
    """A drop-in for :class:`meshcat.Visualizer` that records the commands in order.

    ``recorder["a/b"]`` returns a view on the same window at path ``/meshcat/a/b`` (a leading
    ``/`` restarts from the scene root, as in meshcat). :attr:`commands` is the shared list of
    command dicts (as produced by ``meshcat.commands.*.lower()``).
    """

    __slots__ = ("path", "window")

    def __init__(self, window: RecordingWindow | None = None, path: Any = None) -> None:
        from meshcat.path import Path

        self.window = RecordingWindow() if window is None else window
        self.path = Path((MESHCAT_ROOT,)) if path is None else path

    # -- meshcat.Visualizer surface -------------------------------------------------------
    def __getitem__(self, path: str) -> CommandRecorder:
        return CommandRecorder(self.window, self.path.append(path))

    def set_object(self, geometry: Any, material: Any = None) -> None:
        """Record a ``set_object`` (a geometry plus material, or a meshcat ``Object``)."""
        from meshcat.commands import SetObject

        self.window.send(SetObject(geometry, material, self.path))

    def set_transform(self, matrix: np.ndarray | None = None) -> None:
        """Record a ``set_transform`` with a 4x4 homogeneous matrix (identity by default)."""
        from meshcat.commands import SetTransform

        m = np.eye(4) if matrix is None else np.asarray(matrix, dtype=float)
        if m.shape != (4, 4):
            raise ValueError(f"expected a 4x4 matrix, got shape {m.shape}")
        self.window.send(SetTransform(m, self.path))

    def set_property(self, key: str, value: Any) -> None:
        """Record a ``set_property`` (e.g. ``visible``, ``position``, ``color``)."""
        from meshcat.commands import SetProperty

        self.window.send(SetProperty(key, _plain(value), self.path))

    def set_animation(self, animation: Any, play: bool = True, repetitions: int = 1) -> None:
        """Record a ``set_animation`` for a :class:`meshcat.animation.Animation`."""
        from meshcat.commands import SetAnimation

        self.window.send(SetAnimation(animation, play=play, repetitions=repetitions))

    def delete(self) -> None:
        """Record a ``delete`` of this path."""
        from meshcat.commands import Delete

        self.window.send(Delete(self.path))

    def get_image(self) -> Any:
        """A recording has no rendered image."""
        raise NotImplementedError("CommandRecorder does not render; open the replay instead")

    def url(self) -> str:
        """No server, no URL."""
        return ""

    def open(self) -> CommandRecorder:
        """Kept for interface compatibility."""
        return self

    def wait(self) -> str:
        """Kept for interface compatibility."""
        return ""

    def close(self) -> None:
        """Kept for interface compatibility."""

    # -- recorder specifics ----------------------------------------------------------------
    @property
    def commands(self) -> list[dict[str, Any]]:
        """The recorded command dicts, in call order (shared by every view)."""
        return self.window.commands

    def ordered_commands(self) -> list[dict[str, Any]]:
        """The commands in call order, with every ``set_animation`` moved to the end."""
        return order_commands(self.window.commands)

    def packed(self, *, single_precision: bool = True) -> list[bytes]:
        """The ordered commands, each msgpack-encoded (what ``handle_command_bytearray`` eats)."""
        return [pack_command(c, single_precision=single_precision) for c in self.ordered_commands()]

    def __repr__(self) -> str:
        return f"<CommandRecorder at {self.path.lower()} with {len(self.commands)} commands>"


def order_commands(commands: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Keep the call order but put ``set_animation`` commands last (stable).

    An animation binds to the scene nodes that exist when it is applied; objects and transforms
    applied after it could replace or move what it animates.
    """
    cmds = list(commands)
    rest = [c for c in cmds if c.get("type") != "set_animation"]
    anims = [c for c in cmds if c.get("type") == "set_animation"]
    return rest + anims


def pack_command(command: dict[str, Any], *, single_precision: bool = True) -> bytes:
    """msgpack-encode one lowered command as meshcat's viewer decodes it.

    With ``single_precision`` every float is written as an IEEE-754 single (5 bytes instead of
    9): positions keep about 1 um at 10 m, plenty for display, and animations halve in size.
    """
    import umsgpack

    precision = "single" if single_precision else "double"
    return umsgpack.packb(command, force_float_precision=precision)


def _plain(value: Any) -> Any:
    """Convert numpy scalars/arrays into plain Python values msgpack can pack."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value
