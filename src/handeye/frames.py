"""Frame names, checked at every door against ROS's naming rule.

A frame name goes into exports that other programs parse or run (a shell command, a Python launch
file, URDF, YAML), so it is checked where it enters (the API's ``Frames``, ``--frames``, bag frame
pairs, every export function): a ROS graph name, one or more tokens of letters, digits and
underscores, not starting with a digit, separated by single ``/`` (a leading ``/``, as ROS 1 tf
writes, is allowed), at most ``MAX_LENGTH`` characters. ``base_link``, ``tool0``,
``camera_color_optical_frame`` and ``/robot1/base`` pass; a space, a quote, ``;``, a newline, a
``-`` or ``.`` do not.
"""

from __future__ import annotations

import re

from handeye.errors import InputError

__all__ = ["FRAME_NAME_RULE", "MAX_LENGTH", "check_frame_name"]

#: The rule, as the error messages state it.
FRAME_NAME_RULE = (
    "a frame name is a ROS name: letters, digits and '_' in tokens that do not start with a "
    "digit, separated by single '/' (a leading '/' is allowed)"
)
#: Longest frame name accepted.
MAX_LENGTH = 255

_NAME = re.compile(r"/?[A-Za-z_][A-Za-z0-9_]*(?:/[A-Za-z_][A-Za-z0-9_]*)*")


def check_frame_name(name: object, where: str = "frame name") -> str:
    """Return ``name`` when it is a valid frame name, else raise.

    Raises
    ------
    InputError
        Naming ``where``, the name (escaped) and the rule.

    Examples
    --------
    >>> check_frame_name("tool0")
    'tool0'
    >>> check_frame_name("tool0; rm -rf /", "--frames")
    Traceback (most recent call last):
    ...
    handeye.errors.InputError: --frames: 'tool0; rm -rf /' is not a valid frame name: a frame name is a ROS name: letters, digits and '_' in tokens that do not start with a digit, separated by single '/' (a leading '/' is allowed)
    """  # noqa: E501
    if not isinstance(name, str):
        raise InputError(f"{where}: a frame name must be a string, got {type(name).__name__}")
    if len(name) > MAX_LENGTH or _NAME.fullmatch(name) is None:
        shown = repr(name if len(name) <= 80 else name[:80] + "...")
        raise InputError(f"{where}: {shown} is not a valid frame name: {FRAME_NAME_RULE}")
    return name
