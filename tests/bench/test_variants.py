"""The bench's variants file: read and checked on import, every variant a doc's command names
exists and builds, and a bad file is refused naming the file and the key."""

import re
import shlex
from pathlib import Path

import pytest

from cellwet import CellwetError
from cellwet.bench import simulator as bench
from cellwet.bench.variants import load_variants
from cellwet.cli import build_parser
from cellwet.sim.params import PRESETS

ROOT = Path(__file__).resolve().parents[2]


def _doc_bench_commands() -> list[tuple[str, str]]:
    """Every ``cellwet bench ...`` command in the README and docs/ (investigations included)."""
    found = []
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        for m in re.finditer(r"cellwet bench [^`\n]*", path.read_text()):
            cmd = m.group(0).strip()
            if "|" in cmd or "[" in cmd:  # a usage line (choices, optional parts), not a command
                continue
            found.append((path.relative_to(ROOT).as_posix(), cmd))
    return found


def test_the_docs_name_bench_commands_with_variants():
    named = [c for _, c in _doc_bench_commands() if "--presets" in c]
    assert len(named) >= 3, named


@pytest.mark.parametrize("where, command", _doc_bench_commands())
def test_every_bench_command_in_the_docs_parses_and_its_variants_build(where, command):
    argv = shlex.split(command)[1:]
    if "--out" not in argv:  # prose names a suite without its output folder
        argv += ["--out", "DIR"]
    args = build_parser().parse_args(argv)
    assert args.command == "bench"
    if args.presets is None:
        names = bench.ROWS_STUDY if args.suite == "rows" else ()
    else:
        names = tuple(x.strip() for x in args.presets.split(",") if x.strip())
    for name in names:
        assert name in PRESETS or name in bench.PLACEMENT_VARIANTS, f"{where}: {name}"
        _, p, sets = bench.placement_variant(name)
        n = bench.scene_numerics(args.scene, p, sets)  # the scene builds with these overrides
        for k, v in sets.items():
            if hasattr(n, k):
                assert getattr(n, k) == v, (name, k)


def test_every_window_case_builds_its_scene():
    cases = bench.bench_cases(quick=False)
    assert len({(c.scene, c.label) for c in cases}) == len(cases)
    for c in cases:
        bench.scene_numerics(c.scene, c.preset, c.sets)


def test_window_cases_work_out_grids_boxes_and_shifts():
    cases = {(c.scene, c.label): c for c in bench.bench_cases(quick=False)}
    ref = cases["chamber", "reference"].sets
    assert ref["nx"] == 256 and ref["dt_s"] == 2e-3 and ref["stokes_tol"] == 1e-3
    assert ref["domain_y_um"] == pytest.approx(12.0, abs=50.0 / 256)  # h + 6 um, whole rows
    assert cases["chamber", "paper"].sets == {"domain_y_um": 50.0, "ny": 256}
    assert cases["single", "paper"].sets == {}
    n = bench.scene_numerics("single", "standard")
    one_row = cases["single", "standard face +1 row"].sets["substrate_thickness_um"]
    assert one_row == pytest.approx(n.substrate_thickness_um + n.dy_um)
    assert cases["single", "rows4-ny192 dt 4e-2"].sets == bench.PLACEMENT_VARIANTS["rows4-ny192-dt4e-2"][1]
    quick = bench.bench_cases(quick=True)
    assert {c.scene for c in quick} == {"single"}
    assert "grid 96 (eps/dx 3.8)" not in {c.label for c in quick}


def _write(tmp_path, text: str) -> Path:
    p = tmp_path / "variants.toml"
    p.write_text('[scenes.single]\nscene = "single_substrate"\n' + text)
    return p


@pytest.mark.parametrize("text, words", [
    ('[placement.a]\npreset = "standard"\nsetz = { nx = 64 }\n', ["placement.a.setz"]),
    ('[placement.a]\nsets = { nxx = 64 }\n', ["placement.a.sets.nxx"]),
    ('[placement.a]\npreset = "fast"\n', ["placement.a.preset", "fast"]),
    ('[placement.standard]\n', ["placement.standard", "preset's name"]),
    ('[rows]\nstudy = ["nowhere"]\n', ["rows.study", "nowhere"]),
    ('[[window]]\nlabel = "x"\nscenes = ["chamber"]\n', ["window[0] (x).scenes", "chamber"]),
    ('[[window]]\nlabel = "x"\ngrid = { nx = 64 }\n', ["window[0] (x).grid", "dt_s"]),
    ('[[window]]\nlabel = "x"\nfull = "yes"\n', ["window[0].full", "bool"]),
    ('[[window]]\nlabel = "x"\nvariant = "y"\n', ["window[0] (x).variant", "'y'"]),
    ('[[window]]\nlabel = "x"\nfft = "fftw"\n', ["window[0] (x).fft"]),
    ('[extra]\n', ["(top level).extra"]),
    ('[placement.a\n', ["not valid TOML"]),
])
def test_a_bad_variants_file_is_refused_naming_the_file_and_key(tmp_path, text, words):
    p = _write(tmp_path, text)
    with pytest.raises(CellwetError) as exc:
        load_variants(p)
    msg = str(exc.value)
    assert str(p) in msg and "\n" not in msg
    for w in words:
        assert w in msg


def test_a_good_variants_file_reads_with_its_defaults(tmp_path):
    p = _write(tmp_path, '[placement.a]\npreset = "draft"\nsets = { nx = 64, dt_s = 1 }\n'
                         '[rows]\nstudy = ["draft", "a"]\n[[window]]\nlabel = "x"\n')
    v = load_variants(p)
    assert v.placement == {"a": ("draft", {"nx": 64, "dt_s": 1})}
    assert v.rows_study == ("draft", "a")
    [w] = v.window
    assert (w.preset, w.group, w.scenes, w.full, w.fft) == ("standard", "variant", ("single",), False, "scipy")
