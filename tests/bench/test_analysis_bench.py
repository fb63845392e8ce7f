"""The analysis benchmark's synthetic stack."""



def test_benchmark_stack_is_rendered_and_tracked(tmp_path):
    """The analysis benchmark's synthetic stack (small here): written frame by frame, tracked."""
    from cellwet.bench.analysis import make_dic_stack, throughput

    path = tmp_path / "b.ome.tif"
    make_dic_stack(path, n_frames=4, size=128, n_cells=3, seed=1)
    r = throughput(path)
    assert r["frames"] == 4 and r["detections"] >= 8


def test_segmenter_throughput_times_each_segmenter(tmp_path):
    """Each segmenter (both classical DIC methods, the trained one) runs on the benchmark stack and
    reports frames per second."""
    from cellwet.bench.analysis import make_dic_stack, segmenter_throughput

    path = tmp_path / "b.ome.tif"
    make_dic_stack(path, n_frames=3, size=128, n_cells=3, seed=1)
    rows = segmenter_throughput(path, n_estimators=10)
    assert [r["segmenter"] for r in rows] == ["classical (dic, reconstruct: the default)",
                                              "classical (dic, texture)", "trained (random forest)"]
    for r in rows:
        assert r["frames"] == 3 and r["fps"] > 0 and r["objects_per_frame"] >= 1
    assert rows[2]["training_s"] > 0
