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


def test_train_bench_pieces_time_the_command_and_score_held_out_frames(tmp_path):
    """The train suite's pieces on a tiny rendered pair: train-segmenter run as a child process
    (wall time, peak RSS, the sample it drew, the pixel size from the files) and the held-out F1
    of the model beside the classical segmenter's."""
    import numpy as np

    from cellwet.analysis.io import write_ome_tiff
    from cellwet.bench.analysis import _dic_frames, held_out_f1, train_run

    exp = tmp_path / "exp"
    (exp / "images").mkdir(parents=True)
    (exp / "truth" / "masks").mkdir(parents=True)
    for day in (1, 3):
        pairs = list(_dic_frames(n_frames=2, size=96, n_cells=3, pixel_size_um=0.8,
                                 rng=np.random.default_rng(day), with_labels=True))
        name = f"day{day}_L360_h7_PDMS_dic"
        write_ome_tiff(exp / "images" / f"{name}.ome.tif", np.stack([p[0] for p in pairs]).astype(np.uint16),
                       axes="TYX", pixel_size_um=0.8, frame_interval_s=15.0)
        write_ome_tiff(exp / "truth" / "masks" / f"{name}_labels.ome.tif",
                       np.stack([p[1] for p in pairs]).astype(np.uint16), axes="TYX", pixel_size_um=0.8,
                       frame_interval_s=15.0)
    r = train_run([exp / "images" / "day1_L360_h7_PDMS_dic.ome.tif"],
                  [exp / "truth" / "masks" / "day1_L360_h7_PDMS_dic_labels.ome.tif"], tmp_path / "model",
                  jobs=2, samples=1500)
    assert r["wall_s"] > 0 and r["peak_rss_mb"] > 0 and r["n_training_pixels"] <= 1500
    assert r["n_training_frames"] == 2 and "from the file metadata" in r["output"]
    trained, classical = held_out_f1(exp, tmp_path / "model", every=1), held_out_f1(exp, None, every=1)
    assert trained["frames"] == classical["frames"] == 2
    assert 0 <= trained["f1"] <= 1 and 0 <= classical["f1"] <= 1
