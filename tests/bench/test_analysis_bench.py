"""The analysis benchmark's synthetic stack."""



def test_benchmark_stack_is_rendered_and_tracked(tmp_path):
    """The analysis benchmark's synthetic stack (small here): written frame by frame, tracked."""
    from cellwet.bench.analysis import make_dic_stack, throughput

    path = tmp_path / "b.ome.tif"
    make_dic_stack(path, n_frames=4, size=128, n_cells=3, seed=1)
    r = throughput(path)
    assert r["frames"] == 4 and r["detections"] >= 8
