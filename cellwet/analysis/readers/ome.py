"""OME metadata through ``ome-types``: the pixel size, z step and frame interval of one image.

The OME-XML is parsed and validated by :func:`ome_types.from_xml`; values are converted with the
library's units (its ``*_quantity`` attributes, pint) to um and s, and a unit the file leaves out
is the OME default (um for lengths, s for times), as the schema says. The axes and the order of the
planes are not taken from here but from tifffile's series (:mod:`cellwet.analysis.readers.tiff`),
which reads the same ``DimensionOrder``: any of the six the schema allows (XYZCT, XYZTC, XYCTZ,
XYCZT, XYTCZ, XYTZC).
"""

from __future__ import annotations

import warnings

import numpy as np

from cellwet import CellwetError
from cellwet.analysis.readers.base import exc_line, positive

# the OME length units that are no physical length: a value in them means "not calibrated"
UNCALIBRATED_UNITS = ("pixel", "reference frame")


def parse_ome(xml: str):
    """The :class:`ome_types.OME` of an OME-XML text, or a string saying why it is not one.

    Parameters
    ----------
    xml : str
        The OME-XML (a TIFF's first ImageDescription, a companion file).

    Returns
    -------
    ome_types.OME or str
        The parsed metadata, or a problem (malformed XML, not valid OME) to record in the notes.
    """
    try:
        from ome_types import from_xml
    except ImportError:  # pragma: no cover - a core dependency
        raise CellwetError("reading OME metadata needs ome-types (pip install 'ome-types[pint]')") from None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the library's own notices about older schemas
            return from_xml(xml)
    except Exception as exc:  # lxml/ElementTree parse errors, pydantic validation errors, ...
        return f"its OME-XML metadata is malformed ({exc_line(exc)[:200]})"


def _quantity(pixels_or_plane, name: str, to: str, source: str) -> float | None:
    """``name`` of an ome-types object converted to the unit ``to``; None when it is absent, not
    positive or in an uncalibrated unit (pixel)."""
    if positive(getattr(pixels_or_plane, name, None)) is None:
        return None
    unit = getattr(pixels_or_plane, f"{name}_unit", None)
    if getattr(unit, "value", unit) in UNCALIBRATED_UNITS:
        return None
    try:
        q = getattr(pixels_or_plane, f"{name}_quantity")
    except (AttributeError, ImportError):
        raise CellwetError(f"{source}: converting OME units needs pint (pip install 'ome-types[pint]')") from None
    try:
        return positive(q.to(to).magnitude)
    except Exception as exc:  # pint: a unit of another dimension
        raise CellwetError(f"{source}: OME {name} unit {getattr(unit, 'value', unit)!r} cannot be "
                           f"converted to {to} ({exc_line(exc)})") from None


def pixels_physical(pixels, *, source: str) -> dict:
    """The physical metadata of one OME ``Pixels`` element (an :class:`ome_types.model.Pixels`).

    Parameters
    ----------
    pixels : ome_types.model.Pixels
        The image's pixels.
    source : str
        The file, named in errors.

    Returns
    -------
    dict
        Any of ``pixel_size_um`` with ``pixel_size_source`` (``PhysicalSizeX``), ``pixel_size_y_um``,
        ``z_step_um``, ``frame_interval_s`` with ``frame_interval_source`` (``TimeIncrement``, else
        the median step of the per-plane ``DeltaT`` of z 0, channel 0; irregular steps, more than 5%
        apart, are refused).
    """
    out: dict = {}
    sx = _quantity(pixels, "physical_size_x", "micrometer", source)
    if sx is not None:
        out["pixel_size_um"], out["pixel_size_source"] = sx, "OME PhysicalSizeX"
        sy = _quantity(pixels, "physical_size_y", "micrometer", source)
        if sy is not None:
            out["pixel_size_y_um"] = sy
    sz = _quantity(pixels, "physical_size_z", "micrometer", source)
    if sz is not None:
        out["z_step_um"] = sz
    ti = _quantity(pixels, "time_increment", "second", source)
    if ti is not None:
        out["frame_interval_s"], out["frame_interval_source"] = ti, "OME TimeIncrement"
        return out
    times: dict[int, float] = {}
    for pl in pixels.planes:
        if pl.delta_t is None or (pl.the_z or 0) != 0 or (pl.the_c or 0) != 0:
            continue
        try:
            dtv = float(pl.delta_t_quantity.to("second").magnitude)
        except AttributeError:
            raise CellwetError(f"{source}: converting OME units needs pint (pip install "
                               "'ome-types[pint]')") from None
        times.setdefault(int(pl.the_t or 0), dtv)
    if len(times) >= 2:
        d = np.diff(np.array([times[k] for k in sorted(times)]))
        med = float(np.median(d))
        if not med > 0 or not np.isfinite(d).all():
            raise CellwetError(f"{source}: OME DeltaT of the planes is not increasing")
        if np.abs(d - med).max() > 0.05 * med:
            raise CellwetError(f"{source}: OME DeltaT gives irregular frame intervals "
                               f"({d.min():g} to {d.max():g} s); cellwet needs a regular interval")
        out["frame_interval_s"], out["frame_interval_source"] = med, "OME Plane DeltaT"
    return out


def ome_physical(xml: str, *, series: int = 0, source: str = "") -> dict:
    """The physical metadata of image ``series`` of an OME-XML text (:func:`pixels_physical`).

    Parameters
    ----------
    xml : str
        The OME-XML.
    series : int
        The image (tifffile's series index); the first image when the XML holds fewer.
    source : str
        The file, named in errors.

    Returns
    -------
    dict
        As :func:`pixels_physical`, or ``{"problem": ...}`` when the XML is not usable OME (the
        caller records it and falls back to other metadata).
    """
    ome = parse_ome(xml)
    if isinstance(ome, str):
        return {"problem": ome}
    if not ome.images:
        return {"problem": "its OME-XML metadata holds no Pixels element"}
    image = ome.images[series] if series < len(ome.images) else ome.images[0]
    return pixels_physical(image.pixels, source=source)
