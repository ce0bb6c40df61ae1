"""Progress of long work: the engine announces each stage of the pipeline as it starts and ends
(``job._timer`` calls :func:`started` and :func:`finished`); a face that wants to show it
listens with :func:`shown_by` (the command line on a terminal, the GUI with FreeCAD's progress
indicator). With no listener nothing is shown and nothing is printed: batch runs, tests and
scripts see no output of this module.

Stage names are the keys of ``summary.json``'s ``"timings_s"``; :data:`STAGE_TEXT` says them in
words for a person.
"""
from __future__ import annotations

import contextlib
from typing import Protocol

STAGE_TEXT = {
    "read": "reading the scan",
    "markers": "finding the markers",
    "segment": "separating the part",
    "reduce": "reducing to the map's resolution",
    "clean": "removing outliers",
    "nominal": "fitting the nominal",
    "defects": "mapping the deviation and the defects",
    "layers_beads_prediction": "slicing layers, laying beads, predicting the surface",
    "robot": "simulating the robot",
    "surface": "reconstructing the surface",
    "post": "writing the controller program",
    "report": "drawing the report",
    "document": "writing the FreeCAD document",
}


def describe(stage: str) -> str:
    return STAGE_TEXT.get(stage, stage.replace("_", " "))


class Listener(Protocol):
    def started(self, stage: str) -> None: ...

    def finished(self, stage: str, seconds: float) -> None: ...


_listeners: list[Listener] = []


@contextlib.contextmanager
def shown_by(listener: Listener | None):
    """Within the block, ``listener`` (None: nobody) hears every stage's start and end."""
    if listener is None:
        yield
        return
    _listeners.append(listener)
    try:
        yield listener
    finally:
        _listeners.remove(listener)


def started(stage: str) -> None:
    for listener in tuple(_listeners):
        listener.started(stage)


def finished(stage: str, seconds: float) -> None:
    for listener in tuple(_listeners):
        listener.finished(stage, seconds)
