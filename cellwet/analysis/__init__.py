"""Microscopy analysis: segmentation, tracking, contact areas and whole experiments.

The public calls, each a command of the same name without the command line (keyword-only options with
the commands' names, defaults and units; tables with the columns of the files the command writes;
nothing written unless ``out=`` names a folder; :mod:`cellwet.analysis.api` documents each):

- ``track(stack, ...)`` (``cellwet track``): tracks.csv and cells.csv of a time-lapse.
- ``segment(stack, ...)`` (``cellwet segment``): objects.csv and the labels of an image or stack.
- ``contact(top, bottom, ...)`` (``cellwet contact``): contact.csv, cells.csv and outlines.csv of a
  confocal pair.

A whole experiment from its manifest (``cellwet analyze``: statistics and the report, which sit above
this layer) is :func:`cellwet.workflows.analyze.analyze`.

>>> from cellwet.analysis import track
>>> tracks, cells = track("movie.ome.tif", pixel_size_um=0.65, frame_interval_s=15.0)  # doctest: +SKIP

``segment`` and ``contact`` are also the names of the modules :mod:`cellwet.analysis.segment` and
:mod:`cellwet.analysis.contact`, which existing code imports (``from cellwet.analysis import contact``):
those two modules stay what they were and are made callable, so that ``segment(...)`` and
``contact(...)`` run :func:`cellwet.analysis.api.segment` and :func:`cellwet.analysis.api.contact`
while ``contact.contact_areas`` and ``segment.segment`` (the one-frame functions) keep working.
"""

import importlib
import inspect
import sys
import types

# nothing is imported here: every command imports cellwet.analysis.provenance, and the one-frame
# modules (numpy, pandas, scipy.ndimage) and the calls' module (cellwet.analysis.api: the pipeline,
# trackpy, scikit-image) are imported only when used
_LAZY = ("track", "TrackResult", "SegmentResult", "ContactResult", "api")
_CALLABLE = ("segment", "contact")


def _api():
    return importlib.import_module("cellwet.analysis.api")  # (a from-import would ask __getattr__ again)


class _CallableModule(types.ModuleType):
    """A module that is also the API call of its name (:mod:`cellwet.analysis.api`)."""

    def __call__(self, *args, **kwargs):
        return getattr(_api(), self.__name__.rsplit(".", 1)[1])(*args, **kwargs)

    @property
    def __signature__(self):
        return inspect.signature(getattr(_api(), self.__name__.rsplit(".", 1)[1]))


def make_callable(module_name: str) -> None:
    """Called at the end of :mod:`cellwet.analysis.segment` and :mod:`cellwet.analysis.contact`:
    however the module is first imported, it is then the call of its name as well."""
    sys.modules[module_name].__class__ = _CallableModule


def __getattr__(name: str):
    if name in _CALLABLE:
        return importlib.import_module(f"cellwet.analysis.{name}")
    if name in _LAZY:
        return _api() if name == "api" else getattr(_api(), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["track", "segment", "contact", "TrackResult", "SegmentResult", "ContactResult"]
