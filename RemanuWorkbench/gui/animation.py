"""The robot animation (Remanu: Animate): a QTimer stepping a Simulation's ``Step`` through the
simulated motion, ``AnimationStride`` samples a frame, 25 frames a second.

Non-modal: the timer runs in FreeCAD's event loop, so the user can orbit the view, select and edit
while the robot moves. The command again stops it (:func:`toggle`); it stops by itself at the
last sample, when its object or document goes away, and at the first error (reported on the
object and in the report view). The robot's pose is the object's (its Step): the animation keeps no
state of its own besides the timer.
"""
from __future__ import annotations

import FreeCAD
from PySide import QtCore

from .base import describe, translate
from .panels import wait_cursor

FRAME_MS = 40

_running: dict[tuple[str, str], "Animation"] = {}


class Animation:
    """The timer of one Simulation, found again by document and object name at every frame."""

    def __init__(self, obj):
        self.key = (obj.Document.Name, obj.Name)
        self.timer = QtCore.QTimer()
        self.timer.setInterval(FRAME_MS)
        self.timer.timeout.connect(self.tick)

    def object(self):
        doc = FreeCAD.listDocuments().get(self.key[0])
        return doc.getObject(self.key[1]) if doc is not None else None

    def start(self) -> None:
        obj = self.object()
        if obj.Step >= obj.Steps - 1:    # at the end: from home again
            obj.Step = 0
        _running[self.key] = self
        self.timer.start()

    def stop(self) -> None:
        self.timer.stop()
        _running.pop(self.key, None)

    def tick(self) -> None:
        obj = self.object()
        if obj is None or not obj.Steps:
            self.stop()
            return
        step = min(obj.Step + max(obj.AnimationStride, 1), obj.Steps - 1)
        obj.Step = step
        if obj.Status or step >= obj.Steps - 1:   # a failed pose is on the object and in the report view
            self.stop()


def running(obj) -> bool:
    return (obj.Document.Name, obj.Name) in _running


def toggle(obj) -> bool:
    """Start the animation of Simulation ``obj``, or stop it when it runs; True when it runs now."""
    animation = _running.get((obj.Document.Name, obj.Name))
    if animation is not None:
        animation.stop()
        return False
    try:
        with wait_cursor():
            obj.Proxy.motion(obj)          # a reopened document computes its plan first
    except Exception as exc:
        FreeCAD.Console.PrintError(f"Remanu: {obj.Label}: {describe(exc)}\n")
        return False
    if obj.Status or not obj.Steps:
        FreeCAD.Console.PrintError(translate("Remanu", "Remanu: {label} has no motion to animate: {why}").format(
            label=obj.Label, why=obj.Status or translate("Remanu", "recompute it first")) + "\n")
        return False
    Animation(obj).start()
    return True
