"""The readers behind :func:`cellwet.analysis.io.open_stack`, one module per kind of input.

* :mod:`~cellwet.analysis.readers.base`: the :class:`~cellwet.analysis.readers.base.Stack` every
  reader returns, and what all of them share (one-line errors, option and value checks,
  reconciliation of metadata with given values);
* :mod:`~cellwet.analysis.readers.ome`: OME-XML metadata through ``ome-types`` (physical sizes,
  time increment, per-plane ``DeltaT``, with the library's units);
* :mod:`~cellwet.analysis.readers.tiff`: TIFF, OME-TIFF, ImageJ, MetaMorph and LSM files through
  tifffile's ``TiffFile(...).series`` (axes string and shape), and writing OME-TIFFs;
* :mod:`~cellwet.analysis.readers.folder`: folders of per-frame TIFFs;
* :mod:`~cellwet.analysis.readers.vendor`: vendor formats (CZI, ND2, LIF, ...) through bioio, the
  optional extra ``cellwet[vendor]``;
* :mod:`~cellwet.analysis.readers.labels`: label images (lossy formats, id types and ranges).

:mod:`cellwet.analysis.io` chooses among them and re-exports the public names.
"""
