"""The synthetic experiment: the bundle regenerates byte for byte, a seed fixes the bytes, and the
DIC segmentation floor on the bundle against its true masks."""

import hashlib
from pathlib import Path

from cellwet.synth.experiment import SynthConfig, write_experiment

SUMS = Path(__file__).resolve().parents[2] / "synthetic_data" / "SHA256SUMS"


def test_bundled_experiment_regenerates_exactly(bundled):
    expected = dict(reversed(line.split("  ", 1)) for line in SUMS.read_text().splitlines())
    for rel, digest in expected.items():
        assert hashlib.sha256((bundled / rel).read_bytes()).hexdigest() == digest, rel


def test_synthetic_dic_segmentation_floor(bundled):
    """Measured on every 8th frame of the bundle (python3 -m cellwet.analysis.quality
    --synthetic DIR): F1 at IoU 0.5 = 0.62, mean IoU 0.44 (masks a pixel or two wider than the
    cells; some touching pairs merged)."""
    from cellwet.analysis.quality import synthetic_dic_quality

    q = synthetic_dic_quality(bundled)
    assert q["frames"] > 100 and q["f1"] >= 0.55 and q["mean_iou"] >= 0.4


def test_same_seed_same_bytes_different_seed_different(tmp_path):
    cfg = SynthConfig(heights_um=(5.0,), coatings=("PDMS",), lengths_um=(120.0,), days=1,
                      cells_per_chamber=3, n_frames=3, confocal_cells=2, confocal_time_points=1)
    a = write_experiment(tmp_path / "a", cfg, seed=7)["checksums"]
    b = write_experiment(tmp_path / "b", cfg, seed=7)["checksums"]
    c = write_experiment(tmp_path / "c", cfg, seed=8)["checksums"]
    assert a == b and a != c
